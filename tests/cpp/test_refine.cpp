// The last refinement (the probe's matched points fitted onto the reference's exact SES)
// and the final score, on real surfaces: the SES mesh and uniform points of small
// synthetic molecules (atom chains), so that a moved copy is a new sampling.
#include "refine.hpp"
#include "surfalign/alignment.hpp"
#include "surfalign/points.hpp"
#include "surfalign/ses.hpp"
#include "surfalign/surface.hpp"
#include "synthetic.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <random>
#include <thread>
#include <vector>

namespace {

using surfalign::AlignOptions;
using surfalign::SurfaceDescriptor;
using Eigen::Matrix3d;
using Eigen::Matrix4d;
using Eigen::Vector3d;

constexpr double kProbe = 1.4;

using surfalign_test::apply;
using surfalign_test::rigid;

double rms_after(const std::vector<Vector3d>& x, const Matrix4d& a, const std::vector<Vector3d>& truth) {
  double s = 0.0;
  for (size_t i = 0; i < x.size(); ++i) s += (apply(a, x[i]) - truth[i]).squaredNorm();
  return std::sqrt(s / x.size());
}

// The descriptor of atoms as the pipeline prepares it: the SES mesh, uniform points at
// 2 Å, their cell areas, a class per point from its nearest atom.
SurfaceDescriptor prepared(const std::vector<Vector3d>& atoms) {
  const int32_t classes[3] = {surfalign::point_apolar, surfalign::point_donor, surfalign::point_acceptor};
  const std::vector<double> radii(atoms.size(), 1.7);
  surfalign::SurfaceOptions so;
  so.probe_radius = kProbe;
  so.threads = 1;
  const surfalign::SurfaceMesh mesh = surfalign::ses_mesh(atoms, radii, so);
  const surfalign::SurfacePoints p = surfalign::uniform_points(mesh.mesh, mesh.nearest_atom);
  SurfaceDescriptor d;
  d.points = p.positions;
  d.normals = p.normals;
  d.point_area = p.cell_area;
  for (int32_t a : p.nearest_atom) d.point_class.push_back(classes[(a < 0 ? 0 : a) % 3]);
  d.atom_xyz = atoms;
  for (size_t a = 0; a < atoms.size(); ++a) d.atom_type.push_back(static_cast<int32_t>(a % 3));
  d.ses_atoms = atoms;
  d.ses_radii = radii;
  d.probe_radius = kProbe;
  return d;
}

// Coordinates moved by T and written with 4 decimals, as a file would hold them.
std::vector<Vector3d> moved_and_rounded(const std::vector<Vector3d>& x, const Matrix4d& T) {
  std::vector<Vector3d> out;
  for (const auto& p : x) {
    Vector3d y = apply(T, p);
    for (int k = 0; k < 3; ++k) y[k] = std::round(y[k] * 1e4) / 1e4;
    out.push_back(y);
  }
  return out;
}

// What a fit or a score of a probe on the reference reads, for a new sampling of the
// reference's own atoms in place: the reference's exact surface, the probe's areas and
// classes, its points.
struct CopyOnReference {
  surfalign::detail::ExactSurface surface, own;
  surfalign::detail::PointSet points;
};
CopyOnReference copy_on_reference(const SurfaceDescriptor& ref, const std::vector<Vector3d>& atoms,
                                  const AlignOptions& o) {
  const SurfaceDescriptor probe = prepared(moved_and_rounded(atoms, Matrix4d::Identity()));
  return {surfalign::detail::exact_surface(ref, o, true), surfalign::detail::exact_surface(probe, o, false),
          surfalign::detail::make_point_set(probe)};
}

class Refinement : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    atoms_ = new std::vector<Vector3d>(surfalign_test::atom_chain(12, 5));
    ref_ = new SurfaceDescriptor(prepared(*atoms_));
  }
  static void TearDownTestSuite() {
    delete atoms_;
    delete ref_;
  }
  static std::vector<Vector3d>* atoms_;
  static SurfaceDescriptor* ref_;
};
std::vector<Vector3d>* Refinement::atoms_ = nullptr;
SurfaceDescriptor* Refinement::ref_ = nullptr;

