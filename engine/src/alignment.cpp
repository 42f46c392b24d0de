// Pairwise alignment: validation, starts (cliques ranked on the probe subsample, then
// clustered; principal axes), coarse iteration of every start, fine refinement of the
// best distinct ones, and the top-k distinct solutions.
#include "surfalign/alignment.hpp"

#include "grid_cell.hpp"
#include "matching.hpp"
#include "refine.hpp"
#include "starts.hpp"
#include "surfalign/validate.hpp"
#include "volume.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

namespace surfalign {

namespace {

using detail::Match;
using detail::Matcher;
using detail::PointSet;
using detail::PoseDistance;
using detail::Rigid;

// A start whose coarse score after two rounds is below this fraction of the best so far
// is abandoned: starts come in order of their pre-score, so the good ones come first.
constexpr double kGiveUpFraction = 0.5;
// The same in the fine stage, where the solutions come in order of their coarse score.
constexpr double kFineGiveUpFraction = 0.7;
// Poses whose matching score is below this fraction of the best get no last refinement
// and no final score, and are not returned: what the final score has not seen it cannot
// rank.
constexpr double kFinishFraction = 0.7;
// Clique starts are pre-scored on the first points of the farthest-point subsample (its
// prefix is itself spread evenly): enough to rank, and the cost of a start stays small.
constexpr size_t kPrescorePoints = 16;
// ... and the best kRescoreFactor · max_starts of them again on the whole subsample.
constexpr int kRescoreFactor = 4;
// Å: how far off the line through its two farthest atoms a clique must reach.
constexpr double kMinCliqueWidth = 0.5;
// Voxel edge of the matcher's candidate lists, as a fraction of d_max. Finer voxels
// shorten the lists a little but cost more to build than they save, and a one-shot
// alignment of a fragment pays the build in full.
constexpr double kCandidateVoxelFraction = 0.5;
// Voxel edge of the nearest-point grid that pre-scores clique starts, as a fraction of d_max.
constexpr double kVoxelFraction = 0.5;

[[noreturn]] void bad(const std::string& message) { throw std::invalid_argument(message); }

std::string count(size_t n, const char* what) { return std::to_string(n) + " " + what; }

void require_finite(const std::vector<Eigen::Vector3d>& x, const std::string& what, const char* name) {
  for (size_t i = 0; i < x.size(); ++i)
    if (!x[i].allFinite())
      bad(what + ": " + name + " " + std::to_string(i) + " has non-finite coordinates");
}

void require_finite(const std::vector<double>& x, const std::string& what, const char* name) {
  for (size_t i = 0; i < x.size(); ++i)
    if (!std::isfinite(x[i])) bad(what + ": " + name + " of point " + std::to_string(i) + " is not finite");
}

double normaliser(double n_ref, double n_probe, const AlignOptions& o) {
  return o.mean_size_normalisation ? 0.5 * (n_ref + n_probe) : std::min(n_ref, n_probe);
}

// Whether the reference atoms of a clique are off one line by kMinCliqueWidth: atoms
// nearly in a row leave the rotation about that row open, a start worth nothing.
bool spans_plane(const std::vector<Eigen::Vector3d>& atoms, const std::pair<int32_t, int32_t>* first,
                 const std::pair<int32_t, int32_t>* last) {
  const std::pair<int32_t, int32_t>*a = first, *b = first + 1;
  double far = -1.0;
  for (const auto* i = first; i != last; ++i)
    for (const auto* j = i + 1; j != last; ++j) {
      const double d = (atoms[i->first] - atoms[j->first]).squaredNorm();
      if (d > far) far = d, a = i, b = j;
    }
  const Eigen::Vector3d p = atoms[a->first], u = (atoms[b->first] - p).normalized();
  for (const auto* i = first; i != last; ++i) {
    const Eigen::Vector3d v = atoms[i->first] - p;
    if ((v - v.dot(u) * u).norm() >= kMinCliqueWidth) return true;
  }
  return false;
}

struct Start {
  Rigid T;
  double prescore = 0.0;
  bool clique = true;
};

struct Solution {
  Match match;
  int start = -1;
  int iterations = 0;
  detail::SurfaceFit fit;
  SurfaceOverlap overlap;
  VolumeOverlap volume;
  int volume_steps = 0;
  double similarity = 0.0, tversky = 0.0;  // the final score
  bool scored = false;  // the final score was computed (finish, climb)
  bool colour_left_out = false;  // the final score left the colour term out (combine)
  // The form that ranks (AlignOptions::rank_by_tversky).
  double rank_score(const AlignOptions& o) const { return o.rank_by_tversky ? tversky : similarity; }
};

// Why the colour term cannot judge a pair, or nullptr when it can: not when a molecule's
// chemistry is unknown (a descriptor without point classes, or with every class 0, as
// XYZR input gives: either molecule's, so a PQR reference and an XYZR probe too) nor
// when neither has a feature. Then it has nothing to compare and says nothing of the
// pose, so the final score leaves it out of the mean rather than counting it as 0
// (which would score a molecule's exact self-overlay below 1).
const char* colour_left_out(const detail::GaussianMolecule& reference, const detail::GaussianMolecule& probe) {
  if (!reference.typed) return "the reference's chemistry is unknown (its descriptor has no point classes but 0)";
  if (!probe.typed) return "the probe's chemistry is unknown (its descriptor has no point classes but 0)";
  if (!(reference.colour_self > 0.0 || probe.colour_self > 0.0))
    return "neither molecule has a colour feature (donor-like, acceptor-like or aromatic)";
  return nullptr;
}

// Why the colour term is 0 at every pose of a pair it judges, or nullptr: no feature
// kind is on both molecules, so no pose overlaps any (it still counts, as 0, in a
// weighted mean: the chemistry differs).
const char* colour_never_overlaps(const detail::GaussianMolecule& reference, const detail::GaussianMolecule& probe) {
  for (int k = 0; k < detail::kFeatures; ++k)
    if (!reference.colour[k].empty() && !probe.colour[k].empty()) return nullptr;
  return "no colour feature kind (donor-like, acceptor-like, aromatic) is on both molecules";
}

// The weights of the final score for a pair, the colour's 0 when the term is left out.
// The colour weighed alone where it is left out, or 0 at every pose, would score every
// pose alike and rank them by nothing: refused, naming the options.
struct ScoreWeights {
  double surface = 0.0, volume = 0.0, colour = 0.0;
  bool colour_left_out = false;  // colour_left_out(): the term says nothing of the pair
};
ScoreWeights score_weights(const AlignOptions& o, const detail::GaussianMolecule& reference,
                           const detail::GaussianMolecule& probe) {
  const char* left_out = colour_left_out(reference, probe);
  ScoreWeights w{o.surface_score_weight, o.volume_score_weight, left_out ? 0.0 : o.colour_score_weight,
                 left_out != nullptr};
  const char* why = w.surface + w.volume > 0.0 ? nullptr
                    : left_out                 ? left_out
                                               : colour_never_overlaps(reference, probe);
  if (why)
    bad(std::string("the final score weighs the colour term alone (surface_score_weight and "
                    "volume_score_weight are 0), and ") + why +
        ", so it would score every pose alike: give surface_score_weight or volume_score_weight > 0");
  return w;
}

// The final score: the three similarities (Tversky forms) weighted (their sum is > 0).
void combine(Solution* sol, const ScoreWeights& weights) {
  const double ws = weights.surface, wv = weights.volume, wc = weights.colour;
  const double w = ws + wv + wc;
  sol->similarity = (ws * sol->overlap.similarity + wv * sol->volume.volume_similarity +
                     wc * sol->volume.colour_similarity) / w;
  sol->tversky = (ws * sol->overlap.tversky + wv * sol->volume.volume_tversky + wc * sol->volume.colour_tversky) / w;
  sol->colour_left_out = weights.colour_left_out;
}

Alignment to_alignment(Match&& m, int start, const char* kind, int iterations, const Solution& sol) {
  const detail::SurfaceFit& fit = sol.fit;
  const SurfaceOverlap& ov = sol.overlap;
  Alignment a;
  a.transform = m.T.matrix();
  a.score = m.score;
  a.rmsd = m.rmsd;
  a.n_matched = static_cast<int>(m.pairs.size());
  a.matched_weight = m.weight;
  a.matched = std::move(m.pairs);
  a.start = start;
  a.start_kind = kind;
  a.iterations = iterations;
  a.surface_iterations = fit.iterations;
  a.surface_pairs = fit.pairs;
  a.surface_rmsd = ov.contact_rmsd;
  a.similarity = sol.similarity;
  a.tversky = sol.tversky;
  a.surface_similarity = ov.similarity;
  a.surface_tversky = ov.tversky;
  a.volume_similarity = sol.volume.volume_similarity;
  a.volume_tversky = sol.volume.volume_tversky;
  // a term left out of the final score is no score of 0: NaN, as surface_rmsd where no
  // point touches (JSON null, an empty CSV cell)
  const double nan = std::numeric_limits<double>::quiet_NaN();
  a.colour_similarity = sol.colour_left_out ? nan : sol.volume.colour_similarity;
  a.colour_tversky = sol.colour_left_out ? nan : sol.volume.colour_tversky;
  a.volume_steps = sol.volume_steps;
  a.probe_coverage = ov.probe_area > 0.0 ? ov.shared_area / ov.probe_area : 0.0;
  a.reference_coverage = ov.reference_area > 0.0 ? ov.shared_area / ov.reference_area : 0.0;
  return a;
}

}  // namespace

void validate(const AlignOptions& o) {
  auto positive = [](double v, const char* name) {
    if (!(std::isfinite(v) && v > 0.0)) bad(std::string(name) + " must be a finite number > 0");
  };
  auto non_negative = [](double v, const char* name) {
    if (!(std::isfinite(v) && v >= 0.0)) bad(std::string(name) + " must be a finite number >= 0");
  };
  auto at_least = [](int v, int lo, const char* name) {
    if (v < lo) bad(std::string(name) + " must be >= " + std::to_string(lo) + ", not " + std::to_string(v));
  };
  positive(o.d_max, "d_max");
  non_negative(o.alpha, "alpha");
  non_negative(o.epsilon, "epsilon");
  at_least(o.max_iterations, 1, "max_iterations");
  if (!(o.max_normal_angle > 0.0 && o.max_normal_angle <= 180.0))
    bad("max_normal_angle must be in (0, 180] degrees");
  non_negative(o.potential_weight, "potential_weight");
  non_negative(o.lipophilicity_weight, "lipophilicity_weight");
  non_negative(o.shape_weight, "shape_weight");
  non_negative(o.polar_weight, "polar_weight");
  positive(o.clique_tolerance, "clique_tolerance");
  non_negative(o.clique_min_distance, "clique_min_distance");
  at_least(o.clique_min, 3, "clique_min");
  if (o.clique_max < o.clique_min) bad("clique_max must be >= clique_min");
  at_least(o.max_cliques, 0, "max_cliques");
  at_least(o.max_starts, 0, "max_starts");
  if (o.max_starts == 0 && !o.principal_axes_starts)
    bad("no starts: set max_starts > 0 or principal_axes_starts");
  non_negative(o.start_cluster_rmsd, "start_cluster_rmsd");
  at_least(o.coarse_points, 0, "coarse_points");
  if (o.coarse_points > 0 && o.coarse_points < 3) bad("coarse_points must be 0 (no coarse stage) or >= 3");
  at_least(o.coarse_iterations, 1, "coarse_iterations");
  at_least(o.refine_starts, 1, "refine_starts");
  if (!(o.refine_fraction >= 0.0 && o.refine_fraction <= 1.0)) bad("refine_fraction must be in [0, 1]");
  non_negative(o.refine_size_ratio, "refine_size_ratio");
  at_least(o.top_k, 1, "top_k");
  non_negative(o.distinct_rmsd, "distinct_rmsd");
  at_least(o.surface_iterations, 0, "surface_iterations");
  positive(o.surface_cut, "surface_cut");
  if (!(o.surface_cut_angle > 0.0 && o.surface_cut_angle <= 180.0))
    bad("surface_cut_angle must be in (0, 180] degrees");
  positive(o.contact_tolerance, "contact_tolerance");
  if (!(o.tversky_probe_weight >= 0.0 && o.tversky_probe_weight <= 1.0))
    bad("tversky_probe_weight must be in [0, 1]");
  non_negative(o.surface_score_weight, "surface_score_weight");
  non_negative(o.volume_score_weight, "volume_score_weight");
  non_negative(o.colour_score_weight, "colour_score_weight");
  if (!(o.surface_score_weight + o.volume_score_weight + o.colour_score_weight > 0.0))
    bad("surface_score_weight, volume_score_weight and colour_score_weight must not all be 0");
  at_least(o.volume_iterations, 0, "volume_iterations");
}

void validate(const SurfaceDescriptor& s, const std::string& what) {
  const size_t n = s.points.size();
  if (n == 0) bad(what + " has no surface points");
  if (n < 3) bad(what + " has " + count(n, "surface points") + "; aligning needs at least 3");
  auto per_point = [&](size_t m, const char* name) {
    if (m != 0 && m != n)
      bad(what + " has " + count(n, "surface points") + " but " + count(m, name) + " (give one per point, or none)");
  };
  per_point(s.normals.size(), "normals");
  per_point(s.point_class.size(), "point classes");
  per_point(s.potential.size(), "potential values");
  per_point(s.lipophilicity.size(), "lipophilicity values");
  per_point(s.shape_index.size(), "shape index values");
  if (!s.atom_type.empty() && s.atom_type.size() != s.atom_xyz.size())
    bad(what + " has " + count(s.atom_xyz.size(), "atoms") + " but " + count(s.atom_type.size(), "atom types"));
  require_finite(s.points, what, "surface point");
  require_finite(s.normals, what, "normal");
  for (size_t i = 0; i < s.normals.size(); ++i)
    if (!(s.normals[i].squaredNorm() > 1e-24)) bad(what + ": the normal of point " + std::to_string(i) + " is zero");
  for (size_t i = 0; i < s.point_class.size(); ++i)
    if (s.point_class[i] < 0 || s.point_class[i] > 127)
      bad(what + ": point class " + std::to_string(s.point_class[i]) + " of point " + std::to_string(i) +
          " is not a combination of the bits 1..64");
  require_finite(s.potential, what, "the potential");
  require_finite(s.lipophilicity, what, "the lipophilicity");
  require_finite(s.shape_index, what, "the shape index");
  // In [-1, 1] by its definition, and the matcher's property space takes it unscaled (the
  // potentials saturate through tanh, it does not): a value far outside, as a damaged
  // library's state restores, put points at infinity in its search tree and crashed it.
  for (size_t i = 0; i < s.shape_index.size(); ++i)
    if (!(std::abs(s.shape_index[i]) <= 1.0 + 1e-9))
      bad(what + ": the shape index of point " + std::to_string(i) + " is " +
          format_number(s.shape_index[i]) + ", outside [-1, 1]");
  require_finite(s.atom_xyz, what, "atom");
  per_point(s.point_area.size(), "point areas");
  require_finite(s.point_area, what, "a point area");
  // an area covers nothing below 0, and the final score's early stop counts what the
  // points left could still cover by their areas
  for (size_t i = 0; i < s.point_area.size(); ++i)
    if (s.point_area[i] < 0)
      bad(what + ": the area of point " + std::to_string(i) + " is " + format_number(s.point_area[i]) +
          " Å², below 0");
  if (s.ses_radii.size() != s.ses_atoms.size())
    bad(what + " has " + count(s.ses_atoms.size(), "surface atoms") + " but " + count(s.ses_radii.size(), "radii"));
  require_finite(s.ses_atoms, what, "surface atom");
  require_finite(s.ses_radii, what, "a surface atom radius");
  if (!(s.probe_radius >= 0) || !std::isfinite(s.probe_radius))
    bad(what + ": the probe radius must be >= 0 Å (0: not known)");
  if (!s.ses_atoms.empty() && s.probe_radius == 0)
    bad(what + " has surface atoms but no probe radius");
}

struct Aligner::Impl {
  SurfaceDescriptor reference;
  AlignOptions o;
  PointSet ref;
  detail::ExactSurface ref_surface;
  detail::GaussianMolecule ref_gauss;
  double ref_size = 0.0;  // weighted_size(ref)
  mutable detail::SlotPool slots;  // of ref_surface's query caches
  detail::PointGrid grid;
  detail::NearestVoxels voxels;
  std::unique_ptr<detail::ClassTables> tables;
  bool use_normals = false;  // in the prescore
  bool surface_cached = false;  // cache_reference_surface() done
  double cos_max = -1.0;

