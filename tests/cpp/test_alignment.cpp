// The alignment stage on point sets built here: Kabsch fits, the score formula, greedy
// and exact matching on hand-made sets, Bron–Kerbosch against brute force, and whole
// alignments of synthetic "molecules" (points on unions of spheres around a random atom
// chain): a moved copy, a moved fragment, distinct top-k, property rules, bad input.
#include "surfalign/alignment.hpp"

#include "matching.hpp"
#include "starts.hpp"
#include "synthetic.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <stdexcept>
#include <vector>

namespace {

using surfalign::AlignOptions;
using surfalign::Alignment;
using surfalign::SurfaceDescriptor;
using Eigen::Matrix3d;
using Eigen::Matrix4d;
using Eigen::Vector3d;

using surfalign_test::apply;
using surfalign_test::rigid;

double rms_between(const std::vector<Vector3d>& x, const Matrix4d& a, const Matrix4d& b) {
  double s = 0.0;
  for (const auto& p : x) s += (apply(a, p) - apply(b, p)).squaredNorm();
  return std::sqrt(s / x.size());
}

std::vector<Vector3d> random_points(int n, std::mt19937& rng, double spread = 5.0) {
  std::uniform_real_distribution<double> u(-spread, spread);
  std::vector<Vector3d> x(n);
  for (auto& p : x) p = {u(rng), u(rng), u(rng)};
  return x;
}

// A synthetic molecule: a self-avoiding chain of atoms 1.5 Å apart; its "surface" is
// Fibonacci points (~2 Å apart) on spheres of radius 1.8 Å around the atoms, those inside
// another sphere dropped; each point keeps its atom's class.
struct Molecule {
  SurfaceDescriptor d;
  std::vector<int> owner;  // per point: atom
};

Molecule make_molecule(int n_atoms, unsigned seed) {
  const std::vector<Vector3d> atoms = surfalign_test::atom_chain(n_atoms, seed);
  const double r = 1.8, spacing_area = 2.0 * 2.0 * std::sqrt(3.0) / 2.0;
  const int per_sphere = static_cast<int>(std::round(4.0 * M_PI * r * r / spacing_area));
  Molecule m;
  const int32_t classes[3] = {surfalign::point_apolar, surfalign::point_donor, surfalign::point_acceptor};
  for (size_t a = 0; a < atoms.size(); ++a) {
    for (int i = 0; i < per_sphere; ++i) {
      const double z = 1.0 - (2.0 * i + 1.0) / per_sphere;
      const double phi = i * M_PI * (3.0 - std::sqrt(5.0)) + a;  // a: a different phase per atom
      const Vector3d u(std::sqrt(1 - z * z) * std::cos(phi), std::sqrt(1 - z * z) * std::sin(phi), z);
      const Vector3d p = atoms[a] + r * u;
      bool buried = false;
      for (size_t b = 0; b < atoms.size(); ++b)
        if (b != a && (atoms[b] - p).norm() < r) buried = true;
      if (buried) continue;
      m.d.points.push_back(p);
      m.d.normals.push_back(u);
      m.d.point_class.push_back(classes[a % 3]);
      m.owner.push_back(static_cast<int>(a));
    }
    m.d.atom_xyz.push_back(atoms[a]);
    m.d.atom_type.push_back(static_cast<int32_t>(a % 3));
  }
  return m;
}

// The descriptor moved by T, its points shuffled by perm (new index i holds old perm[i]).
SurfaceDescriptor moved(const SurfaceDescriptor& d, const Matrix4d& T, const std::vector<int>& perm) {
  SurfaceDescriptor o;
  const Matrix3d R = T.topLeftCorner<3, 3>();
  for (int i : perm) {
    o.points.push_back(apply(T, d.points[i]));
    o.normals.push_back(R * d.normals[i]);
    o.point_class.push_back(d.point_class[i]);
  }
  for (const auto& a : d.atom_xyz) o.atom_xyz.push_back(apply(T, a));
  o.atom_type = d.atom_type;
  return o;
}

std::vector<int> shuffled(int n, unsigned seed) {
  std::vector<int> p(n);
  std::iota(p.begin(), p.end(), 0);
  std::mt19937 rng(seed);
  std::shuffle(p.begin(), p.end(), rng);
  return p;
}

// ---------------------------------------------------------------- Kabsch

TEST(Kabsch, RecoversKnownRotation) {
  std::mt19937 rng(1);
  const auto x = random_points(20, rng);
  const Matrix4d M = rigid({1, 2, 3}, 2.5, {4, -3, 7});
  std::vector<Vector3d> y;
  for (const auto& p : x) y.push_back(apply(M, p));
  const Matrix4d T = surfalign::kabsch(y, x);
  EXPECT_LT((T - M).norm(), 1e-9);
  EXPECT_NEAR((T.topLeftCorner<3, 3>().determinant()), 1.0, 1e-12);
}

TEST(Kabsch, MirroredTargetGivesBestProperRotation) {
  std::mt19937 rng(2);
  const auto x = random_points(15, rng);
  std::vector<Vector3d> y;
  for (const auto& p : x) y.push_back({-p[0], p[1], p[2]});  // a reflection: no rotation reaches it
  const Matrix4d T = surfalign::kabsch(y, x);
  const Matrix3d R = T.topLeftCorner<3, 3>();
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  EXPECT_LT((R.transpose() * R - Matrix3d::Identity()).norm(), 1e-12);
  auto residual = [&](const Matrix4d& m) {
    double s = 0.0;
    for (size_t i = 0; i < x.size(); ++i) s += (y[i] - apply(m, x[i])).squaredNorm();
    return s;
  };
  // a minimum among proper rotations: no small rotation about any axis does better
  const double best = residual(T);
  for (const Vector3d& axis : std::vector<Vector3d>{Vector3d::UnitX(), Vector3d::UnitY(), Vector3d::UnitZ(), Vector3d(1, 1, 1)})
    for (double eps : {-1e-3, 1e-3}) {
      Matrix4d P = T;
      P.topLeftCorner<3, 3>() = Eigen::AngleAxisd(eps, axis.normalized()).toRotationMatrix() * R;
      Vector3d cx = Vector3d::Zero(), cy = Vector3d::Zero();
      for (size_t i = 0; i < x.size(); ++i) {
        cx += x[i];
        cy += y[i];
      }
      P.topRightCorner<3, 1>() = (cy - P.topLeftCorner<3, 3>() * cx) / x.size();
      EXPECT_GE(residual(P), best - 1e-9);
    }
  // planar points: a rotation does reach the mirror image
  std::vector<Vector3d> flat = x, flat_mirror;
  for (auto& p : flat) p[2] = 0.0;
  for (const auto& p : flat) flat_mirror.push_back({-p[0], p[1], 0.0});
  const Matrix4d F = surfalign::kabsch(flat_mirror, flat);
  for (size_t i = 0; i < flat.size(); ++i) EXPECT_LT((apply(F, flat[i]) - flat_mirror[i]).norm(), 1e-9);
}

TEST(Kabsch, WeightsSelectThePointsThatCount) {
  std::mt19937 rng(3);
  auto x = random_points(12, rng);
  const Matrix4d M = rigid({0, 1, 1}, -1.0, {1, 2, 3});
  std::vector<Vector3d> y;
  for (const auto& p : x) y.push_back(apply(M, p));
  y[0] += Vector3d(5, 5, 5);  // an outlier
  std::vector<double> w(x.size(), 2.0);
  w[0] = 0.0;
  EXPECT_LT((surfalign::kabsch(y, x, w) - M).norm(), 1e-9);
  EXPECT_GT((surfalign::kabsch(y, x) - M).norm(), 1e-2);
  // weights: only ratios count
  std::vector<double> w2 = w;
  for (auto& v : w2) v *= 7.0;
  EXPECT_LT((surfalign::kabsch(y, x, w2) - surfalign::kabsch(y, x, w)).norm(), 1e-9);
}

// The quaternion solver against an SVD of the cross-covariance, on the cases that strain
// it: 3 and 4 points (clique fits), noise, mirror images, planar and nearly collinear
// sets, half turns (quaternion w = 0), and its residual against the one measured.
TEST(Kabsch, QuaternionFitAgreesWithSvdAndItsResidual) {
  std::mt19937 rng(9);
  std::normal_distribution<double> noise(0.0, 1.0);
  auto svd_fit = [](const std::vector<Vector3d>& t, const std::vector<Vector3d>& m) {
    Vector3d ct = Vector3d::Zero(), cm = Vector3d::Zero();
    for (size_t i = 0; i < t.size(); ++i) ct += t[i], cm += m[i];
    ct /= t.size();
    cm /= t.size();
    Matrix3d H = Matrix3d::Zero();
    for (size_t i = 0; i < t.size(); ++i) H += (m[i] - cm) * (t[i] - ct).transpose();
    Eigen::JacobiSVD<Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Matrix3d D = Matrix3d::Identity();
    if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0.0) D(2, 2) = -1.0;
    Matrix4d T = Matrix4d::Identity();
    T.topLeftCorner<3, 3>() = svd.matrixV() * D * svd.matrixU().transpose();
    T.topRightCorner<3, 1>() = ct - T.topLeftCorner<3, 3>() * cm;
    return T;
  };
  for (int trial = 0; trial < 400; ++trial) {
    const int n = 3 + trial % 5;
    std::vector<Vector3d> m = random_points(n, rng, 4.0);
    if (trial % 7 == 1)
      for (auto& p : m) p[2] = 0.0;  // planar
    if (trial % 7 == 2)
      for (auto& p : m) p = Vector3d(p[0], 1e-3 * p[1], 1e-3 * p[2]);  // nearly on a line
    const double angle = trial % 5 == 3 ? M_PI : std::uniform_real_distribution<double>(0.0, M_PI)(rng);
    const Matrix4d M = rigid(Vector3d(noise(rng), noise(rng), noise(rng)), angle, {noise(rng), 3.0, -1.0});
    std::vector<Vector3d> t;
    for (const auto& p : m) {
      Vector3d y = apply(M, p);
      if (trial % 3 == 0) y += 0.3 * Vector3d(noise(rng), noise(rng), noise(rng));
      if (trial % 11 == 4) y[0] = -y[0];  // mirror image
      t.push_back(y);
    }
    surfalign::detail::KabschSums sums;
    for (int i = 0; i < n; ++i) sums.add(t[i], m[i]);
    double e2 = -1.0;
    const Matrix4d T = sums.solve(&e2).matrix();
    const Matrix3d R = T.topLeftCorner<3, 3>();
    EXPECT_LT((R.transpose() * R - Matrix3d::Identity()).norm(), 1e-10) << trial;
    EXPECT_NEAR(R.determinant(), 1.0, 1e-10) << trial;
    double measured = 0.0, reference = 0.0;
    const Matrix4d S = svd_fit(t, m);
    for (int i = 0; i < n; ++i) {
      measured += (t[i] - apply(T, m[i])).squaredNorm();
      reference += (t[i] - apply(S, m[i])).squaredNorm();
    }
    EXPECT_NEAR(measured, reference, 1e-8 * (1.0 + reference)) << trial;  // both the least
    EXPECT_NEAR(e2, measured, 1e-8 * (1.0 + measured)) << trial;
    if (trial % 7 != 2) EXPECT_LT((T - S).norm(), 1e-6) << trial;  // unique where not near a line
  }
}

