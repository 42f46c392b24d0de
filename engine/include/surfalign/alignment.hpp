// Stages 4-5, starts + matching + alignment: a rigid transform that places a probe
// molecule's surface points onto a reference's (Baum & Hege 2006, §2.2). Starts come from
// cliques of the typed heavy-atom correspondence graph (Bron–Kerbosch with pivoting) and
// principal-axes frames; from each, greedy point matching scored k/N·exp(−α·rmsd) over its
// prefixes alternates with a Kabsch refit (ICP-like), coarse (a probe subsample) then fine.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace surfalign {

// Bits of SurfaceDescriptor::point_class, from the atom nearest to the point.
enum PointClass : int32_t {
  point_donor = 1,
  point_acceptor = 2,
  point_cation = 4,
  point_anion = 8,
  point_aromatic = 16,
  point_apolar = 32,     // C, halogen, C-bound H
  point_polar_h = 64,    // H on N/O/S: the donor's own surface
};

// The features a partner sees: a cation offers what a donor offers and an anion what
// an acceptor does, so a charged group is one feature, not two.
constexpr int32_t donor_like = point_donor | point_polar_h | point_cation;
constexpr int32_t acceptor_like = point_acceptor | point_anion;
constexpr int32_t apolar_like = point_apolar | point_aromatic;

// Two point classes may be matched when either is 0 (unknown) or both share a feature
// (donor_like, acceptor_like, apolar_like), and a cation never matches an anion. So donor↔donor, an OH (donor|acceptor) ↔ either,
// acceptor↔anion, aromatic↔aromatic or apolar; but not donor↔acceptor nor polar↔apolar.
bool classes_compatible(int32_t a, int32_t b);

// A prepared molecule as the matcher sees it. Only points is required; the other arrays
// are either empty (the term is not used) or one entry per point (per atom for atom_type).
struct SurfaceDescriptor {
  std::vector<Eigen::Vector3d> points;     // Å, uniform on the SES (the points stage)
  std::vector<Eigen::Vector3d> normals;    // outward unit normals
  std::vector<int32_t> point_class;        // PointClass bits
  std::vector<double> potential;           // electrostatic potential, any unit (only signs and ratios count)
  std::vector<double> lipophilicity;       // lipophilicity potential, any unit
  std::vector<double> shape_index;         // in [-1, 1]
  std::vector<Eigen::Vector3d> atom_xyz;   // heavy atoms, Å: the starts' correspondence graph
  // Atoms may correspond when their codes are equal; the caller chooses the typing, e.g.
  // element + 256·aromatic + 512·donor + 1024·acceptor. Empty: any atom may match any.
  std::vector<int32_t> atom_type;

  // The surface itself, for the last refinement (the probe fitted onto the reference's
  // exact SES, not onto its points) and the final score. Empty (probe_radius 0): not
  // known; what needs them is then skipped for this molecule.
  std::vector<Eigen::Vector3d> ses_atoms;  // every atom's centre (hydrogens too), Å, as the SES was built
  std::vector<double> ses_radii;           // their van der Waals radii, Å
  double probe_radius = 0.0;               // Å
  std::vector<double> point_area;          // Å², each point's share of the surface (one per point, or none)
  // What shaped the points (probe, mesh density, spacing, engine version): descriptors
  // with different fingerprints were sampled differently and cannot be compared.
  // Empty: not checked.
  std::string fingerprint;
};