// The matched pose of a new sampling is as good as the spacing allows (a few tenths of an
// Å); on the exact surface it lands on itself.
TEST_F(Refinement, MovedCopyWithNewSamplingLandsOnItself) {
  const Matrix4d M = rigid({1, -2, 0.5}, 2.1, {3.3, -1.2, 7.9});
  const std::vector<Vector3d> moved = moved_and_rounded(*atoms_, M);
  const SurfaceDescriptor probe = prepared(moved);
  AlignOptions without;
  without.surface_iterations = 0;
  const auto a = surfalign::align_surfaces(*ref_, probe);
  const auto b = surfalign::align_surfaces(*ref_, probe, without);
  ASSERT_FALSE(a.empty());
  ASSERT_FALSE(b.empty());
  const double refined = rms_after(moved, a[0].transform, *atoms_);
  const double matched = rms_after(moved, b[0].transform, *atoms_);
  EXPECT_LT(refined, 0.05) << "matched only: " << matched;
  EXPECT_LT(refined, matched);
  EXPECT_GT(a[0].surface_iterations, 0);
  EXPECT_LT(a[0].surface_rmsd, 0.05);
  // a copy covers itself: the final score is near 1 and ranks this pose first
  EXPECT_GT(a[0].similarity, 0.9);
  EXPECT_GT(a[0].probe_coverage, 0.9);
  EXPECT_GT(a[0].reference_coverage, 0.9);
  for (size_t i = 1; i < a.size(); ++i) EXPECT_LE(a[i].similarity, a[0].similarity);
}

// The fit stops at the first round that moves the points by less than its tolerance
// (0.05 Å): a copy set 0.025 Å off its own surface comes back in one round and the
// second only confirms it, where a tolerance at the mesh's own precision went on.
TEST_F(Refinement, FitConvergesInOneRoundFromHundredthsOfAnAngstromOff) {
  AlignOptions o;
  const surfalign::detail::ExactSurface surface = surfalign::detail::exact_surface(*ref_, o, true);
  const surfalign::detail::PointSet points = surfalign::detail::make_point_set(*ref_);
  std::vector<int32_t> region(points.size());
  for (int i = 0; i < points.size(); ++i) region[i] = i;
  surfalign::detail::Rigid off;
  off.t = Vector3d(0.015, -0.01, 0.017);
  const surfalign::detail::SurfaceFit f =
      surfalign::detail::fit_to_surface(surface, 0, points, surface.area, region, off, o);
  EXPECT_EQ(f.iterations, 1);
  EXPECT_LT(f.T.t.norm() + (f.T.R - Matrix3d::Identity()).norm(), 0.02);
}

// The final score at a fit's pose reads the surface's answers of the fit's last round
// instead of asking again: the same bits as a score that queries every point, and none
// of them taken for another pose.
TEST_F(Refinement, ScoreReusingTheFitsLastAnswersIsTheSameToTheBit) {
  const AlignOptions o;
  const CopyOnReference c = copy_on_reference(*ref_, *atoms_, o);
  std::vector<int32_t> region;
  for (int i = 0; i < c.points.size(); i += 2) region.push_back(i);
  surfalign::detail::Rigid off;
  off.R = Eigen::AngleAxisd(0.05, Vector3d(1, 2, -1).normalized()).toRotationMatrix();
  off.t = Vector3d(0.2, -0.3, 0.1);
  const surfalign::detail::SurfaceFit f =
      surfalign::detail::fit_to_surface(c.surface, 0, c.points, c.own.area, region, off, o);
  ASSERT_FALSE(f.last.point.empty());
  EXPECT_TRUE(std::is_sorted(f.last.point.begin(), f.last.point.end()));
  const auto fresh = surfalign::detail::overlap(c.surface, 0, c.points, c.own, f.T, o);
  const auto reused = surfalign::detail::overlap(c.surface, 0, c.points, c.own, f.T, o, &f);
  EXPECT_GT(fresh.probe_on_reference, 0.0);
  EXPECT_EQ(fresh.probe_on_reference, reused.probe_on_reference);
  EXPECT_EQ(fresh.similarity, reused.similarity);
  // at another pose the answers are not used
  const auto elsewhere = surfalign::detail::overlap(c.surface, 0, c.points, c.own, off, o, &f);
  EXPECT_EQ(elsewhere.probe_on_reference, surfalign::detail::overlap(c.surface, 0, c.points, c.own, off, o).probe_on_reference);
}