TEST(Kabsch, RejectsBadInput) {
  std::vector<Vector3d> a(3, Vector3d::Ones()), b(2, Vector3d::Ones());
  EXPECT_THROW(surfalign::kabsch(a, b), std::invalid_argument);
  EXPECT_THROW(surfalign::kabsch({}, {}), std::invalid_argument);
  EXPECT_THROW(surfalign::kabsch(a, a, {1.0, -1.0, 1.0}), std::invalid_argument);
  EXPECT_THROW(surfalign::kabsch(a, a, {0.0, 0.0, 0.0}), std::invalid_argument);
  EXPECT_THROW(surfalign::kabsch(a, a, {1.0}), std::invalid_argument);
}

// ---------------------------------------------------------------- score and matching

TEST(MatchingScore, FormulaOnAHandExample) {
  AlignOptions o;
  o.alpha = 2.0;
  EXPECT_NEAR(surfalign::matching_score(10, 0.5, 20, 40, o), 10.0 / 20.0 * std::exp(-1.0), 1e-15);
  o.mean_size_normalisation = true;
  EXPECT_NEAR(surfalign::matching_score(10, 0.5, 20, 40, o), 10.0 / 30.0 * std::exp(-1.0), 1e-15);
  EXPECT_EQ(surfalign::matching_score(0, 0.0, 20, 40, o), 0.0);
}