// Defaults are for points at ~2 Å spacing (139 on tipranavir, as in the paper), chosen on
// the PKA crystal ligands, Mac1 and EV-D68 fragment pairs, FEP+ series and fragments cut
// from the PKA ligands; the choices moved those figures by a few pairs each, which is
// within what another set would move them. What they measure is in the README's
// benchmark tables (scripts/bench_align.py).
struct AlignOptions {
  // Matching (§2.2). A pair (p, q) is a candidate when |x(p) − T x(q)| < d_max. One
  // spacing: two samplings of one surface always have partners that close, and the looser
  // overlap of two different ligands in one pocket still counts (a tighter cut placed
  // fewer of them; the rmsd term below keeps the far pairs out anyway).
  double d_max = 2.0;
  // score = k / min(|P|, |Q|) · exp(−alpha · rmsd), Å⁻¹. With rmsd r, one more pair at
  // distance d raises the score iff d² < r² + 2r/alpha: at alpha = 1 and r ≈ 0.8 Å (two
  // different ligands) pairs up to ~1.5 Å are worth taking.
  double alpha = 1.0;
  double epsilon = 1e-3;          // iterate while the score improves by more than this
  int max_iterations = 50;        // matching + refit rounds per start, fine stage
  bool mean_size_normalisation = false;  // k / ((|P| + |Q|) / 2): small probes score lower
  // Min-cost matchings of every size (successive shortest paths) instead of greedy ones in
  // match/refine and in a last refinement of each result; the search stays greedy. An
  // alignment then takes ~3x longer for a few more pairs placed.
  bool exact_matching = false;
  bool match_classes = true;      // only classes_compatible pairs are candidates
  // Pairs whose normals (after T) differ by more than this are no candidates, so the two
  // faces of a thin ring never match; 180 turns the test off. Matched patches of two
  // surfaces face the same way: 60 rather than 90 placed more ligands at no cost in time.
  double max_normal_angle = 60.0; // degrees
  // Soft property terms, in Å added to a pair's distance in the sort order (a full
  // mismatch costs that much): potential and lipophilicity compare tanh(v / s), s the
  // RMS of the property over both molecules' points; shape index compares |Δ| / 2. They
  // only decide which of two near pairs is taken: as terms of the score itself they
  // placed no more ligands (re-ranking the top poses of the sets above).
  double potential_weight = 0.5;
  double lipophilicity_weight = 0.25;
  double shape_weight = 0.25;
  // A matched pair whose points share a donor-like or an acceptor-like feature counts
  // 1 + polar_weight in the score's k, and each molecule's size is the same weighted
  // count of its points (so a perfect self-match still scores 1): the few polar points
  // that decide a binding mode are not outvoted by the many apolar ones. 0: the paper.
  double polar_weight = 2.0;

  // Starts: correspondence graph of heavy atoms (nodes: atom pairs of equal type; an edge
  // when |d_A(i, j) − d_B(k, l)| < clique_tolerance and both distances >= clique_min_distance,
  // which leaves out the bonds every C–C pair would agree on). A pair whose graph would
  // have more than 32768 nodes (kMaxCorrespondenceNodes in starts.hpp; a protein's:
  // terabytes of adjacency) starts from the principal axes alone.
  // Tight cliques: after the mesh moved every point a little, 1.0 Å placed fewer ligands
  // than 0.8 at the same throughput (README: "choices of the matching defaults").
  double clique_tolerance = 0.8;  // Å
  double clique_min_distance = 2.0;  // Å
  int clique_min = 3, clique_max = 4;
  int max_cliques = 1000;         // cliques enumerated (those of high-degree nodes first)
  int max_starts = 16;            // clique starts kept after ranking and clustering
  bool principal_axes_starts = true;  // + the 4 proper rotations between the principal frames
  double start_cluster_rmsd = 1.0;    // Å: starts that move the probe atoms less apart are one

  // Coarse-to-fine: every start is first iterated on a farthest-point subsample of the
  // probe's points; only the best distinct ones are refined on all points.
  int coarse_points = 40;         // 0: no coarse stage
  int coarse_iterations = 5;
  int refine_starts = 3;          // at least top_k are refined
  // ... and, for a probe with at most refine_size_ratio of the reference's (weighted)
  // points, every other distinct coarse solution whose coarse score is at least
  // refine_fraction of the best one's. The coarse score k/min(|P|, |Q|) saturates wherever
  // a small probe is wholly covered, so it does not order the many places a fragment fits
  // on its parent: the right one was often 4th-10th (README: "candidate poses"). The
  // fraction is the one below which a pose gets no final score (the matching's score puts
  // it far below: no near-tie), so what could still be scored is refined. Between
  // molecules of like size the coarse ranking holds, and refining its near-ties too
  // nearly halved the PKA throughput for nothing placed. refine_fraction 1: refine_starts only.
  double refine_fraction = 0.7;
  double refine_size_ratio = 0.5;