// A fragment (the first atoms of the chain, sampled on its own: its surface closes where
// the parent's goes on) refined from near its place stays there: the points off the
// parent's surface are cut, not pulled onto it.
TEST_F(Refinement, PartialMatchStaysPartial) {
  const std::vector<Vector3d> part(atoms_->begin(), atoms_->begin() + 5);
  const Matrix4d M = rigid({0.3, 1, -1}, -0.9, {-4.0, 2.5, 1.0});
  const std::vector<Vector3d> moved = moved_and_rounded(part, M);
  const SurfaceDescriptor probe = prepared(moved);
  const Matrix4d off = rigid({1, 1, 0}, 0.08, {0.25, -0.15, 0.1}) * M.inverse();
  surfalign::Aligner aligner(*ref_);
  const surfalign::Alignment r = aligner.refine(probe, off);
  EXPECT_LT(rms_after(moved, r.transform, part), 0.15)
      << "started " << rms_after(moved, off, part) << " Å off";
  // the fit itself (without the volume ascent, whose pose reports no fit): only the
  // points on the parent's surface were fitted
  AlignOptions fit_only;
  fit_only.volume_iterations = 0;
  const surfalign::Alignment f = surfalign::Aligner(*ref_, fit_only).refine(probe, off);
  EXPECT_GT(f.surface_pairs, 0);
  EXPECT_LT(f.surface_pairs, static_cast<int>(probe.points.size()));
  // most of the fragment lies on its parent, a small part of the parent on the fragment
  EXPECT_GT(r.probe_coverage, 0.5);
  EXPECT_LT(r.reference_coverage, 0.6);
  EXPECT_GT(r.tversky, r.similarity);
}

// rank_by_tversky orders the poses of a fragment by the probe-weighted final score,
// the default by the symmetric one. On this fragment (six atoms of the chain, moved)
// the two forms prefer different poses (they weigh the three terms differently), so
// an option that were ignored would fail here; should a change of the candidates make
// them agree on it, choose another fragment where they differ.
TEST_F(Refinement, RankByTverskyOrdersPosesByTversky) {
  const std::vector<Vector3d> part(atoms_->begin() + 1, atoms_->begin() + 7);
  const SurfaceDescriptor probe = prepared(moved_and_rounded(part, rigid({0.3, 1, -1}, -1.8, {-4.0, 2.5, 1.0})));
  AlignOptions by_similarity, by_tversky;
  by_similarity.top_k = by_tversky.top_k = 5;
  by_tversky.rank_by_tversky = true;
  const auto s = surfalign::Aligner(*ref_, by_similarity).align(probe);
  const auto t = surfalign::Aligner(*ref_, by_tversky).align(probe);
  ASSERT_GE(s.size(), 2u);
  ASSERT_GE(t.size(), 2u);
  for (size_t i = 1; i < s.size(); ++i) EXPECT_LE(s[i].similarity, s[i - 1].similarity) << i;
  for (size_t i = 1; i < t.size(); ++i) EXPECT_LE(t[i].tversky, t[i - 1].tversky) << i;
  // both score the same candidates: each rank 1 is the best of all by its own form
  for (const auto* list : {&s, &t})
    for (const auto& a : *list) {
      EXPECT_LE(a.tversky, t[0].tversky);
      EXPECT_LE(a.similarity, s[0].similarity);
    }
  EXPECT_GT(t[0].tversky, s[0].tversky);
  EXPECT_LT(t[0].similarity, s[0].similarity);
}