TEST(MatchingScore, PolarPairsCountMore) {
  using namespace surfalign;
  AlignOptions o;
  o.polar_weight = 2.0;
  EXPECT_EQ(pair_weight(point_donor, point_polar_h, o), 3.0);
  EXPECT_EQ(pair_weight(point_acceptor, point_anion | point_acceptor, o), 3.0);
  EXPECT_EQ(pair_weight(point_apolar, point_aromatic, o), 1.0);
  EXPECT_EQ(pair_weight(point_donor, point_acceptor, o), 1.0);  // compatible or not, no shared feature
  // 3 apolar + 2 donor points matched onto themselves: k = 3 + 2·3 = 9 = the weighted size
  SurfaceDescriptor d;
  for (int i = 0; i < 5; ++i) {
    d.points.push_back({10.0 * i, 0, 0});
    d.point_class.push_back(i < 3 ? point_apolar : point_donor);
  }
  EXPECT_EQ(surface_weight(d, o), 9.0);
  Alignment a = match_points(d, d, Matrix4d::Identity(), o);
  EXPECT_EQ(a.n_matched, 5);
  EXPECT_EQ(a.matched_weight, 9.0);
  EXPECT_NEAR(a.score, 1.0, 1e-12);
  // a probe whose two donors are now apolar: k = 5 of a weighted size min(9, 5)
  SurfaceDescriptor apolar = d;
  for (auto& c : apolar.point_class) c = point_apolar;
  o.match_classes = false;
  a = match_points(d, apolar, Matrix4d::Identity(), o);
  EXPECT_EQ(a.matched_weight, 5.0);
  EXPECT_NEAR(a.score, 1.0, 1e-12);
  o.mean_size_normalisation = true;
  a = match_points(d, apolar, Matrix4d::Identity(), o);
  EXPECT_NEAR(a.score, 5.0 / 7.0, 1e-12);
}

// Five pairs far apart from each other: four at distance 0, one at 2 Å.
SurfaceDescriptor line(const std::vector<double>& dy) {
  SurfaceDescriptor d;
  for (size_t i = 0; i < dy.size(); ++i) d.points.push_back({10.0 * i, dy[i], 0.0});
  return d;
}

TEST(Matching, GreedyKeepsTheBestPrefix) {
  const SurfaceDescriptor ref = line({0, 0, 0, 0, 0}), probe = line({0, 0, 0, 0, 2});
  AlignOptions o;
  o.d_max = 3.0;
  o.alpha = 1.0;
  // prefix 4: rmsd 0, score 4/5; prefix 5: rmsd sqrt(4/5), score exp(-0.894) < 4/5
  Alignment a = surfalign::match_points(ref, probe, Matrix4d::Identity(), o);
  EXPECT_EQ(a.n_matched, 4);
  EXPECT_NEAR(a.score, 0.8, 1e-12);
  EXPECT_NEAR(a.rmsd, 0.0, 1e-12);
  for (const auto& [p, q] : a.matched) EXPECT_EQ(p, q);
  // without the rmsd term every pair is worth taking
  o.alpha = 0.0;
  a = surfalign::match_points(ref, probe, Matrix4d::Identity(), o);
  EXPECT_EQ(a.n_matched, 5);
  EXPECT_NEAR(a.score, 1.0, 1e-12);
  EXPECT_NEAR(a.rmsd, std::sqrt(4.0 / 5.0), 1e-12);
  // too far: no candidate, and fewer than 3 pairs is no matching
  a = surfalign::match_points(ref, probe, rigid({0, 0, 1}, 0.0, {0, 50, 0}), o);
  EXPECT_EQ(a.n_matched, 0);
  EXPECT_EQ(a.score, 0.0);
}