  // The last refinement (docs: "refinement and the final score"): the probe's matched
  // points fitted onto the reference's exact SES, point to plane (each point pulled
  // along the surface normal at its closest point), iterated; a point whose closest
  // point lies farther than surface_cut, or whose normal turns more than
  // surface_cut_angle from the surface's there, is left out of that round, so a partial
  // match stays partial. Needs both molecules' surface atoms (else skipped).
  // The fit removes the error two samplings leave in a matched pose (a moved copy: ~0.2 Å),
  // so the cut is half the contact tolerance: a point farther from the reference's SES
  // lies where the two surfaces differ (a flexed part of a second conformer, another
  // substituent), and pulling it in slides the pose along the surface. From the
  // RMSD-optimal overlay of two conformers the fit at 1 Å moved 11 of 48 more than 0.5 Å,
  // at 0.5 Å 8; 0.5 also placed more PKA pairs (README: "candidate poses").
  int surface_iterations = 6;     // rounds at most; 0: no refinement on the surface
  double surface_cut = 0.5;       // Å
  double surface_cut_angle = 45.0;  // degrees
  // The final score (see surface_overlap() below): a point lies on the other's surface
  // with the weight (1 − (d / contact_tolerance)²)₊ at distance d from it.
  double contact_tolerance = 1.0;  // Å
  // Tversky weight of the probe's own share in every tversky form (1 − this weights the
  // reference's): near 1, a probe wholly on part of the reference scores near 1.
  double tversky_probe_weight = 0.95;
  // The final score (Alignment::similarity, tversky) is the weighted mean of three
  // similarities of the pose (the colour left out when a molecule has no classes, or
  // all 0, or neither has a feature; the colour weighed alone on such a pair, or on one
  // with no feature kind on both molecules, is refused with std::invalid_argument): the shared
  // surface area (surface_overlap()), the overlap of the heavy atoms' Gaussian volumes
  // and that of their features' (volume_overlap()).
  // The surface measures where the two molecules touch a partner alike; the volumes
  // measure where their atoms lie, which a surface patch shared by two different
  // ligands leaves open (README: "the final score"). The surface counts as much as the
  // two atom terms together: more weight on the atoms placed more second conformers and
  // ring systems but ranked different ligands in one pocket worse, and less the reverse.
  double surface_score_weight = 1.0;
  double volume_score_weight = 0.5;
  double colour_score_weight = 0.5;
  // Steps of a rigid ascent of volume_score_weight·volume + colour_score_weight·colour
  // similarity from each refined pose (0: none); the climbed pose joins the candidates
  // and the final score decides (Aligner::refine keeps the better of the two).
  int volume_iterations = 30;
  // Which form of the final score orders the poses of a probe (and, in a screen, the
  // library): false, similarity (symmetric: a library of lead-like molecules, a second
  // conformer, a different ligand in the same pocket); true, tversky (probe-weighted:
  // fragments placed on a larger reference, where the symmetric form marks every pose
  // down by the reference's unmatched part alike but weighs the three terms by how
  // much of each the reference has). Measured: the same fragments placed either way
  // (README, "the final score").
  bool rank_by_tversky = false;

  // Results.
  int top_k = 5;
  // Two solutions are distinct when the probe's atoms (its points if it has none) lie
  // more than this apart, RMS, between the two poses.
  double distinct_rmsd = 1.0;     // Å
};

// Throws std::invalid_argument naming the first bad option.
void validate(const AlignOptions& options);
// Throws std::invalid_argument for a descriptor the matcher cannot use (fewer than 3
// points, array sizes that differ, non-finite values, values outside their range such as
// a negative point area); what names it in the message.
void validate(const SurfaceDescriptor& surface, const std::string& what);
// Throws std::invalid_argument when both fingerprints are set and differ: the two were
// sampled with different options (probe, density, spacing, ...) or engine versions, so
// their points are not comparable. Every Aligner call checks it.
void check_same_preparation(const SurfaceDescriptor& reference, const SurfaceDescriptor& probe);

struct Alignment {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();  // applied to the probe
  double score = 0.0;
  double rmsd = 0.0;              // Å, over the matched pairs, under transform
  int n_matched = 0;
  double matched_weight = 0.0;    // Σ pair_weight over the matched pairs: the score's k
  std::vector<std::pair<int32_t, int32_t>> matched;  // (reference point, probe point)
  int start = -1;                 // index of its start: cliques first, then principal axes; -1 given
  std::string start_kind;         // "clique", "principal_axes" or "given"
  int iterations = 0;             // matching rounds, coarse + fine
  // After the refinement on the reference's surface (0 when not done, as for a pose the
  // volume ascent reached from a refined one: volume_steps > 0):
  int surface_iterations = 0;     // its rounds
  int surface_pairs = 0;          // probe points fitted in its last round
  // Å, at transform, whether fitted or climbed: SurfaceOverlap::contact_rmsd of the
  // final score (NaN without a point on the reference's surface, or without surface atoms)
  double surface_rmsd = std::numeric_limits<double>::quiet_NaN();
  // The final score at transform: the poses of a probe are ranked by similarity (by
  // tversky with AlignOptions::rank_by_tversky), best first. similarity (tversky) = the
  // mean of surface_, volume_ and colour_similarity (_tversky) weighted by surface_,
  // volume_ and colour_score_weight.
  double similarity = 0.0;        // symmetric in form (see surface_overlap), in [0, 1]
  double tversky = 0.0;           // probe-weighted, in [0, 1]
  double surface_similarity = 0.0, surface_tversky = 0.0;  // surface_overlap(); 0 without surface atoms
  double volume_similarity = 0.0, volume_tversky = 0.0;    // volume_overlap(): heavy-atom Gaussians
  // volume_overlap(): feature Gaussians; NaN when the final score leaves the term out (a
  // molecule's chemistry unknown, or neither has a feature), which is no score of 0
  double colour_similarity = 0.0, colour_tversky = 0.0;
  double probe_coverage = 0.0;    // fraction of the probe's area on the reference's surface
  double reference_coverage = 0.0;  // fraction of the reference's area on the probe's surface
  int volume_steps = 0;           // steps the volume ascent took to this pose (0: not climbed)
};