  // Everything one probe needs, built per call so align() stays const and thread-safe.
  struct Pair {
    PointSet probe;
    detail::ExactSurface surface;
    detail::GaussianMolecule gauss;
    ScoreWeights weights;  // of the final score: the pair's, not a pose's
    detail::PropertyTerms terms;
    Matcher matcher;
    double size;  // weighted_size(probe)
    double n_full;
    Pair(const Impl& I, const SurfaceDescriptor& d)
        : probe(detail::make_point_set(d)), surface(detail::exact_surface(d, I.o, false)),
          gauss(detail::gaussian_molecule(d, surface)), weights(score_weights(I.o, I.ref_gauss, gauss)),
          terms(detail::property_terms(I.ref, probe, I.o)),
          matcher(I.ref, I.grid, probe, terms, *I.tables, I.o), size(detail::weighted_size(probe, I.o)),
          n_full(normaliser(I.ref_size, size, I.o)) {}
  };

  // The probe's subsample as prescore() reads it, in order, in single precision, the
  // coordinates as separate arrays.
  struct PrescorePoints {
    std::vector<float> x, y, z;
    std::vector<Eigen::Vector3f> n;
    std::vector<int32_t> cls;
    bool normals = false;  // both have normals and the angle test is on
  };
  PrescorePoints prescore_points(const Pair& pr, const std::vector<int32_t>& sub) const {
    PrescorePoints s;
    s.normals = use_normals && !pr.probe.n.empty();
    for (int32_t q : sub) {
      s.x.push_back(static_cast<float>(pr.probe.x[q][0]));
      s.y.push_back(static_cast<float>(pr.probe.x[q][1]));
      s.z.push_back(static_cast<float>(pr.probe.x[q][2]));
      s.n.push_back(pr.probe.n.empty() ? Eigen::Vector3f::Zero() : Eigen::Vector3f(pr.probe.n[q].cast<float>()));
      s.cls.push_back(pr.probe.cls[q]);
    }
    return s;
  }