TEST(Matching, ExactFindsTheLargerMatchingGreedyMisses) {
  // p1 = 0, p2 = 2, q1 = 0.95, q2 = -1 on the x axis: greedy takes (p1, q1) first and
  // strands q2; the min-cost matching of size 2 is (p1, q2) + (p2, q1). Three exact pairs
  // far away make the matchings score.
  SurfaceDescriptor ref, probe;
  ref.points = {{0, 0, 0}, {2, 0, 0}, {20, 0, 0}, {30, 0, 0}, {40, 0, 0}};
  probe.points = {{0.95, 0, 0}, {-1, 0, 0}, {20, 0, 0}, {30, 0, 0}, {40, 0, 0}};
  AlignOptions o;
  o.d_max = 2.5;
  o.alpha = 0.0;
  const Alignment g = surfalign::match_points(ref, probe, Matrix4d::Identity(), o);
  EXPECT_EQ(g.n_matched, 4);
  EXPECT_NEAR(g.score, 0.8, 1e-12);
  o.exact_matching = true;
  const Alignment e = surfalign::match_points(ref, probe, Matrix4d::Identity(), o);
  EXPECT_EQ(e.n_matched, 5);
  EXPECT_NEAR(e.score, 1.0, 1e-12);
  std::set<std::pair<int32_t, int32_t>> pairs(e.matched.begin(), e.matched.end());
  EXPECT_TRUE(pairs.count({0, 1}) && pairs.count({1, 0}));
  EXPECT_NEAR(e.rmsd, std::sqrt((1.0 + 1.05 * 1.05) / 5.0), 1e-12);
}

TEST(Matching, IncompatibleClassesAreNeverPaired) {
  using namespace surfalign;
  EXPECT_TRUE(classes_compatible(point_donor, point_donor));
  EXPECT_TRUE(classes_compatible(point_donor, point_polar_h));
  EXPECT_TRUE(classes_compatible(point_donor | point_acceptor, point_acceptor));
  EXPECT_TRUE(classes_compatible(point_acceptor, point_anion | point_acceptor));
  EXPECT_TRUE(classes_compatible(point_aromatic, point_apolar));
  EXPECT_TRUE(classes_compatible(0, point_cation));
  EXPECT_FALSE(classes_compatible(point_donor, point_acceptor));
  EXPECT_FALSE(classes_compatible(point_apolar, point_donor));
  EXPECT_FALSE(classes_compatible(point_cation | point_donor, point_anion | point_acceptor | point_donor));

  const Molecule m = make_molecule(8, 5);
  SurfaceDescriptor probe = m.d;
  AlignOptions o;
  EXPECT_EQ(match_points(m.d, probe, Matrix4d::Identity(), o).n_matched, static_cast<int>(m.d.points.size()));
  // an all-donor probe against the same shape whose apolar and acceptor points stay so
  for (auto& c : probe.point_class) c = point_donor;
  const Alignment a = match_points(m.d, probe, Matrix4d::Identity(), o);
  for (const auto& [p, q] : a.matched) EXPECT_EQ(m.d.point_class[p], point_donor);
  for (auto& c : probe.point_class) c = point_cation;
  SurfaceDescriptor anions = m.d;
  for (auto& c : anions.point_class) c = point_anion;
  EXPECT_EQ(match_points(anions, probe, Matrix4d::Identity(), o).n_matched, 0);
  o.match_classes = false;
  EXPECT_EQ(match_points(anions, probe, Matrix4d::Identity(), o).n_matched, static_cast<int>(m.d.points.size()));
}

TEST(Matching, OppositeNormalsAreNeverPaired) {
  const Molecule m = make_molecule(6, 7);
  SurfaceDescriptor probe = m.d;
  for (auto& n : probe.normals) n = -n;
  AlignOptions o;
  EXPECT_EQ(surfalign::match_points(m.d, probe, Matrix4d::Identity(), o).n_matched, 0);
  o.max_normal_angle = 180.0;
  EXPECT_EQ(surfalign::match_points(m.d, probe, Matrix4d::Identity(), o).n_matched,
            static_cast<int>(m.d.points.size()));
}

TEST(Matching, RefineFromANearbyPoseConverges) {
  const Molecule m = make_molecule(14, 11);
  const Matrix4d M = rigid({1, -1, 2}, 0.1, {0.3, -0.2, 0.25});  // a small error
  const SurfaceDescriptor probe = moved(m.d, M, shuffled(static_cast<int>(m.d.points.size()), 3));
  const surfalign::Aligner aligner(m.d);
  const Alignment a = aligner.refine(probe, Matrix4d::Identity());
  EXPECT_LT((a.transform * M - Matrix4d::Identity()).norm(), 1e-6);
  EXPECT_EQ(a.n_matched, static_cast<int>(m.d.points.size()));
  EXPECT_LT(a.rmsd, 1e-6);
  EXPECT_GT(a.iterations, 1);
}

// The class tables are built by feature masks; they must say what the rules say.
TEST(Matching, ClassTablesFollowTheRules) {
  for (bool match_classes : {true, false}) {
    AlignOptions o;
    o.match_classes = match_classes;
    o.polar_weight = 1.5;
    const surfalign::detail::ClassTables t(o);
    for (int a = 0; a < 128; ++a)
      for (int b = 0; b < 128; ++b) {
        EXPECT_EQ(static_cast<bool>(t.compatible[a][b]), !match_classes || surfalign::classes_compatible(a, b)) << a << " " << b;
        EXPECT_EQ(t.weight[a][b], static_cast<float>(surfalign::pair_weight(a, b, o))) << a << " " << b;
      }
  }
}