TEST_F(Refinement, ScoreIsBoundedAndSymmetric) {
  const std::vector<Vector3d> part(atoms_->begin(), atoms_->begin() + 6);
  const SurfaceDescriptor frag = prepared(part);
  AlignOptions o, swapped;
  swapped.tversky_probe_weight = 1.0 - o.tversky_probe_weight;
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int k = 0; k < 6; ++k) {
    const Matrix4d T = k == 0 ? Matrix4d::Identity()
                              : rigid({g(rng), g(rng), g(rng)}, 0.1 * k * g(rng), 0.2 * k * Vector3d(g(rng), g(rng), g(rng)));
    const auto a = surfalign::surface_overlap(*ref_, frag, T, o);
    const auto b = surfalign::surface_overlap(frag, *ref_, T.inverse(), swapped);
    for (double v : {a.similarity, a.tversky, b.similarity, b.tversky}) {
      EXPECT_GE(v, 0.0);
      EXPECT_LE(v, 1.0);
    }
    EXPECT_EQ(a.shared_area, std::min({a.probe_on_reference, a.reference_area, a.probe_area}));
    // the shared patch measured on either side: the same up to the tolerance's reading
    // of each side's sampling; in place closely, and moved off the patch's edge (where
    // a point lies just within or beyond the tolerance) reads differently from either
    // side's points (over 28 pairs of a real series the surface term's two orders
    // differ by at most 0.10: README, "the final score")
    const double area_tol = k == 0 ? 0.05 : 0.2, tol = k == 0 ? 0.03 : 0.1;
    EXPECT_NEAR(a.shared_area, b.shared_area, area_tol * a.probe_area) << k;
    EXPECT_NEAR(a.similarity, b.similarity, tol) << k;
    EXPECT_NEAR(a.tversky, b.tversky, k == 0 ? 0.05 : 0.1) << k;
    EXPECT_LE(a.similarity, a.tversky + 1e-12);  // the small probe is weighted: it scores higher
    if (k == 0) {
      // the fragment in its place: most of it lies on the parent, a small part of the parent on it
      EXPECT_GT(a.shared_area / a.probe_area, 0.6);
      EXPECT_GT(a.tversky, 0.6);
      EXPECT_LT(a.similarity, 0.7);
    }
  }
  // itself: 1 (up to the mesh); far away: 0
  const auto self = surfalign::surface_overlap(*ref_, *ref_, Matrix4d::Identity(), o);
  EXPECT_GT(self.similarity, 0.97);
  EXPECT_LE(self.similarity, 1.0);
  EXPECT_NEAR(self.similarity, self.tversky, 0.02);
  const auto far = surfalign::surface_overlap(*ref_, frag, rigid({0, 0, 1}, 0.0, {30, 0, 0}), o);
  EXPECT_EQ(far.similarity, 0.0);
  EXPECT_EQ(far.tversky, 0.0);
}

// Aligner::overlap (many poses on the reference's surface built once, as the multiple
// alignment scores them) gives surface_overlap's figures pose by pose.
TEST_F(Refinement, AlignerOverlapOfManyPosesEqualsSurfaceOverlap) {
  const std::vector<Vector3d> part(atoms_->begin(), atoms_->begin() + 6);
  const SurfaceDescriptor frag = prepared(part);
  const surfalign::Aligner aligner(*ref_);
  std::vector<Matrix4d> poses = {Matrix4d::Identity(), rigid({0, 1, 1}, 0.3, {0.4, 0.0, -0.2}),
                                 rigid({0, 0, 1}, 0.0, {30, 0, 0})};
  const auto many = aligner.overlap(frag, poses);
  ASSERT_EQ(many.size(), poses.size());
  for (size_t k = 0; k < poses.size(); ++k) {
    const auto one = surfalign::surface_overlap(*ref_, frag, poses[k]);
    EXPECT_DOUBLE_EQ(many[k].similarity, one.similarity) << k;
    EXPECT_DOUBLE_EQ(many[k].tversky, one.tversky) << k;
    EXPECT_DOUBLE_EQ(many[k].shared_area, one.shared_area) << k;
  }
  EXPECT_GT(many[0].similarity, many[1].similarity);
  EXPECT_EQ(many[2].similarity, 0.0);
  EXPECT_TRUE(aligner.overlap(frag, {}).empty());
  poses[1](0, 3) = std::nan("");
  EXPECT_THROW(aligner.overlap(frag, poses), std::invalid_argument);
}