  // Fraction-weighted count of subsample points whose (approximately) nearest reference
  // point under T is a candidate partner: a fast stand-in for one matching round. In
  // single precision, like the matcher's candidate test (it only ranks starts), and in
  // batches: transforming and locating a batch vectorise, the tests that follow do not.
  // Over the points [from, to) of pts, added to s: the sum over the points before from,
  // which a longer prescore of the same start then need not repeat (the points are
  // added one after another, so the sum is the same to the bit).
  SURFALIGN_WIDE double prescore(const PrescorePoints& pts, size_t from, size_t to, const Rigid& T,
                                 float s = 0.0f) const {
    const float d2max = static_cast<float>(o.d_max * o.d_max), inv_d2max = 1.0f / d2max,
                cos = static_cast<float>(cos_max);
    const Eigen::Matrix3f R = T.R.cast<float>();
    const Eigen::Vector3f t = T.t.cast<float>();
    constexpr int kBatch = 32;
    float yx[kBatch], yy[kBatch], yz[kBatch];
    int32_t near[kBatch];
    // read once: the stores into the batches could alias them for the compiler
    const detail::ClassTables& tab = *tables;
    const int32_t* cls = pts.cls.data();
    const Eigen::Vector3f* normal = pts.n.data();
    const bool normals = pts.normals;
    const int n = static_cast<int>(std::min(pts.x.size(), to));
    for (int b = static_cast<int>(from); b < n; b += kBatch) {
      const int m = std::min(kBatch, n - b);
      const float* px = pts.x.data() + b;
      const float* py = pts.y.data() + b;
      const float* pz = pts.z.data() + b;
      for (int i = 0; i < m; ++i) {
        yx[i] = R(0, 0) * px[i] + R(0, 1) * py[i] + R(0, 2) * pz[i] + t[0];
        yy[i] = R(1, 0) * px[i] + R(1, 1) * py[i] + R(1, 2) * pz[i] + t[1];
        yz[i] = R(2, 0) * px[i] + R(2, 1) * py[i] + R(2, 2) * pz[i] + t[2];
      }
      voxels.nearest(yx, yy, yz, m, near);
      for (int i = 0; i < m; ++i) {
        const int32_t p = near[i];
        if (p < 0) continue;
        const detail::PointGrid::Slot& r = grid.slot(p);
        const float dx = r.x[0] - yx[i], dy = r.x[1] - yy[i], dz = r.x[2] - yz[i];
        const float d2 = dx * dx + dy * dy + dz * dz;
        if (d2 >= d2max) continue;
        const int32_t c = cls[b + i];
        if (!tab.compatible[c][r.cls]) continue;
        if (normals && r.n.dot(R * normal[b + i]) < cos) continue;
        s += tab.weight[r.cls][c] * (1.0f - d2 * inv_d2max);
      }
    }
    return s;
  }