// The candidate voxels list every reference point within the radius of any query (and
// the query far outside the grid finds none), also when max_voxels coarsens the grid;
// the lists' coordinate arrays hold the listed slots' coordinates.
TEST(Matching, CandidateVoxelsHoldEveryPointInRadius) {
  std::mt19937 rng(5);
  surfalign::detail::PointSet s;
  s.x = random_points(300, rng, 6.0);
  s.cls.assign(s.x.size(), 0);
  for (size_t max_voxels : {size_t{1} << 21, size_t{500}}) {
    surfalign::detail::PointGrid grid;
    grid.build(s, 2.0, 0.5, max_voxels);
    for (const Vector3d& y : random_points(2000, rng, 9.0)) {
      std::set<int32_t> listed;
      int32_t first = 0, last = 0;
      if (grid.voxel(y.cast<float>(), &first, &last)) {
        EXPECT_LE(last - first, grid.longest_list());
        for (int32_t k = first; k < last; ++k) {
          const surfalign::detail::PointGrid::Slot& slot = grid.slot(grid.lists()[k]);
          listed.insert(slot.index);
          EXPECT_EQ(grid.xs()[k], slot.x[0]);
          EXPECT_EQ(grid.ys()[k], slot.x[1]);
          EXPECT_EQ(grid.zs()[k], slot.x[2]);
        }
      }
      for (size_t i = 0; i < s.x.size(); ++i)
        if ((s.x[i] - y).norm() < 2.0) EXPECT_TRUE(listed.count(static_cast<int32_t>(i))) << i;
    }
    int32_t first = 0, last = 0;
    EXPECT_FALSE(grid.voxel(Eigen::Vector3f(100.0f, 0.0f, 0.0f), &first, &last));
  }
}

// collect() keeps a voxel's points by how far its next write moves, not by branches:
// each probe point far from the others (so greedy matching pairs it with its own best
// candidate) is matched with the reference point of the smallest distance among those
// within d_max, of a compatible class and within the normal angle, and with no other.
TEST(Matching, EachPairIsTheNearestCandidatePassingEveryTest) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<int> cls(0, 3);
  surfalign::AlignOptions o;
  o.d_max = 1.5;
  o.max_normal_angle = 60.0;
  const int32_t classes[4] = {0, 1, 2, 4};  // apolar and three polar kinds
  surfalign::detail::PointSet ref, probe;
  for (int q = 0; q < 6; ++q) {  // probe points 10 Å apart, each among 40 reference points
    const Vector3d at(10.0 * q, 0.0, 0.0);
    probe.x.push_back(at);
    probe.n.push_back(Vector3d(u(rng), u(rng), u(rng)).normalized());
    probe.cls.push_back(static_cast<uint8_t>(classes[q % 4]));
    for (int k = 0; k < 40; ++k) {
      ref.x.push_back(at + 1.6 * Vector3d(u(rng), u(rng), u(rng)));
      ref.n.push_back(Vector3d(u(rng), u(rng), u(rng)).normalized());
      ref.cls.push_back(static_cast<uint8_t>(classes[cls(rng)]));
    }
  }
  surfalign::detail::PointGrid grid;
  grid.build(ref, o.d_max, 0.5);
  const surfalign::detail::PropertyTerms terms;  // no property terms: the key is the distance
  const surfalign::detail::ClassTables tables(o);
  surfalign::detail::Matcher matcher(ref, grid, probe, terms, tables, o);
  surfalign::detail::Match m;
  matcher.match(surfalign::detail::Rigid(), nullptr, 6.0, &m);
  const double cos_max = std::cos(o.max_normal_angle * M_PI / 180.0);
  // every probe point: the reference point it must be paired with, or none (-1)
  std::map<int32_t, int32_t> expected;
  for (int q = 0; q < probe.size(); ++q) {
    int best = -1;
    float best_d = std::numeric_limits<float>::infinity();
    for (int r = 0; r < ref.size(); ++r) {
      const float d2 = (ref.x[r].cast<float>() - probe.x[q].cast<float>()).squaredNorm();
      if (!(d2 < static_cast<float>(o.d_max * o.d_max))) continue;
      if (!surfalign::classes_compatible(ref.cls[r], probe.cls[q])) continue;
      if (ref.n[r].cast<float>().dot(probe.n[q].cast<float>()) < static_cast<float>(cos_max)) continue;
      if (std::sqrt(d2) < best_d) best_d = std::sqrt(d2), best = r;
    }
    if (best >= 0) expected[q] = best;
  }
  ASSERT_GE(expected.size(), 4u);  // the draw leaves most probe points a candidate
  std::map<int32_t, int32_t> paired;
  for (const auto& [p, q] : m.pairs) paired[q] = p;
  EXPECT_EQ(paired, expected);
}

// ---------------------------------------------------------------- cliques

surfalign::detail::BitGraph graph_of(int n, const std::vector<std::pair<int, int>>& edges) {
  surfalign::detail::BitGraph g(n);
  for (auto [a, b] : edges) g.add_edge(a, b);
  return g;
}

std::set<std::vector<int32_t>> as_set(std::vector<std::vector<int32_t>> cliques) {
  std::set<std::vector<int32_t>> s;
  for (auto& c : cliques) {
    std::sort(c.begin(), c.end());
    s.insert(c);
  }
  return s;
}

TEST(Clique, TinyGraphWithKnownCliques) {
  // K4 on {0, 1, 2, 3}, a triangle {3, 4, 5}, an edge {5, 6}
  const auto g = graph_of(7, {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}, {3, 4}, {3, 5}, {4, 5}, {5, 6}});
  using surfalign::detail::bron_kerbosch;
  EXPECT_EQ(as_set(bron_kerbosch(g, 1, 7, 1000)),
            (std::set<std::vector<int32_t>>{{0, 1, 2, 3}, {3, 4, 5}, {5, 6}}));
  EXPECT_EQ(as_set(bron_kerbosch(g, 3, 4, 1000)), (std::set<std::vector<int32_t>>{{0, 1, 2, 3}, {3, 4, 5}}));
  // cut at 3: the K4 gives one of its triangles
  const auto cut = as_set(bron_kerbosch(g, 3, 3, 1000));
  ASSERT_EQ(cut.size(), 2u);
  EXPECT_TRUE(cut.count({3, 4, 5}));
  for (const auto& c : cut) EXPECT_EQ(c.size(), 3u);
  EXPECT_EQ(bron_kerbosch(g, 3, 4, 1).size(), 1u);  // the cap
}