// contact_rmsd: the RMS distance of the points that count in the shared area, so ~0 for
// a copy in place, about the offset for a copy moved off, none (NaN) where nothing
// touches; every pose scored reports it as surface_rmsd, fitted or climbed (one left
// unscored, similarity 0, has none).
TEST_F(Refinement, ContactRmsdIsThePatchsDistanceAtThePoseReported) {
  const auto self = surfalign::surface_overlap(*ref_, *ref_, Matrix4d::Identity());
  const auto off = surfalign::surface_overlap(*ref_, *ref_, rigid({0, 0, 1}, 0.0, {0.3, 0.0, 0.0}));
  const auto far = surfalign::surface_overlap(*ref_, *ref_, rigid({0, 0, 1}, 0.0, {30, 0, 0}));
  EXPECT_LT(self.contact_rmsd, 0.02);
  EXPECT_GT(off.contact_rmsd, self.contact_rmsd);
  EXPECT_LT(off.contact_rmsd, 0.3);
  EXPECT_TRUE(std::isnan(far.contact_rmsd));
  const std::vector<Vector3d> moved = moved_and_rounded(*atoms_, rigid({1, -2, 0.5}, 2.1, {3.3, -1.2, 7.9}));
  AlignOptions o;
  o.top_k = 5;
  const auto poses = surfalign::align_surfaces(*ref_, prepared(moved), o);
  ASSERT_FALSE(poses.empty());
  EXPECT_GT(poses[0].similarity, 0.0);
  for (const auto& a : poses) {
    const double at_pose = surfalign::surface_overlap(*ref_, prepared(moved), a.transform).contact_rmsd;
    if (a.similarity > 0.0)
      EXPECT_DOUBLE_EQ(a.surface_rmsd, at_pose) << "volume steps " << a.volume_steps;
    else
      EXPECT_TRUE(std::isnan(a.surface_rmsd));
  }
}

// A final score asked to reach a need stops only where it surely cannot (what the
// points walked cover and the areas of those left fall short), and otherwise gives the
// bits of a score asked for nothing.
TEST_F(Refinement, ScoreStopsShortOnlyWhereItCannotReachTheNeed) {
  const AlignOptions o;
  const CopyOnReference c = copy_on_reference(*ref_, *atoms_, o);
  const auto off = surfalign::detail::Rigid::from_matrix(rigid({1, 2, -1}, 0.1, {0.3, -0.4, 0.2}));
  const auto fresh = surfalign::detail::overlap(c.surface, 0, c.points, c.own, off, o);
  const double covered = fresh.probe_on_reference;
  ASSERT_GT(covered, 0.0);
  for (const double need : {0.0, 0.5 * covered, covered}) {
    bool short_of = true;
    const auto r = surfalign::detail::overlap(c.surface, 0, c.points, c.own, off, o, nullptr, need, &short_of);
    EXPECT_FALSE(short_of) << need;
    EXPECT_EQ(r.probe_on_reference, covered) << need;
    EXPECT_EQ(r.similarity, fresh.similarity) << need;
    EXPECT_EQ(r.contact_rmsd, fresh.contact_rmsd) << need;
  }
  // more than the whole probe's area: certain before the first point
  bool short_of = false;
  surfalign::detail::overlap(c.surface, 0, c.points, c.own, off, o, nullptr, c.own.total_area * 1.01, &short_of);
  EXPECT_TRUE(short_of);
  // above what it covers: stopped, or walked to the end and the same bits
  const auto r = surfalign::detail::overlap(c.surface, 0, c.points, c.own, off, o, nullptr, covered * 1.2, &short_of);
  if (!short_of) EXPECT_EQ(r.probe_on_reference, covered);
}