  // The rigid fits of the clique starts, not yet ranked: they depend on the two
  // molecules' atoms alone, not on the points that rank them.
  std::vector<Rigid> clique_fits(const SurfaceDescriptor& probe) const {
    std::vector<Rigid> fits;
    if (!(o.max_starts > 0 && reference.atom_xyz.size() >= 3 && probe.atom_xyz.size() >= 3 && o.max_cliques > 0))
      return fits;
    const detail::CorrespondenceGraph g = detail::correspondence_graph(
        reference.atom_xyz, reference.atom_type, probe.atom_xyz, probe.atom_type, o.clique_tolerance,
        o.clique_min_distance);
    const auto cliques = detail::correspondence_cliques(g, o.clique_min, o.clique_max, o.max_cliques);
    fits.reserve(cliques.size());
    for (size_t c = 0; c < cliques.size(); ++c) {
      const auto* first = cliques.pairs.data() + cliques.start[c];
      const auto* last = cliques.pairs.data() + cliques.start[c + 1];
      if (!spans_plane(reference.atom_xyz, first, last)) continue;
      detail::KabschSums sums;
      for (const auto* p = first; p != last; ++p) sums.add(reference.atom_xyz[p->first], probe.atom_xyz[p->second]);
      double e2 = 0.0;
      const Rigid T = sums.solve(&e2);
      // distances can agree while the atoms are mirror images: such a fit is poor
      if (std::sqrt(e2 / (last - first)) > o.clique_tolerance) continue;
      fits.push_back(T);
    }
    return fits;
  }

  // The starts: the clique fits ranked by their prescore on the probe points sub and
  // clustered, then the principal axes.
  std::vector<Start> starts(const Pair& pr, const std::vector<Rigid>& fits, const std::vector<int32_t>& sub,
                            const PoseDistance& pose) const {
    std::vector<Start> out;
    if (!fits.empty()) {
      std::vector<std::pair<double, int32_t>> ranked;  // (-prescore, fit): ascending is best first
      ranked.reserve(fits.size());
      const PrescorePoints pts = prescore_points(pr, sub);
      for (size_t c = 0; c < fits.size(); ++c)
        ranked.emplace_back(-prescore(pts, 0, kPrescorePoints, fits[c]), static_cast<int32_t>(c));
      // the best few again on the whole subsample, which ranks them more surely
      const size_t n_best = std::min(ranked.size(), static_cast<size_t>(kRescoreFactor * o.max_starts));
      std::partial_sort(ranked.begin(), ranked.begin() + n_best, ranked.end());
      ranked.resize(n_best);
      for (auto& r : ranked)
        r.first = -prescore(pts, kPrescorePoints, pts.x.size(), fits[r.second], static_cast<float>(-r.first));
      std::sort(ranked.begin(), ranked.end());
      for (const auto& r : ranked) {
        Start s;
        s.T = fits[r.second];
        s.prescore = -r.first;
        if (static_cast<int>(out.size()) >= o.max_starts) break;
        bool near = false;
        for (const Start& k : out)
          if (pose.rms(s.T, k.T) < o.start_cluster_rmsd) {
            near = true;
            break;
          }
        if (!near) out.push_back(s);
      }
    }
    if (o.principal_axes_starts)
      for (const Rigid& T : detail::principal_axes_starts(ref.x, pr.probe.x)) {
        Start s;
        s.T = T;
        s.clique = false;
        out.push_back(s);
      }
    return out;
  }