TEST(Clique, PivotingAgreesWithBruteForce) {
  using surfalign::detail::bron_kerbosch;
  std::mt19937 rng(17);
  for (int trial = 0; trial < 60; ++trial) {
    const int n = 4 + trial % 11;
    const double density = 0.2 + 0.6 * ((trial * 7) % 10) / 10.0;
    std::bernoulli_distribution edge(density);
    surfalign::detail::BitGraph g(n);
    for (int a = 0; a < n; ++a)
      for (int b = a + 1; b < n; ++b)
        if (edge(rng)) g.add_edge(a, b);
    std::vector<std::vector<int32_t>> cliques;  // brute force: all subsets, keep maximal cliques
    auto is_clique = [&](unsigned s) {
      for (int a = 0; a < n; ++a)
        for (int b = a + 1; b < n; ++b)
          if ((s >> a & 1) && (s >> b & 1) && !g.has_edge(a, b)) return false;
      return true;
    };
    std::set<std::vector<int32_t>> maximal;
    for (unsigned s = 1; s < (1u << n); ++s) {
      if (!is_clique(s)) continue;
      bool grows = false;
      for (int v = 0; v < n && !grows; ++v)
        if (!(s >> v & 1) && is_clique(s | 1u << v)) grows = true;
      if (grows) continue;
      std::vector<int32_t> c;
      for (int v = 0; v < n; ++v)
        if (s >> v & 1) c.push_back(v);
      maximal.insert(c);
    }
    const auto all = bron_kerbosch(g, 1, n, 1u << 20);
    EXPECT_EQ(all.size(), maximal.size()) << "no duplicates";
    EXPECT_EQ(as_set(all), maximal) << "graph " << trial;
    // cut at 3..4: cliques, no duplicates, each maximal clique of >= 3 represented
    const auto cut = bron_kerbosch(g, 3, 4, 1u << 20);
    const auto cut_set = as_set(cut);
    EXPECT_EQ(cut.size(), cut_set.size());
    for (const auto& c : cut_set) {
      ASSERT_GE(c.size(), 3u);
      ASSERT_LE(c.size(), 4u);
      unsigned s = 0;
      for (int v : c) s |= 1u << v;
      EXPECT_TRUE(is_clique(s));
      if (c.size() < 4) EXPECT_TRUE(maximal.count(c));
    }
    for (const auto& m : maximal) {
      if (m.size() < 3) continue;
      bool found = false;
      for (const auto& c : cut_set)
        if (c.size() == std::min<size_t>(m.size(), 4) && std::includes(m.begin(), m.end(), c.begin(), c.end()))
          found = true;
      EXPECT_TRUE(found) << "graph " << trial;
    }
  }
}

TEST(Clique, CorrespondenceGraphOfAMovedCopy) {
  const Molecule m = make_molecule(12, 21);
  const Matrix4d M = rigid({3, 1, 0}, 1.2, {2, 0, -1});
  std::vector<Vector3d> moved_atoms;
  for (const auto& a : m.d.atom_xyz) moved_atoms.push_back(apply(M, a));
  const auto g = surfalign::detail::correspondence_graph(m.d.atom_xyz, m.d.atom_type, moved_atoms,
                                                         m.d.atom_type, 0.5, 2.0);
  for (const auto& [i, k] : g.nodes) EXPECT_EQ(m.d.atom_type[i], m.d.atom_type[k]);
  for (int v = 1; v < g.graph.size(); ++v) EXPECT_GE(g.graph.degree(v - 1), g.graph.degree(v));
  // the identity pairs are the best connected nodes
  int identity_rank_max = 0;
  for (int v = 0; v < g.graph.size(); ++v)
    if (g.nodes[v].first == g.nodes[v].second) identity_rank_max = std::max(identity_rank_max, v);
  EXPECT_LT(identity_rank_max, 3 * 12);
  const auto cliques = surfalign::detail::correspondence_cliques(g, 3, 4, 1000);
  ASSERT_GT(cliques.size(), 0u);
  EXPECT_EQ(cliques.start[1] - cliques.start[0], 4);  // larger first
  bool identity = false;
  for (size_t c = 0; c < cliques.size(); ++c) {
    bool all = true;
    for (int32_t k = cliques.start[c]; k < cliques.start[c + 1]; ++k)
      all = all && cliques.pairs[k].first == cliques.pairs[k].second;
    identity = identity || (all && cliques.start[c + 1] - cliques.start[c] == 4);
  }
  EXPECT_TRUE(identity);
}

// ---------------------------------------------------------------- whole alignments

TEST(Alignment, MovedCopyIsFoundExactly) {
  for (unsigned seed : {1u, 2u, 3u}) {
    const Molecule m = make_molecule(20, seed);
    const int n = static_cast<int>(m.d.points.size());
    const Matrix4d M = rigid({1.0, 2.0 + seed, -1.0}, 2.0 + 0.3 * seed, {5, -2, 3});
    const auto perm = shuffled(n, seed);
    const SurfaceDescriptor probe = moved(m.d, M, perm);
    for (bool exact : {false, true}) {
      AlignOptions o;
      o.exact_matching = exact;
      const auto result = surfalign::align_surfaces(m.d, probe, o);
      ASSERT_FALSE(result.empty());
      const Alignment& a = result.front();
      EXPECT_LT((a.transform * M - Matrix4d::Identity()).norm(), 1e-6) << "seed " << seed;
      EXPECT_EQ(a.n_matched, n);
      EXPECT_LT(a.rmsd, 1e-6);
      EXPECT_NEAR(a.score, 1.0, 1e-6);
      for (const auto& [p, q] : a.matched) EXPECT_EQ(p, perm[q]);
    }
  }
}