// With one pose asked for (top_k 1), the final scores of the poses that surely rank
// below the best scored so far stop short; the pose returned is the first of two asked
// for, to the bit, whichever form ranks.
TEST_F(Refinement, OnePoseAskedForIsTheFirstOfTwoToTheBit) {
  const std::vector<Vector3d> six(atoms_->begin() + 1, atoms_->begin() + 7);
  const std::vector<Vector3d> five(atoms_->begin() + 6, atoms_->begin() + 11);
  const std::vector<SurfaceDescriptor> probes = {
      prepared(moved_and_rounded(*atoms_, rigid({1, -2, 0.5}, 2.1, {3.3, -1.2, 7.9}))),
      prepared(moved_and_rounded(six, rigid({0.3, 1, -1}, -1.8, {-4.0, 2.5, 1.0}))),
      prepared(moved_and_rounded(five, rigid({-1, 0.2, 0.4}, 0.7, {1.0, -3.0, 2.0}))),
      prepared(moved_and_rounded(surfalign_test::atom_chain(9, 11), rigid({0, 1, 1}, 1.1, {2.0, 0.5, -1.5})))};
  for (const bool tversky : {false, true}) {
    AlignOptions one, two;
    one.rank_by_tversky = two.rank_by_tversky = tversky;
    one.top_k = 1;
    two.top_k = 2;
    const surfalign::Aligner a(*ref_, one), b(*ref_, two);
    for (size_t k = 0; k < probes.size(); ++k) {
      const auto x = a.align(probes[k]), y = b.align(probes[k]);
      ASSERT_EQ(x.size(), 1u);
      ASSERT_FALSE(y.empty());
      EXPECT_EQ(x[0].transform, y[0].transform) << k << " " << tversky;
      EXPECT_EQ(x[0].similarity, y[0].similarity) << k;
      EXPECT_EQ(x[0].tversky, y[0].tversky) << k;
      EXPECT_EQ(x[0].surface_similarity, y[0].surface_similarity) << k;
      EXPECT_EQ(x[0].volume_similarity, y[0].volume_similarity) << k;
      EXPECT_EQ(x[0].colour_similarity, y[0].colour_similarity) << k;
      EXPECT_EQ(x[0].score, y[0].score) << k;
      EXPECT_EQ(x[0].matched, y[0].matched) << k;
      EXPECT_EQ(x[0].volume_steps, y[0].volume_steps) << k;
    }
  }
}

// An exact overlay scores above the same overlay 0.3 Å off, for every probe.
TEST_F(Refinement, ScoreSeparatesExactFromApproximateOverlays) {
  const auto exact = surfalign::surface_overlap(*ref_, *ref_, Matrix4d::Identity());
  const auto approx = surfalign::surface_overlap(*ref_, *ref_, rigid({0, 0, 1}, 0.0, {0.3, 0.0, 0.0}));
  EXPECT_GT(exact.similarity - approx.similarity, 0.15);
}

// align() is const and thread-safe: more threads than the reference's query-cache slots
// wait for a slot and get what one thread gets.
TEST_F(Refinement, AlignerFromMoreThreadsThanCacheSlotsGivesTheSameResults) {
  surfalign::Aligner aligner(*ref_);
  std::vector<SurfaceDescriptor> probes;
  for (double k : {0.0, 1.0})
    probes.push_back(prepared(moved_and_rounded(*atoms_, rigid({1.0, k, 2.0}, 0.7 + k, {k, 2.0, -1.0}))));
  std::vector<std::vector<surfalign::Alignment>> serial;
  for (const auto& p : probes) serial.push_back(aligner.align(p));
  constexpr int kThreads = surfalign::SesDistance::kCacheSlots + 2;
  std::vector<std::vector<surfalign::Alignment>> parallel(kThreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t)
    threads.emplace_back([&, t] { parallel[t] = aligner.align(probes[t % probes.size()]); });
  for (auto& th : threads) th.join();
  for (int t = 0; t < kThreads; ++t) {
    const auto& want = serial[t % probes.size()];
    ASSERT_EQ(parallel[t].size(), want.size());
    for (size_t i = 0; i < want.size(); ++i) {
      EXPECT_EQ(parallel[t][i].transform, want[i].transform);
      EXPECT_EQ(parallel[t][i].similarity, want[i].similarity);
    }
  }
}