// The surface terms of the final score (Alignment::surface_similarity, surface_tversky):
// how much of the probe's surface lies on the reference's. A
// probe point (area a_i, normal n_i) at distance d_i from the reference's exact SES, with
// normal m_i there and the class of the reference atom nearest there, covers
//   a_i · (1 − (d_i / τ)²)₊ · max(0, n_i·m_i) · [the classes of the two nearest atoms
//   are compatible (classes_compatible)],   τ = contact_tolerance.
// Their sum C is the patch the two surfaces share, measured on the probe; it is the same
// patch on the reference, so with the areas A_P, A_R and I = min(C, A_R)
//   similarity = I / (A_P + A_R − I)            (Tanimoto: symmetric, for ranking a library)
//   tversky    = I / (β A_P + (1 − β) A_R)      (β = tversky_probe_weight: fragments)
// both in [0, 1]. For one probe both grow with I only, so they order its poses alike.
// Only the reference's exact surface is read (building a probe's costs more than an
// alignment), so the patch is measured on the probe's side: swapping the two molecules
// moves the surface terms (the README gives by how much), and a library is ranked
// against one query, each of its molecules measured alike. Without point_area each
// point counts 1 Å².
struct SurfaceOverlap {
  double reference_area = 0.0, probe_area = 0.0;  // Å²
  double probe_on_reference = 0.0;  // C, Å²
  double shared_area = 0.0;         // I, Å²
  double similarity = 0.0, tversky = 0.0;
  // Å: the RMS distance to the reference's SES of the probe's points that cover some of
  // it, weighted by their areas: how closely the shared patch lies; NaN when none does.
  double contact_rmsd = std::numeric_limits<double>::quiet_NaN();
};

// The volume and colour terms of the final score. Every heavy atom (atom_xyz) is a
// Gaussian ρ(r) = p·exp(−κ|r − c|²), p = 2√2, κ = π(3p / 4πσ³)^{2/3}, σ = 1.7 Å for every
// element (Grant & Pickup 1995; the integral of one is the volume of its sphere), and
// O_AB = ∫ρ_Aρ_B = Σ_ij p²(π/2κ)^{3/2}·exp(−κ d_ij²/2) (first order). Colour: the same
// Gaussians at the centres of the surface atoms (ses_atoms nearest to some point) whose
// class has a feature, the three features donor_like, acceptor_like (an ion counts as
// the donor or acceptor it offers, once) and aromatic each overlapping only itself,
// summed. For each term
//   similarity = O_PR / (O_PP + O_RR − O_PR)         (Tanimoto)
//   tversky    = O_PR / (β O_PP + (1 − β) O_RR)       (β = tversky_probe_weight)
// clamped to [0, 1]; 0 when a molecule has no atoms (no features) to overlap.
struct VolumeOverlap {
  double reference_volume = 0.0, probe_volume = 0.0, volume_overlap = 0.0;  // O_RR, O_PP, O_PR, Å³
  double reference_colour = 0.0, probe_colour = 0.0, colour_overlap = 0.0;  // the same, features
  double volume_similarity = 0.0, volume_tversky = 0.0;
  double colour_similarity = 0.0, colour_tversky = 0.0;
};

// One term of those sums: ∫ρ_Aρ_B of two atoms' Gaussians at squared distance d2 (Å²),
// p²(π/2κ)^{3/2}·exp(−κd²/2) in Å³, 0 beyond the cut-off the sums use (κd²/2 > 9.2:
// below 1e-4 of an atom's self-overlap). The one definition of the Gaussians for anyone
// who sums them otherwise (typed atoms, another weighting).
double gaussian_pair_overlap(double d2);