// The correspondence graph has a node per atom pair of equal type and n²/8 bytes of
// adjacency: a 2573-atom protein (PQR) aligned onto itself asked for terabytes, ran for
// 280 s up to 17 GB and failed with std::bad_alloc. Here 300 atoms of one type make
// 90,000 nodes (1 GB); such pairs start from the principal axes, which find the copy.
TEST(Alignment, ProteinSizedPairStartsFromThePrincipalAxesInsteadOfRunningOutOfMemory) {
  Molecule m = make_molecule(300, 4);
  std::fill(m.d.atom_type.begin(), m.d.atom_type.end(), 0);
  const int n = static_cast<int>(m.d.points.size());
  std::vector<int> same(n);
  std::iota(same.begin(), same.end(), 0);
  const Matrix4d M = rigid({1.0, -2.0, 0.5}, 1.3, {4, 1, -3});
  const SurfaceDescriptor probe = moved(m.d, M, same);
  const auto result = surfalign::align_surfaces(m.d, probe);
  ASSERT_FALSE(result.empty());
  EXPECT_LT((result.front().transform * M - Matrix4d::Identity()).norm(), 1e-6);
  EXPECT_EQ(result.front().n_matched, n);
}

TEST(Alignment, FragmentLandsOnItsPlaceInTheParent) {
  for (unsigned seed : {4u, 5u, 6u}) {
    const Molecule m = make_molecule(20, seed);
    // the fragment: atoms 0..6 and the points on them, moved
    SurfaceDescriptor frag;
    const Matrix4d M = rigid({1.0 * seed, 1.0, 1.0}, -2.2, {-4, 6, 1});
    for (size_t i = 0; i < m.d.points.size(); ++i)
      if (m.owner[i] < 7) {
        frag.points.push_back(apply(M, m.d.points[i]));
        frag.normals.push_back(M.topLeftCorner<3, 3>() * m.d.normals[i]);
        frag.point_class.push_back(m.d.point_class[i]);
      }
    for (int a = 0; a < 7; ++a) {
      frag.atom_xyz.push_back(apply(M, m.d.atom_xyz[a]));
      frag.atom_type.push_back(m.d.atom_type[a]);
    }
    const auto result = surfalign::align_surfaces(m.d, frag);
    ASSERT_FALSE(result.empty());
    const Alignment& a = result.front();
    EXPECT_LT(rms_between(frag.atom_xyz, a.transform, M.inverse()), 1e-6) << "seed " << seed;
    EXPECT_EQ(a.n_matched, static_cast<int>(frag.points.size()));
    EXPECT_NEAR(a.score, 1.0, 1e-6);
  }
}

// The coarse stage matches a farthest-point subsample of the probe (40 points): on a
// probe much larger than the reference only a point or two of it comes near the
// reference from any start, no start scored, and the alignment returned no pose (a
// 2573-atom protein onto paracetamol: 0 alignments, exit 0). Here a 200-atom parent is
// the probe of its 7-atom fragment.
TEST(Alignment, ParentMuchLargerThanTheReferenceStillGetsAPose) {
  const Molecule m = make_molecule(200, 4);
  SurfaceDescriptor frag;
  for (size_t i = 0; i < m.d.points.size(); ++i)
    if (m.owner[i] < 7) {
      frag.points.push_back(m.d.points[i]);
      frag.normals.push_back(m.d.normals[i]);
      frag.point_class.push_back(m.d.point_class[i]);
    }
  for (int a = 0; a < 7; ++a) {
    frag.atom_xyz.push_back(m.d.atom_xyz[a]);
    frag.atom_type.push_back(m.d.atom_type[a]);
  }
  const auto result = surfalign::align_surfaces(frag, m.d);
  ASSERT_FALSE(result.empty());
  // the fragment's place in the parent, where it was cut out
  EXPECT_LT(rms_between(frag.atom_xyz, result.front().transform, Matrix4d::Identity()), 1e-6);
  EXPECT_EQ(result.front().n_matched, static_cast<int>(frag.points.size()));
}

TEST(Alignment, TopKAreDistinctAndRanked) {
  const Molecule m = make_molecule(16, 9);
  const SurfaceDescriptor probe = moved(m.d, rigid({0, 1, 0}, 1.0, {1, 1, 1}), shuffled(static_cast<int>(m.d.points.size()), 9));
  AlignOptions o;
  o.top_k = 4;
  o.distinct_rmsd = 1.5;
  const auto result = surfalign::align_surfaces(m.d, probe, o);
  ASSERT_GE(result.size(), 2u);
  ASSERT_LE(result.size(), 4u);
  for (size_t i = 0; i < result.size(); ++i) {
    if (i > 0) {
      EXPECT_GE(result[i - 1].score, result[i].score);
    }
    for (size_t j = 0; j < i; ++j)
      EXPECT_GT(rms_between(probe.atom_xyz, result[i].transform, result[j].transform), o.distinct_rmsd);
    EXPECT_NEAR(result[i].score,
                surfalign::matching_score(result[i].matched_weight, result[i].rmsd,
                                          surfalign::surface_weight(m.d, o), surfalign::surface_weight(probe, o), o),
                1e-9);
  }
}

TEST(Alignment, AlignerGivesTheOneShotResultForEachProbe) {
  const Molecule ref = make_molecule(18, 31);
  const surfalign::Aligner aligner(ref.d);
  for (unsigned seed : {32u, 33u}) {
    const Molecule other = make_molecule(15, seed);
    const auto a = aligner.align(other.d);
    const auto b = surfalign::align_surfaces(ref.d, other.d);
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].transform, b[i].transform);
      EXPECT_EQ(a[i].matched, b[i].matched);
    }
  }
}