// The bug: a probe of unknown chemistry (XYZR input: every point class 0) against a
// reference with features had its colour counted as 0 in the final score, which fell
// well below either molecule's score against one of its own kind.
TEST_F(Refinement, UnknownChemistryOfOneMoleculeLeftTheColourIn) {
  SurfaceDescriptor bare = *ref_;
  std::fill(bare.point_class.begin(), bare.point_class.end(), 0);
  for (const bool probe_bare : {true, false}) {
    const SurfaceDescriptor& reference = probe_bare ? *ref_ : bare;
    const SurfaceDescriptor& probe = probe_bare ? bare : *ref_;
    surfalign::Aligner aligner(reference);
    const auto a = aligner.refine(probe, Matrix4d::Identity());
    EXPECT_TRUE(std::isnan(a.colour_similarity)) << probe_bare;
    const surfalign::AlignOptions o;
    EXPECT_NEAR(a.similarity,
                (o.surface_score_weight * a.surface_similarity + o.volume_score_weight * a.volume_similarity) /
                    (o.surface_score_weight + o.volume_score_weight),
                1e-12);
    EXPECT_GT(a.similarity, 0.9);  // the molecule on itself
  }
}

// The bug: the cells of the reference's exact surface filled its whole box, so two
// fragments of one record far apart (a ligand and a stray ion) cost memory by the
// box's volume: gigabytes, or out of memory, in the Aligner's constructor.
TEST_F(Refinement, FarApartFragmentsFilledTheCellGridOfTheirBox) {
  SurfaceDescriptor two = *ref_;
  const Vector3d far(1e4, 1e4, 1e4);
  two.ses_atoms.push_back(far);
  two.ses_radii.push_back(1.7);
  const auto s = surfalign::detail::exact_surface(two, surfalign::AlignOptions{}, true);
  EXPECT_LE(static_cast<double>(s.nx) * s.ny * s.nz, 8.0 * two.ses_atoms.size() + 4096.0);
  // the molecule's own surface reads as it did (the far atom has no points of its own)
  surfalign::Aligner alone(*ref_);
  const auto a = alone.overlap(*ref_, {Matrix4d::Identity()});
  for (const bool many_probes : {false, true}) {
    surfalign::Aligner with(two);
    if (many_probes) with.cache_reference_surface();
    const auto b = with.overlap(*ref_, {Matrix4d::Identity()});
    EXPECT_NEAR(a[0].similarity, b[0].similarity, 1e-12) << many_probes;
    EXPECT_NEAR(a[0].shared_area, b[0].shared_area, 1e-9) << many_probes;
  }
}

TEST_F(Refinement, WithoutSurfaceAtomsTheScoreIsRefused) {
  SurfaceDescriptor bare = *ref_;
  bare.ses_atoms.clear();
  bare.ses_radii.clear();
  bare.probe_radius = 0.0;
  EXPECT_THROW(surfalign::surface_overlap(bare, *ref_, Matrix4d::Identity()), std::invalid_argument);
  // the alignment still runs, on the matching alone
  const auto a = surfalign::align_surfaces(bare, *ref_);
  ASSERT_FALSE(a.empty());
  EXPECT_EQ(a[0].surface_iterations, 0);
  EXPECT_EQ(a[0].similarity, 0.0);
}

}  // namespace