  // The final score of sol at sol->match.T (slot: a lease of ref_surface's caches); fit:
  // the surface fit that led there, if any, whose last queries the score need not repeat;
  // gauss: the Gaussian overlap at that pose, if known. beat > 0: a pose that surely
  // ranks below it is left unscored (rank score 0), and false returned.
  bool score(const Pair& pr, Solution* sol, int slot, const detail::SurfaceFit* fit = nullptr,
             const detail::GaussianOverlap* gauss = nullptr, double beat = 0.0) const {
    sol->volume = detail::volume_terms(
        ref_gauss, pr.gauss, gauss ? *gauss : detail::gaussian_overlap(ref_gauss, pr.gauss, sol->match.T, false),
        o.tversky_probe_weight);
    bool short_of = false;
    sol->overlap = detail::overlap(ref_surface, slot, pr.probe, pr.surface, sol->match.T, o, fit,
                                   beat > 0.0 ? covered_needed(pr, *sol, beat) : 0.0, &short_of);
    if (short_of) {
      sol->overlap = SurfaceOverlap();
      sol->similarity = sol->tversky = 0.0;
      return false;
    }
    combine(sol, pr.weights);
    return true;
  }

  // The probe's area on the reference (SurfaceOverlap::probe_on_reference) below which
  // sol, its volume and colour terms known, ranks below beat for certain: the ranking
  // form grows with the shared area I = min(C, A_R, A_P) <= C alone. 0: no such area
  // (the surface term weighs nothing, or the atom terms reach beat alone).
  double covered_needed(const Pair& pr, const Solution& sol, double beat) const {
    const ScoreWeights& w = pr.weights;
    if (!(w.surface > 0.0)) return 0.0;
    const VolumeOverlap& v = sol.volume;
    const double atoms = o.rank_by_tversky ? w.volume * v.volume_tversky + w.colour * v.colour_tversky
                                           : w.volume * v.volume_similarity + w.colour * v.colour_similarity;
    const double s = ((w.surface + w.volume + w.colour) * beat - atoms) / w.surface;  // the surface term needed
    if (!(s > 0.0)) return 0.0;
    const double a_p = pr.surface.total_area, a_r = ref_surface.total_area, beta = o.tversky_probe_weight;
    const double shared = o.rank_by_tversky ? s * (beta * a_p + (1.0 - beta) * a_r) : s * (a_p + a_r) / (1.0 + s);
    // to spare the rounding of the forms: never more than what surely ranks lower
    return shared * (1.0 - 1e-9);
  }

  bool has_surface(const Pair& pr) const { return ref_surface.ses && !pr.surface.atom_class.empty(); }

  // The last refinement of a matched pose on the reference's exact surface, then one
  // matching there (so score, rmsd and pairs describe the pose reported) and the final
  // score. Without surface atoms on either side only the matching stands (no final
  // score: 0), as in the paper.
  // beat: as score() takes it.
  void finish(Pair& pr, Solution* sol, bool fit, double beat = 0.0) const {
    if (!has_surface(pr)) return;
    detail::SlotPool::Lease lease(slots);
    refine_on_surface(pr, sol, fit, lease.slot());
    score(pr, sol, lease.slot(), &sol->fit, nullptr, beat);
    sol->scored = true;
  }

  // The pose the ascent of the volume terms reaches from a finished one, matched and
  // scored there; false when it took no step or leaves fewer than 3 pairs. The two are
  // then both candidates: the ascent places a second copy of a molecule where its atoms
  // lie, while a different ligand sharing a pocket's surface is better left where the
  // surface put it, and the final score decides between them.
  // beat: as score() takes it; a climbed pose that surely ranks below it is no candidate.
  bool climb(Pair& pr, const Solution& from, Solution* out, double beat = 0.0) const {
    if (o.volume_iterations <= 0 || !has_surface(pr)) return false;
    int steps = 0;
    detail::GaussianOverlap at;
    const Rigid T = detail::polish_volume(ref_gauss, pr.gauss, from.match.T, o, &steps, &at);
    if (steps == 0) return false;
    *out = Solution();
    out->match.T = T;
    out->start = from.start;
    out->iterations = from.iterations;
    // no fit: the ascent moved the pose off the one fitted, whose surface_iterations and
    // surface_pairs would describe another pose
    out->volume_steps = steps;
    {
      // scored first: the score does not depend on the matching, which a pose that
      // surely ranks below beat then need not have
      detail::SlotPool::Lease lease(slots);
      if (!score(pr, out, lease.slot(), nullptr, &at, beat)) return false;
      out->scored = true;
    }
    pr.matcher.match(T, nullptr, pr.n_full, &out->match);
    return out->match.pairs.size() >= 3;
  }

  void refine_on_surface(Pair& pr, Solution* sol, bool fit, int slot) const {
    if (fit && o.surface_iterations > 0 && sol->match.pairs.size() >= 3) {
      std::vector<int32_t> region;
      region.reserve(sol->match.pairs.size());
      for (const auto& pq : sol->match.pairs) region.push_back(pq.second);
      sol->fit = detail::fit_to_surface(ref_surface, slot, pr.probe, pr.surface.area, region,
                                        sol->match.T, o);
      Match m;
      pr.matcher.match(sol->fit.T, nullptr, pr.n_full, &m);
      if (m.pairs.size() >= 3) sol->match = std::move(m);
    }
  }