// Least-squares rigid fit: the proper rigid transform T minimising
// Σ w_i |target_i − T moving_i|² (Kabsch; SVD of the weighted cross-covariance, with the
// reflection case turned into the nearest rotation). weights empty: all 1. Throws
// std::invalid_argument for size mismatches, no points, negative or zero-sum weights.
Eigen::Matrix4d kabsch(const std::vector<Eigen::Vector3d>& target,
                       const std::vector<Eigen::Vector3d>& moving,
                       const std::vector<double>& weights = {});

// Eq. (2) of the paper: k / N · exp(−alpha · rmsd), N = min(n_reference, n_probe) or their
// mean with mean_size_normalisation; k and the sizes are counts of pairs and points, or
// with polar_weight > 0 their weighted counts (Alignment::matched_weight, surface_weight).
double matching_score(double k, double rmsd, double n_reference, double n_probe,
                      const AlignOptions& options = {});
// The weight of a point pair (1, or 1 + polar_weight for shared polar features) and the
// weighted size of a descriptor's points, as the score counts them.
double pair_weight(int32_t class_a, int32_t class_b, const AlignOptions& options = {});
double surface_weight(const SurfaceDescriptor& surface, const AlignOptions& options = {});

// Aligns many probes onto one reference: builds the reference's candidate voxels (the
// points within d_max of each 1 Å voxel), nearest-point voxels and class tables once.
// align() is const and safe to call from several threads at once.
class Aligner {
 public:
  // Throws std::invalid_argument for an unusable reference or options.
  explicit Aligner(SurfaceDescriptor reference, const AlignOptions& options = {});
  ~Aligner();
  Aligner(Aligner&&) noexcept;
  Aligner& operator=(Aligner&&) noexcept;

  // Up to top_k distinct alignments, best final score first (similarity, or tversky with
  // rank_by_tversky); empty when no start matched 3 pairs. Fewer when fewer poses reach
  // the final score: one whose matching score is far below the best is not scored and
  // not returned (without surface atoms the matching ranks every pose).
  std::vector<Alignment> align(const SurfaceDescriptor& probe) const;
  // One matching under the given transform, no refit: the score of a given pose.
  Alignment match(const SurfaceDescriptor& probe, const Eigen::Matrix4d& transform) const;
  // Matching and refit iterated from the given transform on all points.
  Alignment refine(const SurfaceDescriptor& probe, const Eigen::Matrix4d& transform) const;
  // The surface term of the final score under each transform (surface_overlap() on this
  // reference's surface, built once): many candidate poses of one probe, as the multiple
  // alignment weighs them. Throws std::invalid_argument when the reference has no
  // surface atoms.
  std::vector<SurfaceOverlap> overlap(const SurfaceDescriptor& probe,
                                      const std::vector<Eigen::Matrix4d>& transforms) const;

  // For a reference that will meet many probes (a screen's query): sets up the cells of
  // the reference's exact SES that every probe's fit and score query, once, instead of
  // each query gathering its features from a coarser cell. Every result stays the same
  // to the bit; the cells cost about a dozen alignments' time and some tens of MB, so
  // they repay only a reference aligned with many probes (tens or more), and an
  // Aligner per molecule (the multiple alignment's) would hold them all at once. Call
  // it before align() runs on several threads; a second call does nothing.
  void cache_reference_surface();

  const AlignOptions& options() const;
  const SurfaceDescriptor& reference() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One-shot forms of the Aligner.
std::vector<Alignment> align_surfaces(const SurfaceDescriptor& reference,
                                      const SurfaceDescriptor& probe,
                                      const AlignOptions& options = {});
Alignment match_points(const SurfaceDescriptor& reference, const SurfaceDescriptor& probe,
                       const Eigen::Matrix4d& transform, const AlignOptions& options = {});

// The surface terms of the probe under transform; throws std::invalid_argument when the
// reference has no surface atoms.
SurfaceOverlap surface_overlap(const SurfaceDescriptor& reference, const SurfaceDescriptor& probe,
                               const Eigen::Matrix4d& transform, const AlignOptions& options = {});

// The volume and colour terms of the probe under transform (VolumeOverlap).
VolumeOverlap volume_overlap(const SurfaceDescriptor& reference, const SurfaceDescriptor& probe,
                             const Eigen::Matrix4d& transform, const AlignOptions& options = {});

// The options by name, one list for the bindings and the command line (so neither
// repeats a default or a help text): exactly one of the member pointers is set; unit is
// "" for counts, switches and pure numbers.
struct AlignOptionField {
  const char* name;
  double AlignOptions::*real;
  int AlignOptions::*integer;
  bool AlignOptions::*boolean;
  const char* unit;
  const char* help;  // one line, for --help
};
const std::vector<AlignOptionField>& align_option_fields();

}  // namespace surfalign