TEST(Alignment, WithoutAtomsPrincipalAxesStillAlign) {
  const Molecule m = make_molecule(14, 41);
  SurfaceDescriptor ref = m.d, probe = moved(m.d, rigid({1, 0, 0}, 0.7, {2, 3, 4}), shuffled(static_cast<int>(m.d.points.size()), 41));
  ref.atom_xyz.clear();
  ref.atom_type.clear();
  const auto result = surfalign::align_surfaces(ref, probe);
  ASSERT_FALSE(result.empty());
  for (const auto& a : result) EXPECT_EQ(a.start_kind, "principal_axes");
}

TEST(Alignment, RejectsBadInput) {
  const Molecule m = make_molecule(6, 51);
  auto expect_bad = [&](SurfaceDescriptor r, SurfaceDescriptor p, AlignOptions o, const char* why) {
    EXPECT_THROW(surfalign::align_surfaces(r, p, o), std::invalid_argument) << why;
  };
  const AlignOptions o;
  SurfaceDescriptor bad = m.d;
  bad.points.clear();
  bad.normals.clear();
  bad.point_class.clear();
  expect_bad(bad, m.d, o, "empty reference");
  expect_bad(m.d, bad, o, "empty probe");
  bad = m.d;
  bad.normals.pop_back();
  expect_bad(m.d, bad, o, "normals size");
  bad = m.d;
  bad.points[3][1] = std::numeric_limits<double>::quiet_NaN();
  expect_bad(m.d, bad, o, "NaN point");
  bad = m.d;
  bad.potential.assign(bad.points.size(), 0.0);
  bad.potential[0] = std::numeric_limits<double>::infinity();
  expect_bad(m.d, bad, o, "infinite potential");
  bad = m.d;
  bad.atom_type.pop_back();
  expect_bad(m.d, bad, o, "atom types");
  bad = m.d;
  bad.point_class[0] = 128;
  expect_bad(m.d, bad, o, "class bits");
  bad = m.d;
  bad.normals[2] = Vector3d::Zero();
  expect_bad(m.d, bad, o, "zero normal");
  AlignOptions w;
  w.d_max = 0.0;
  expect_bad(m.d, m.d, w, "d_max");
  w = o;
  w.top_k = 0;
  expect_bad(m.d, m.d, w, "top_k");
  w = o;
  w.clique_min = 2;
  expect_bad(m.d, m.d, w, "clique_min");
  w = o;
  w.clique_max = 2;
  expect_bad(m.d, m.d, w, "clique_max");
  w = o;
  w.max_starts = 0;
  w.principal_axes_starts = false;
  expect_bad(m.d, m.d, w, "no starts");
  w = o;
  w.alpha = std::numeric_limits<double>::quiet_NaN();
  expect_bad(m.d, m.d, w, "alpha");
  w = o;
  w.refine_fraction = 1.5;
  expect_bad(m.d, m.d, w, "refine_fraction");
  w = o;
  w.refine_size_ratio = -1.0;
  expect_bad(m.d, m.d, w, "refine_size_ratio");
  SurfaceDescriptor short_shape = m.d;
  short_shape.shape_index.assign(5, 0.0);
  try {
    surfalign::align_surfaces(m.d, short_shape);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("the probe"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("shape index"), std::string::npos) << e.what();
  }
}

// A damaged library's state restored a shape index of 6e133 (one byte of its exponent
// changed); finite, it passed the checks and crashed the matcher's property search.
TEST(Alignment, ShapeIndexFarOutsideItsRangeCrashedTheMatcher) {
  const Molecule m = make_molecule(6, 52);
  SurfaceDescriptor bad = m.d;
  bad.shape_index.assign(bad.points.size(), 0.25);
  EXPECT_NO_THROW(surfalign::align_surfaces(m.d, bad));
  bad.shape_index[4] = 6.188576609512949e133;
  try {
    surfalign::align_surfaces(m.d, bad);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("the probe: the shape index of point 4 is 6.189e+133, "
                                         "outside [-1, 1]"), std::string::npos) << e.what();
  }
  bad.shape_index[4] = -1.0;  // the ends of the range are shapes (a cup)
  EXPECT_NO_THROW(surfalign::align_surfaces(m.d, bad));
}

// A negative point area passed the checks, and with top_k 1 the final score's early stop
// (which counts what the points left could still cover by their areas) then stopped
// poses that would have won: the first pose differed from top_k 2's first.
TEST(Alignment, OnePoseAskedForDifferedFromTheFirstOfTwoWhenAPointAreaWasNegative) {
  const Molecule m = make_molecule(6, 52);
  SurfaceDescriptor bad = m.d;
  bad.point_area.assign(bad.points.size(), 1.5);
  EXPECT_NO_THROW(surfalign::align_surfaces(m.d, bad));
  bad.point_area[3] = -1.5;
  try {
    surfalign::align_surfaces(m.d, bad);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("the probe: the area of point 3 is -1.5 Å², below 0"),
              std::string::npos) << e.what();
  }
  bad.point_area[3] = 0.0;  // a point that covers nothing is allowed
  EXPECT_NO_THROW(surfalign::align_surfaces(m.d, bad));
}

TEST(Alignment, OptionTableNamesEveryOptionOnce) {
  std::set<std::string> names;
  for (const auto& f : surfalign::align_option_fields()) {
    EXPECT_TRUE(names.insert(f.name).second) << f.name;
    EXPECT_EQ((f.real != nullptr) + (f.integer != nullptr) + (f.boolean != nullptr), 1) << f.name;
  }
  EXPECT_TRUE(names.count("d_max") && names.count("alpha") && names.count("top_k"));
}

}  // namespace