  // Keeps solutions in order (of the final score, then the matching's), dropping any
  // within distinct_rmsd of one kept, up to n.
  static std::vector<Solution> distinct(std::vector<Solution>&& sols, const PoseDistance& pose,
                                        double rmsd, size_t n, const AlignOptions& o) {
    std::stable_sort(sols.begin(), sols.end(), [&o](const Solution& a, const Solution& b) {
      const double x = a.rank_score(o), y = b.rank_score(o);
      if (x != y) return x > y;
      return a.match.score > b.match.score;
    });
    std::vector<Solution> out;
    for (Solution& s : sols) {
      if (out.size() >= n) break;
      if (s.match.pairs.size() < 3) continue;
      bool near = false;
      for (const Solution& k : out)
        if (pose.rms(s.match.T, k.match.T) <= rmsd) {
          near = true;
          break;
        }
      if (!near) out.push_back(std::move(s));
    }
    return out;
  }
};

Aligner::Aligner(SurfaceDescriptor reference, const AlignOptions& options)
    : impl_(std::make_unique<Impl>()) {
  validate(options);
  validate(reference, "the reference");
  impl_->reference = std::move(reference);
  impl_->o = options;
  impl_->ref = detail::make_point_set(impl_->reference);
  impl_->ref_size = detail::weighted_size(impl_->ref, options);
  impl_->ref_surface = detail::exact_surface(impl_->reference, options, true);
  impl_->ref_gauss = detail::gaussian_molecule(impl_->reference, impl_->ref_surface);
  impl_->grid.build(impl_->ref, options.d_max, options.d_max * kCandidateVoxelFraction);
  impl_->tables = std::make_unique<detail::ClassTables>(options);
  impl_->use_normals = !impl_->ref.n.empty() && options.max_normal_angle < 180.0;
  impl_->cos_max = std::cos(options.max_normal_angle * M_PI / 180.0);
  impl_->voxels.build(impl_->ref.x, options.d_max * (1.0 + detail::cube_half_diagonal(kVoxelFraction)),
                      options.d_max * kVoxelFraction);
}

Aligner::~Aligner() = default;
Aligner::Aligner(Aligner&&) noexcept = default;
Aligner& Aligner::operator=(Aligner&&) noexcept = default;

void Aligner::cache_reference_surface() {
  // Every probe's fit and score query the reference's SES a few points to a small cell:
  // set up once, the cells save each query most of its work.
  if (!impl_->surface_cached) detail::cache_surface(&impl_->ref_surface);
  impl_->surface_cached = true;
}

const AlignOptions& Aligner::options() const { return impl_->o; }
const SurfaceDescriptor& Aligner::reference() const { return impl_->reference; }

void check_same_preparation(const SurfaceDescriptor& reference, const SurfaceDescriptor& probe) {
  if (reference.fingerprint.empty() || probe.fingerprint.empty() ||
      reference.fingerprint == probe.fingerprint)
    return;
  // Fingerprints are "; "-separated items: name only those that differ.
  auto items = [](const std::string& f) {
    std::vector<std::string> out;
    for (size_t start = 0; start <= f.size();) {
      const size_t end = std::min(f.find("; ", start), f.size());
      out.push_back(f.substr(start, end - start));
      start = end + 2;
    }
    return out;
  };
  const auto a = items(reference.fingerprint), b = items(probe.fingerprint);
  std::string differ;
  for (size_t i = 0; i < std::max(a.size(), b.size()); ++i) {
    const std::string x = i < a.size() ? a[i] : "-", y = i < b.size() ? b[i] : "-";
    if (x != y) differ += (differ.empty() ? "" : ", ") + x + " against " + y;
  }
  bad("the reference and the probe were prepared with different options (" + differ +
      "): their points cannot be compared; prepare both alike");
}

std::vector<Alignment> Aligner::align(const SurfaceDescriptor& probe) const {
  validate(probe, "the probe");
  check_same_preparation(impl_->reference, probe);
  const Impl& I = *impl_;
  const AlignOptions& o = I.o;
  Impl::Pair pr(I, probe);
  const PoseDistance pose(probe.atom_xyz.empty() ? probe.points : probe.atom_xyz);

  std::vector<int32_t> sub = detail::farthest_point_subset(pr.probe.x, o.coarse_points);
  const bool coarse = !sub.empty();
  auto take_all_points = [&] {
    sub.resize(pr.probe.size());
    std::iota(sub.begin(), sub.end(), 0);
  };
  if (!coarse) take_all_points();
  const std::vector<Rigid> fits = I.clique_fits(probe);
  std::vector<Start> starts = I.starts(pr, fits, sub, pose);

  std::vector<Solution> rough;
  rough.reserve(starts.size());
  pr.matcher.set_exact(false);  // greedy in the search; exact_matching polishes the results
  double best = 0.0;
  auto coarse_stage = [&](const std::vector<int32_t>& points) {
    const double n_coarse = pr.n_full * points.size() / pr.probe.size();
    for (size_t s = 0; s < starts.size(); ++s) {
      Solution sol;
      sol.match = pr.matcher.iterate(starts[s].T, &points, n_coarse, o.coarse_iterations, kGiveUpFraction * best);
      sol.start = static_cast<int>(s);
      sol.iterations = sol.match.iterations;
      best = std::max(best, sol.match.score);
      rough.push_back(std::move(sol));
    }
  };
  coarse_stage(sub);
  // A subsample too sparse to meet the reference from any start (a probe many times
  // larger: a point or two of it near the reference, fewer than a match needs) scored
  // nothing and left no pose, and had ranked the clique starts by nothing; the starts
  // and the coarse stage then take all the points (the clique fits stay: only their
  // ranking depends on the points).
  if (coarse && !(best > 0.0)) {
    take_all_points();
    starts = I.starts(pr, fits, sub, pose);
    rough.clear();
    coarse_stage(sub);
  }
  // the best distinct coarse solutions: at least refine_starts (and top_k), and for a probe
  // much smaller than the reference every one within refine_fraction of the best, whose
  // order the coarse score does not settle
  const size_t n_min = static_cast<size_t>(std::max(o.refine_starts, o.top_k));
  std::vector<Solution> fine = Impl::distinct(std::move(rough), pose, o.distinct_rmsd, starts.size(), o);
  size_t n_refine = std::min(n_min, fine.size());
  const double best_coarse = fine.empty() ? 0.0 : fine.front().match.score;
  const bool small = pr.size <= o.refine_size_ratio * I.ref_size;
  while (small && n_refine < fine.size() && fine[n_refine].match.score >= o.refine_fraction * best_coarse) ++n_refine;
  fine.resize(n_refine);
  double best_fine = 0.0;
  for (Solution& sol : fine) {
    Match m = pr.matcher.iterate(sol.match.T, nullptr, pr.n_full, o.max_iterations,
                                 kFineGiveUpFraction * best_fine);
    best_fine = std::max(best_fine, m.score);
    sol.iterations += m.iterations;
    sol.match = std::move(m);
  }
  fine = Impl::distinct(std::move(fine), pose, o.distinct_rmsd, n_refine, o);
  if (o.exact_matching) {
    // the greedy solutions polished with exact matchings: what greedy costs, measured
    pr.matcher.set_exact(true);
    for (Solution& sol : fine) {
      Match m = pr.matcher.iterate(sol.match.T, nullptr, pr.n_full, o.max_iterations);
      sol.iterations += m.iterations;
      sol.match = std::move(m);
    }
  }
  // the last refinement and the final score, which then picks the top_k: the matching's
  // score ranks near-ties of different poses poorly, but what it puts far below is no
  // near-tie (and each refinement costs about a matching). With one pose asked for, a
  // pose whose final score surely stays below the best scored so far cannot be it: its
  // score stops as soon as that is certain, and what is returned is the same.
  const double best_matched = fine.empty() ? 0.0 : fine.front().match.score;
  const size_t n_fine = fine.size();
  double best_ranked = 0.0;
  auto beat = [&] { return o.top_k == 1 ? best_ranked : 0.0; };
  for (size_t i = 0; i < n_fine; ++i)
    if (fine[i].match.score >= kFinishFraction * best_matched) {
      I.finish(pr, &fine[i], true, beat());
      // only a pose distinct() can return sets the bar: one of fewer than 3 pairs is
      // dropped there, and a pose it had stopped would take its place
      if (fine[i].match.pairs.size() >= 3)
        best_ranked = std::max(best_ranked, fine[i].rank_score(o));
      Solution climbed;
      if (I.climb(pr, fine[i], &climbed, beat())) {
        best_ranked = std::max(best_ranked, climbed.rank_score(o));
        fine.push_back(std::move(climbed));
      }
    }
  // A pose the final score never saw (its matching far below the best) would be
  // returned with a final score of 0 among scored ones: up to top_k poses are those
  // scored. Without surfaces to score on, the matching alone ranks every pose, and so it
  // does where no scored pose kept the 3 pairs a pose needs (exact_matching's polish
  // can leave the best with fewer), rather than returning none.
  if (I.has_surface(pr) && std::any_of(fine.begin(), fine.end(), [](const Solution& s) {
        return s.scored && s.match.pairs.size() >= 3;
      }))
    fine.erase(std::remove_if(fine.begin(), fine.end(), [](const Solution& s) { return !s.scored; }),
               fine.end());
  fine = Impl::distinct(std::move(fine), pose, o.distinct_rmsd, static_cast<size_t>(o.top_k), o);
  std::vector<Alignment> out;
  out.reserve(fine.size());
  for (Solution& sol : fine)
    out.push_back(to_alignment(std::move(sol.match), sol.start,
                               starts[sol.start].clique ? "clique" : "principal_axes", sol.iterations,
                               sol));
  return out;
}

Alignment Aligner::match(const SurfaceDescriptor& probe, const Eigen::Matrix4d& transform) const {
  validate(probe, "the probe");
  check_same_preparation(impl_->reference, probe);
  if (!transform.allFinite()) bad("the transform is not finite");
  Impl::Pair pr(*impl_, probe);
  Solution sol;
  pr.matcher.match(Rigid::from_matrix(transform), nullptr, pr.n_full, &sol.match);
  sol.match.T = Rigid::from_matrix(transform);
  impl_->finish(pr, &sol, false);
  return to_alignment(std::move(sol.match), -1, "given", 1, sol);
}

Alignment Aligner::refine(const SurfaceDescriptor& probe, const Eigen::Matrix4d& transform) const {
  validate(probe, "the probe");
  check_same_preparation(impl_->reference, probe);
  if (!transform.allFinite()) bad("the transform is not finite");
  Impl::Pair pr(*impl_, probe);
  Solution sol;
  sol.match = pr.matcher.iterate(Rigid::from_matrix(transform), nullptr, pr.n_full, impl_->o.max_iterations);
  sol.iterations = sol.match.iterations;
  impl_->finish(pr, &sol, true);
  Solution climbed;
  if (impl_->climb(pr, sol, &climbed) && climbed.rank_score(impl_->o) > sol.rank_score(impl_->o))
    sol = std::move(climbed);
  return to_alignment(std::move(sol.match), -1, "given", sol.iterations, sol);
}

std::vector<SurfaceOverlap> Aligner::overlap(const SurfaceDescriptor& probe,
                                             const std::vector<Eigen::Matrix4d>& transforms) const {
  validate(probe, "the probe");
  check_same_preparation(impl_->reference, probe);
  if (!impl_->ref_surface.ses) bad("the reference has no surface atoms (ses_atoms) to score on");
  for (const Eigen::Matrix4d& t : transforms)
    if (!t.allFinite()) bad("a transform is not finite");
  const detail::ExactSurface p = detail::exact_surface(probe, impl_->o, false);
  const PointSet points = detail::make_point_set(probe);
  detail::SlotPool::Lease lease(impl_->slots);
  std::vector<SurfaceOverlap> out;
  out.reserve(transforms.size());
  for (const Eigen::Matrix4d& t : transforms)
    out.push_back(detail::overlap(impl_->ref_surface, lease.slot(), points, p, Rigid::from_matrix(t), impl_->o));
  return out;
}

std::vector<Alignment> align_surfaces(const SurfaceDescriptor& reference, const SurfaceDescriptor& probe,
                                      const AlignOptions& options) {
  return Aligner(reference, options).align(probe);
}

namespace {
// The checks of a one-shot score of a given pose (surface_overlap, volume_overlap).
void validate_pose(const SurfaceDescriptor& reference, const SurfaceDescriptor& probe,
                   const Eigen::Matrix4d& transform, const AlignOptions& options) {
  validate(options);
  validate(reference, "the reference");
  validate(probe, "the probe");
  if (!transform.allFinite()) bad("the transform is not finite");
}
}  // namespace

SurfaceOverlap surface_overlap(const SurfaceDescriptor& reference, const SurfaceDescriptor& probe,
                               const Eigen::Matrix4d& transform, const AlignOptions& options) {
  validate_pose(reference, probe, transform, options);
  if (reference.ses_atoms.empty()) bad("the reference has no surface atoms (ses_atoms) to score on");
  const detail::ExactSurface r = detail::exact_surface(reference, options, true),
                             p = detail::exact_surface(probe, options, false);
  return detail::overlap(r, 0, detail::make_point_set(probe), p, Rigid::from_matrix(transform), options);
}

VolumeOverlap volume_overlap(const SurfaceDescriptor& reference, const SurfaceDescriptor& probe,
                             const Eigen::Matrix4d& transform, const AlignOptions& options) {
  validate_pose(reference, probe, transform, options);
  const detail::GaussianMolecule r = detail::gaussian_molecule(reference, detail::exact_surface(reference, options, false)),
                                 p = detail::gaussian_molecule(probe, detail::exact_surface(probe, options, false));
  return detail::volume_terms(r, p, detail::gaussian_overlap(r, p, Rigid::from_matrix(transform), false),
                              options.tversky_probe_weight);
}

Alignment match_points(const SurfaceDescriptor& reference, const SurfaceDescriptor& probe,
                       const Eigen::Matrix4d& transform, const AlignOptions& options) {
  return Aligner(reference, options).match(probe, transform);
}

const std::vector<AlignOptionField>& align_option_fields() {
  using O = AlignOptions;
  auto real = [](const char* n, double O::*m, const char* unit, const char* help) {
    return AlignOptionField{n, m, nullptr, nullptr, unit, help};
  };
  auto integer = [](const char* n, int O::*m, const char* help) {
    return AlignOptionField{n, nullptr, m, nullptr, "", help};
  };
  auto boolean = [](const char* n, bool O::*m, const char* help) {
    return AlignOptionField{n, nullptr, nullptr, m, "", help};
  };
  static const std::vector<AlignOptionField> fields = {
      real("d_max", &O::d_max, "Å", "largest distance of a matched point pair"),
      real("alpha", &O::alpha, "1/Å", "α of the paper's score k/N·exp(−α·rmsd)"),
      real("epsilon", &O::epsilon, "", "iterate while the paper's score improves by more than this"),
      integer("max_iterations", &O::max_iterations, "matching and refit rounds per start (fine stage)"),
      boolean("mean_size_normalisation", &O::mean_size_normalisation,
              "N of the paper's score = mean of the two sizes instead of the smaller"),
      boolean("exact_matching", &O::exact_matching, "min-cost matchings instead of greedy ones (~3x slower)"),
      boolean("match_classes", &O::match_classes, "match (and score) only points of compatible chemistry"),
      real("max_normal_angle", &O::max_normal_angle, "degrees", "largest angle between the normals of a matched pair"),
      real("potential_weight", &O::potential_weight, "Å", "electrostatic potential mismatch, added to a pair's distance"),
      real("lipophilicity_weight", &O::lipophilicity_weight, "Å", "lipophilicity mismatch, added to a pair's distance"),
      real("shape_weight", &O::shape_weight, "Å", "shape index mismatch, added to a pair's distance"),
      real("polar_weight", &O::polar_weight, "", "a pair sharing a donor or acceptor feature counts 1 + this in k"),
      real("clique_tolerance", &O::clique_tolerance, "Å", "distance tolerance of the start cliques of atoms"),
      real("clique_min_distance", &O::clique_min_distance, "Å", "shortest atom distance the start cliques use"),
      integer("clique_min", &O::clique_min, "smallest start clique, atoms"),
      integer("clique_max", &O::clique_max, "largest start clique, atoms"),
      integer("max_cliques", &O::max_cliques, "cliques enumerated"),
      integer("max_starts", &O::max_starts, "clique starts kept after ranking and clustering"),
      boolean("principal_axes_starts", &O::principal_axes_starts, "add the 4 principal-axes starts"),
      real("start_cluster_rmsd", &O::start_cluster_rmsd, "Å", "starts that move the probe atoms less apart are one"),
      integer("coarse_points", &O::coarse_points, "probe points of the coarse stage (0: none)"),
      integer("coarse_iterations", &O::coarse_iterations, "rounds of the coarse stage"),
      integer("refine_starts", &O::refine_starts, "poses refined on all points, and given the final score (>= top_k)"),
      real("refine_fraction", &O::refine_fraction, "",
           "coarse poses scoring at least this fraction of the best are refined too (1: refine_starts only)"),
      real("refine_size_ratio", &O::refine_size_ratio, "",
           "refine_fraction applies when the probe has at most this fraction of the reference's points"),
      integer("top_k", &O::top_k, "distinct poses returned"),
      real("distinct_rmsd", &O::distinct_rmsd, "Å", "poses that move the probe atoms less apart are one"),
      integer("surface_iterations", &O::surface_iterations,
              "rounds of the last refinement on the reference's exact SES (0: none)"),
      real("surface_cut", &O::surface_cut, "Å", "points farther from the reference's SES sit out a refinement round"),
      real("surface_cut_angle", &O::surface_cut_angle, "degrees",
           "points whose normal turns more from the SES's sit out a round"),
      real("contact_tolerance", &O::contact_tolerance, "Å",
           "the final score: a point at d from the other's SES counts (1 − (d/this)²)"),
      real("tversky_probe_weight", &O::tversky_probe_weight, "",
           "β of every tversky form: overlap / (β·probe's own + (1 − β)·reference's own)"),
      real("surface_score_weight", &O::surface_score_weight, "",
           "weight of surface_similarity (shared SES area) in the final score"),
      real("volume_score_weight", &O::volume_score_weight, "",
           "weight of volume_similarity (heavy-atom Gaussian overlap) in the final score"),
      real("colour_score_weight", &O::colour_score_weight, "",
           "weight of colour_similarity (donor-like/acceptor-like/aromatic Gaussians) in the final score"),
      integer("volume_iterations", &O::volume_iterations,
              "steps of the rigid ascent of the volume and colour terms from each pose (0: none)"),
      boolean("rank_by_tversky", &O::rank_by_tversky,
              "order the poses (and a screen's library) by tversky, not similarity: fragment searches"),
  };
  return fields;
}

}  // namespace surfalign
