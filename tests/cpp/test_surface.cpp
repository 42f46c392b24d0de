// The SES stage against closed forms: one sphere, two spheres with a toroidal patch
// (ordinary and self-intersecting), three spheres with concave patches; manifold
// invariants and pose invariance.
#include "remesh.hpp"
#include "root_bound.hpp"
#include "surfalign/mesh.hpp"
#include "surfalign/ses.hpp"
#include "surfalign/surface.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <random>
#include <vector>

using namespace surfalign;
using Eigen::Vector3d;

namespace {

constexpr double kProbe = 1.4;

// Two atoms of radius r at distance d: contact caps plus the toroidal belt, the belt
// cut where it would cross the axis (spindle torus, then two components with cusps).
double two_sphere_area(double r, double d, double p) {
  const double R = r + p, rho = std::sqrt(R * R - d * d / 4);
  const double cos_a = (d / 2) / R;
  const double contact = 2 * 2 * M_PI * r * r * (1 + cos_a);
  const double phi0 = std::asin((d / 2) / R);
  double phic = 0;
  if (rho < p) phic = std::acos(rho / p);
  double belt = 0;
  if (phi0 > phic)
    belt = 2 * M_PI * p * 2 * (rho * (phi0 - phic) - p * (std::sin(phi0) - std::sin(phic)));
  return contact + belt;
}

SurfaceMesh mesh_of(const std::vector<Vector3d>& x, const std::vector<double>& r,
                    double density = 20.0) {
  SurfaceOptions o;
  o.probe_radius = kProbe;
  o.vertex_density = density;
  return ses_mesh(x, r, o);
}

void expect_closed_genus0(const SurfaceMesh& s, int components) {
  ManifoldReport rep = check_manifold(s.mesh);
  EXPECT_TRUE(rep.closed_manifold);
  EXPECT_EQ(rep.boundary_edges, 0);
  EXPECT_EQ(rep.nonmanifold_vertices, 0);
  EXPECT_EQ(rep.components, components);
  for (int chi : rep.euler) EXPECT_EQ(chi, 2);
  EXPECT_TRUE(s.closed_manifold);
  EXPECT_EQ(s.components, components);
}

// A small synthetic "molecule": a bent chain with side atoms, no two atoms closer
// than 1 Å, radii of C, N, O and H.
void synthetic_molecule(std::vector<Vector3d>* x, std::vector<double>* r) {
  const double radii[4] = {1.70, 1.55, 1.52, 1.20};
  for (int i = 0; i < 14; ++i) {
    const double t = 0.55 * i;
    x->push_back({1.45 * i * std::cos(0.3 * t), 1.2 * std::sin(1.1 * t), 0.8 * std::cos(0.7 * t)});
    r->push_back(radii[i % 4]);
    if (i % 3 == 0) {
      x->push_back(x->back() + Vector3d(0.3, 1.05, 0.4));
      r->push_back(1.20);
    }
  }
}

// n random points within `reach` (per axis) of the atoms x, taken in turn.
std::vector<Vector3d> points_near_atoms(const std::vector<Vector3d>& x, int n, double reach,
                                        unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-reach, reach);
  std::vector<Vector3d> out;
  for (int k = 0; k < n; ++k) out.push_back(x[k % x.size()] + Vector3d(u(rng), u(rng), u(rng)));
  return out;
}

}  // namespace

TEST(LeanMesh, OctahedronCornerTable) {
  // The corner table of a closed octahedron: twins, one fan per vertex, Euler
  // characteristic 2, and the same closed manifold in OpenMesh.
  std::vector<Vector3d> p = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  std::vector<std::array<int, 3>> t = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
                                       {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  detail::LeanMesh m;
  ASSERT_TRUE(detail::build_lean_mesh(p, p, t, &m));
  for (int c = 0; c < m.n_corners(); ++c) {
    EXPECT_EQ(m.O[m.O[c]], c);
    EXPECT_EQ(m.V[detail::LeanMesh::next(c)], m.V[detail::LeanMesh::prev(m.O[c])]);
  }
  EXPECT_EQ(detail::euler_characteristics(m), std::vector<int>{2});
  TriMesh om;
  detail::to_trimesh(m, &om);
  ManifoldReport rep = check_manifold(om);
  EXPECT_TRUE(rep.closed_manifold);
  EXPECT_EQ(rep.euler, std::vector<int>{2});
  EXPECT_NEAR(mesh_volume(om), 4.0 / 3.0, 1e-12);  // outward: positive
  // An open surface (one face missing) and a repeated face are not closed manifolds.
  auto open = t;
  open.pop_back();
  EXPECT_FALSE(detail::build_lean_mesh(p, p, open, &m));
  auto twice = t;
  twice.push_back(t[0]);
  EXPECT_FALSE(detail::build_lean_mesh(p, p, twice, &m));
}

// The SES query drops a candidate by its squared distance where the rounded root would
// surely fail "d < best": it may only ever do so where sqrt(d2) >= bound, also for d2
// up to a hundred ulps either side of bound² and for the bound's neighbours; and it
// drops what is clearly farther.
TEST(SesDistance, RootBoundNeverDropsACandidateNearerThanTheBound) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(1e-3, 50.0);
  int dropped = 0;
  for (int t = 0; t < 60000; ++t) {
    const double bound = u(rng);
    double d2 = bound * bound;
    const int step = t % 201 - 100;  // ulps from bound·bound (the margin is ~45)
    for (int k = 0; k < std::abs(step); ++k) d2 = std::nextafter(d2, step > 0 ? 1e300 : 0.0);
    for (double b : {bound, std::nextafter(bound, 0.0), std::nextafter(bound, 1e300)})
      if (surfalign::detail::root_surely_not_below(d2, b)) {
        ++dropped;
        EXPECT_GE(std::sqrt(d2), b) << d2 << " " << b;
      }
  }
  EXPECT_GT(dropped, 0);  // the ulps far above bound² are dropped
  EXPECT_TRUE(surfalign::detail::root_surely_not_below(4.0001, 2.0));
  EXPECT_FALSE(surfalign::detail::root_surely_not_below(std::nan(""), 2.0));
}

TEST(SesDistance, SphereIsDistanceToTheVdwSphere) {
  SesDistance f({Vector3d(1, 2, 3)}, {1.7}, kProbe);
  for (double rho : {1.2, 1.6, 1.7, 1.75, 2.3})
    EXPECT_NEAR(f.signed_distance(Vector3d(1, 2, 3) + rho * Vector3d(0.6, 0.0, 0.8)), rho - 1.7,
                1e-12);
  EXPECT_DOUBLE_EQ(f.signed_distance(Vector3d(10, 2, 3)), kProbe);  // a probe fits there
}

TEST(SesDistance, TorusOnTheMidplane) {
  // Midplane point at distance t from the axis: the nearest probe centre is on the
  // circle of radius rho where the SAS spheres meet.
  SesDistance f({Vector3d(0, 0, 0), Vector3d(3, 0, 0)}, {1.7, 1.7}, kProbe);
  const double rho = std::sqrt(3.1 * 3.1 - 1.5 * 1.5);
  for (double t : {1.25, 1.3, 1.35, 1.4})
    EXPECT_NEAR(f.signed_distance(Vector3d(1.5, 0, t)), kProbe - (rho - t), 1e-12);
  Vector3d on, n;
  ASSERT_TRUE(f.project(Vector3d(1.5, 0.0, 1.25), &on, &n));
  EXPECT_NEAR(on.z(), rho - kProbe, 1e-12);
  EXPECT_NEAR(n.z(), 1.0, 1e-12);
  EXPECT_EQ(f.n_exposed_circles(), 1);
  EXPECT_EQ(f.n_exposed_vertices(), 0);
}

TEST(SesMesh, OneSphere) {
  SurfaceMesh s = mesh_of({Vector3d(0.3, -1, 2)}, {1.7});
  expect_closed_genus0(s, 1);
  const double area = 4 * M_PI * 1.7 * 1.7, vol = 4.0 / 3.0 * M_PI * std::pow(1.7, 3);
  EXPECT_NEAR(s.area / area, 1.0, 0.005);
  EXPECT_NEAR(s.volume / vol, 1.0, 0.005);
  EXPECT_LE(s.max_abs_distance, 0.01);
  EXPECT_NEAR(s.mesh.n_vertices() / s.area, 20.0, 2.0);
  EXPECT_DOUBLE_EQ(s.area, mesh_area(s.mesh));
  for (int a : s.nearest_atom) EXPECT_EQ(a, 0);
}

TEST(SesMesh, GridPointsExactlyOnTheSurface) {
  // Regression: at 20 per Å² the grid spacing is 0.6 Å, so points such as
  // (0, -1.8, -2.4) lie exactly on the SES of one atom of radius 3 Å at the origin.
  // Their crossing edges all put a vertex on the grid point: triangles of zero area,
  // which marching tetrahedra oriented by their (zero) normals, making a directed edge
  // twice ("faces that do not form a closed manifold"), and which the remesher could
  // not collapse (area +0.6 %, minimum angle 0°).
  for (double density : {10.0, 20.0}) {
    SurfaceMesh s = mesh_of({Vector3d(0, 0, 0)}, {3.0}, density);
    expect_closed_genus0(s, 1);
    EXPECT_NEAR(s.area / (4 * M_PI * 9.0), 1.0, 0.002);
    EXPECT_GT(*std::min_element(s.min_angles.begin(), s.min_angles.end()), 15.0);
  }
}

TEST(SesMesh, TwoSpheresToroidalPatch) {
  for (double d : {2.0, 3.0}) {
    SurfaceMesh s = mesh_of({Vector3d(0, 0, 0), Vector3d(d, 0, 0)}, {1.7, 1.7});
    expect_closed_genus0(s, 1);
    EXPECT_NEAR(s.area / two_sphere_area(1.7, d, kProbe), 1.0, 0.005) << "d = " << d;
    EXPECT_LE(s.max_abs_distance, 0.01);
  }
}

TEST(SesMesh, TwoSpheresDenseIsWithinATenthOfAPercent) {
  SurfaceMesh s = mesh_of({Vector3d(0, 0, 0), Vector3d(3.0, 0, 0)}, {1.7, 1.7}, 80.0);
  expect_closed_genus0(s, 1);
  EXPECT_NEAR(s.area / two_sphere_area(1.7, 3.0, kProbe), 1.0, 0.001);
}

TEST(SesMesh, SelfIntersectingTorusGivesTwoCuspedComponents) {
  // rho = sqrt(3.1^2 - 2.8^2) = 1.33 < probe: the belt is a spindle torus and the
  // probe passes through the neck, leaving two solids with cone points.
  SurfaceMesh s = mesh_of({Vector3d(0, 0, 0), Vector3d(5.6, 0, 0)}, {1.7, 1.7});
  expect_closed_genus0(s, 2);
  EXPECT_NEAR(s.area / two_sphere_area(1.7, 5.6, kProbe), 1.0, 0.01);
  EXPECT_EQ(s.cavities, 0);
}

TEST(SesMesh, ThreeSpheresConcavePatch) {
  // ../shared/data/ses_reference tri_s3p0: r = 1.7 on an equilateral triangle of
  // side 3; its closed-form SES area is 89.2490 Å² (contact 65.196, toric 22.064,
  // reentrant 1.988) and volume 64.0813 Å³.
  const double h = 3.0 * std::sqrt(3.0) / 2.0;
  std::vector<Vector3d> x = {{0, 0, 0}, {3, 0, 0}, {1.5, h, 0}};
  SurfaceMesh s = mesh_of(x, {1.7, 1.7, 1.7});
  expect_closed_genus0(s, 1);
  EXPECT_NEAR(s.area / 89.2490, 1.0, 0.005);
  EXPECT_NEAR(s.volume / 64.0813, 1.0, 0.005);
  SesDistance f(x, {1.7, 1.7, 1.7}, kProbe);
  EXPECT_EQ(f.n_exposed_vertices(), 2);  // the two probe positions above and below
}

TEST(SesMesh, SphereContainingItsOnlyNeighboursIsExposed) {
  // Regression (tests/data/water_charges_radii.pqr): with TIP3P radii both hydrogens lie
  // inside the oxygen. The oxygen has neighbours but no circle, and was taken for
  // wholly buried: every query came out "deep inside", the mesh open, 105 Å² for 39.
  std::vector<Vector3d> x = {{0, 0, 0}, {0.957, 0, 0}, {-0.240, 0.927, 0}};
  SurfaceMesh s = mesh_of(x, {1.7682, 0.2245, 0.2245});
  expect_closed_genus0(s, 1);
  EXPECT_NEAR(s.area / (4 * M_PI * 1.7682 * 1.7682), 1.0, 0.005);
  EXPECT_LE(s.max_abs_distance, 0.01);
}

TEST(SesMesh, VerticesOnTheExactSurface) {
  std::vector<Vector3d> x;
  std::vector<double> r;
  synthetic_molecule(&x, &r);
  SurfaceMesh s = mesh_of(x, r);
  expect_closed_genus0(s, 1);
  SesDistance f(x, r, kProbe);
  double worst = 0;
  for (auto v : s.mesh.vertices())
    worst = std::max(worst, std::abs(f.signed_distance(to_eigen(s.mesh.point(v)))));
  EXPECT_LE(s.max_abs_distance, 0.01);
  EXPECT_LE(worst, s.max_abs_distance + 1e-12);  // a bound, met within 5 % here
  EXPECT_GE(worst, 0.95 * s.max_abs_distance);
  // Normals are unit and point outwards (the solvent side).
  for (auto v : s.mesh.vertices()) {
    Vector3d p = to_eigen(s.mesh.point(v)), n = to_eigen(s.mesh.normal(v));
    EXPECT_NEAR(n.norm(), 1.0, 1e-9);
    EXPECT_GT(f.signed_distance(p + 0.05 * n), f.signed_distance(p - 0.05 * n));
  }
}

TEST(SesMesh, MovesWithTheMolecule) {
  std::vector<Vector3d> x;
  std::vector<double> r;
  synthetic_molecule(&x, &r);
  Eigen::Matrix3d R = Eigen::AngleAxisd(1.234, Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix();
  Vector3d t(7.5, -3.25, 12.0);
  std::vector<Vector3d> y;
  for (const auto& p : x) y.push_back(R * p + t);
  SurfaceMesh a = mesh_of(x, r), b = mesh_of(y, r);
  ASSERT_EQ(a.mesh.n_vertices(), b.mesh.n_vertices());
  ASSERT_EQ(a.mesh.n_faces(), b.mesh.n_faces());
  double worst = 0;
  for (auto v : a.mesh.vertices()) {
    Vector3d pa = R * to_eigen(a.mesh.point(v)) + t, pb = to_eigen(b.mesh.point(v));
    worst = std::max(worst, (pa - pb).norm());
  }
  EXPECT_LT(worst, 1e-6);
  EXPECT_NEAR(a.area, b.area, 1e-8);
}

TEST(SesMesh, SameMeshWithAnyNumberOfThreads) {
  std::vector<Vector3d> x;
  std::vector<double> r;
  synthetic_molecule(&x, &r);
  SurfaceOptions o;
  o.threads = 1;
  SurfaceMesh a = ses_mesh(x, r, o);
  for (int threads : {2, 3}) {
    o.threads = threads;
    SurfaceMesh b = ses_mesh(x, r, o);
    ASSERT_EQ(a.mesh.n_vertices(), b.mesh.n_vertices());
    ASSERT_EQ(a.mesh.n_faces(), b.mesh.n_faces());
    for (auto v : a.mesh.vertices())
      ASSERT_EQ(to_eigen(a.mesh.point(v)), to_eigen(b.mesh.point(v))) << threads << " threads";
    EXPECT_EQ(a.area, b.area);
    EXPECT_EQ(a.nearest_atom, b.nearest_atom);
  }
}

TEST(SesMesh, CavityIsCountedAndRemoved) {
  // Twelve atoms on an icosahedron of radius 4.6 Å leave a hollow a probe fits in
  // but cannot reach from outside.
  const double g = (1 + std::sqrt(5.0)) / 2;
  std::vector<Vector3d> x;
  for (double a : {-1.0, 1.0})
    for (double b : {-g, g}) {
      x.push_back(Vector3d(0, a, b).normalized() * 4.6);
      x.push_back(Vector3d(a, b, 0).normalized() * 4.6);
      x.push_back(Vector3d(b, 0, a).normalized() * 4.6);
    }
  std::vector<double> r(x.size(), 2.4);
  SurfaceMesh s = mesh_of(x, r, 10.0);
  EXPECT_EQ(s.cavities, 1);
  EXPECT_GT(s.cavity_volume, 0.1);
  EXPECT_TRUE(s.closed_manifold);
  EXPECT_EQ(check_manifold(s.mesh).components, 1);
  EXPECT_GT(s.volume, 0);
}

TEST(SesMesh, RejectsBadInput) {
  EXPECT_THROW(mesh_of({}, {}), std::invalid_argument);
  EXPECT_THROW(mesh_of({Vector3d(NAN, 0, 0)}, {1.7}), std::invalid_argument);
  EXPECT_THROW(mesh_of({Vector3d(0, 0, 0)}, {0.0}), std::invalid_argument);
  SurfaceOptions o;
  o.probe_radius = 0;
  EXPECT_THROW(ses_mesh({Vector3d(0, 0, 0)}, {1.7}, o), std::invalid_argument);
  o = {};
  o.vertex_density = -1;
  EXPECT_THROW(ses_mesh({Vector3d(0, 0, 0)}, {1.7}, o), std::invalid_argument);
  o = {};
  o.threads = -1;
  EXPECT_THROW(ses_mesh({Vector3d(0, 0, 0)}, {1.7}, o), std::invalid_argument);
}

TEST(SesDistance, QueryOnTheAxisOfAnExposedCircle) {
  // Regression: a point exactly on the line through two atoms (grid points of
  // symmetric molecules sit there) saw every circle point as equidistant, tried none,
  // and came out "deep inside"; the spindle neck then closed up.
  SesDistance f({Vector3d(0, 0, 0), Vector3d(5.6, 0, 0)}, {1.7, 1.7}, kProbe);
  const double rho = std::sqrt(3.1 * 3.1 - 2.8 * 2.8);
  EXPECT_NEAR(f.signed_distance(Vector3d(2.8, 0, 0)), kProbe - rho, 1e-12);
  SesDistance g({Vector3d(0, 0, 0)}, {1.7}, kProbe);
  EXPECT_DOUBLE_EQ(g.signed_distance(Vector3d(0, 0, 0)), -1.0);  // clamped at -band
}

// The synthetic molecule's exact distance, for tests that sample around it.
class SyntheticSes : public ::testing::Test {
 protected:
  SyntheticSes() {
    synthetic_molecule(&x, &r);
    f = std::make_unique<SesDistance>(x, r, kProbe);
  }
  std::vector<Vector3d> x;
  std::vector<double> r;
  std::unique_ptr<SesDistance> f;
};

TEST_F(SyntheticSes, QueryNamesTheNearestAtom) {
  // The atom a query reports (the SAS sphere holding x deepest) is nearest_atom(x),
  // cached or not, on both sides of the surface; outside the SAS it is -1.
  const SesDistance& f = *this->f;
  int inside = 0;
  for (const Vector3d& p : points_near_atoms(x, 2000, 2.6, 7)) {
    const SesQuery q = f.query(p), c = f.query_cached(p);
    EXPECT_EQ(q.atom, c.atom);
    if (q.atom < 0) {
      EXPECT_EQ(q.value, kProbe);
      continue;
    }
    ++inside;
    EXPECT_EQ(f.nearest_atom_cached(p), q.atom);
    const int n = f.nearest_atom(p);
    // Equal, or a tie in the distance to the two van der Waals spheres.
    if (q.atom != n)
      EXPECT_NEAR((p - x[q.atom]).norm() - r[q.atom], (p - x[n]).norm() - r[n], 1e-12);
  }
  EXPECT_GT(inside, 1000);
}

TEST_F(SyntheticSes, CachedQueryIsTheQuery) {
  // The per-cell candidate lists must lose no feature that can be nearest: the cached
  // value is the uncached one everywhere in the band, across cells of every kind.
  const SesDistance& f = *this->f;
  double worst = 0;
  for (const Vector3d& p : points_near_atoms(x, 20000, 3.0, 11))
    worst = std::max(worst, std::abs(f.query(p).value - f.query_cached(p).value));
  EXPECT_LT(worst, 1e-12);
}

TEST_F(SyntheticSes, SparseQueryIsTheQuery) {
  // The sparse query reads a 0.8 Å cell where one is set up and the 3.2 Å cell around it
  // elsewhere: either way the value, probe position and atom of the query. Slot 1 first
  // (no small cells), then slot 0 once query_cached has set some up.
  const SesDistance& f = *this->f;
  const std::vector<Vector3d> pts = points_near_atoms(x, 5000, 3.0, 13);
  for (size_t i = 0; i < pts.size(); i += 3) f.query_cached(pts[i], 0);
  for (int slot : {1, 0})
    for (const Vector3d& p : pts) {
      const SesQuery q = f.query(p), s = f.query_sparse(p, slot);
      ASSERT_NEAR(q.value, s.value, 1e-12);
      ASSERT_EQ(q.has_probe, s.has_probe);
      ASSERT_EQ(q.atom, s.atom);
      if (q.has_probe) ASSERT_LT((q.probe - s.probe).norm(), 1e-9);
    }
}

TEST_F(SyntheticSes, RegionCachedOnceIsTheQueryInEverySlot) {
  // cache_region() sets up the small cells of a box for every slot at once (an Aligner's
  // reference): the sparse and the cached query read them, in any slot, and give the
  // query's value, probe position and atom to the bit; outside the box as before.
  const std::vector<Vector3d> pts = points_near_atoms(x, 5000, 3.0, 17);
  std::vector<SesQuery> before;
  for (const Vector3d& p : pts) before.push_back(f->query(p));
  Vector3d lo = x[0], hi = x[0];
  for (const Vector3d& c : x) lo = lo.cwiseMin(c), hi = hi.cwiseMax(c);
  // half the molecule's box: queries on both sides of its edge
  f->cache_region(lo, 0.5 * (lo + hi));
  for (int slot : {3, 0})
    for (size_t i = 0; i < pts.size(); ++i) {
      const SesQuery s = f->query_sparse(pts[i], slot), c = f->query_cached(pts[i], slot);
      for (const SesQuery& q : {s, c}) {
        ASSERT_EQ(q.value, before[i].value);
        ASSERT_EQ(q.has_probe, before[i].has_probe);
        ASSERT_EQ(q.atom, before[i].atom);
        ASSERT_EQ(q.radial, before[i].radial);
        if (q.has_probe) ASSERT_EQ(q.probe, before[i].probe);
      }
    }
}

TEST(SesDistance, ProjectionFromTheSolventSideOfACreaseIsOnTheSurfaceOrRefused) {
  // Regression (7Q27_8KC, 7QF4_RBF): from the solvent side of a crease the point at r_p
  // from the nearest probe position lies where a second position is nearer, 0.01-0.03 Å
  // off the surface, and vertices "placed" there broke the mesh's distance bound.
  // Three atoms 5 Å apart: the probe positions above and below the triangle are 2.3 Å
  // apart, closer than 2 r_p, so their concave patches cut each other in a crease.
  const double a = 5.0;
  std::vector<Vector3d> x = {{0, 0, 0}, {a, 0, 0}, {a / 2, a * std::sqrt(3.0) / 2, 0}};
  std::vector<double> r(3, 1.7);
  SesDistance f(x, r, kProbe);
  const Vector3d centre = (x[0] + x[1] + x[2]) / 3.0;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int projected = 0, refused = 0;
  for (int k = 0; k < 40000; ++k) {
    const Vector3d p = centre + Vector3d(2.0 * u(rng), 2.0 * u(rng), 0.6 * u(rng));
    const double d = f.signed_distance(p);
    if (!(d > 0 && d < 0.3)) continue;
    Vector3d on, n;
    if (!f.project(p, &on, &n)) {
      ++refused;
      continue;
    }
    ++projected;
    EXPECT_LT(std::abs(f.signed_distance(on)), 1e-9);
  }
  EXPECT_GT(projected, 1000);
  EXPECT_GT(refused, 100);  // the case is exercised
}

TEST(SesDistance, CircleWhoseSecondSphereIsOutOfReachIsNotRead) {
  // Regression (heap-buffer-overflow in eval, issue 14): a circle was gathered from its
  // first sphere by a loose bound though its second sphere was out of reach, and the
  // depth of that sphere was read one past the end of the local arrays. Atoms 0 and 1
  // overlap, x sits just inside their circle where the deepest sphere's projection is
  // buried (so the circles are scanned); circle (1, 2) passes the bound, atom 2 does not.
  const std::vector<Vector3d> x = {{-2, 0, 0}, {0, 0, 0}, {4, 0, 0}};
  const std::vector<double> r(3, 1.5);
  SesDistance f(x, r, kProbe);
  const Vector3d p(-1, 2.6, 0);
  // The nearest probe position is on circle (0, 1): centre (-1, 0, 0), in the x = -1 plane.
  const double rho = std::sqrt(2.9 * 2.9 - 1.0);
  const SesQuery q = f.query(p);
  ASSERT_TRUE(q.has_probe);
  EXPECT_NEAR(q.value, kProbe - (rho - 2.6), 1e-12);
  EXPECT_NEAR((q.probe - Vector3d(-1, rho, 0)).norm(), 0.0, 1e-12);
  EXPECT_EQ(f.query_cached(p).value, q.value);
  std::vector<double> grid;
  f.evaluate_grid(p, 0.1, 1, 1, 1, &grid);
  EXPECT_EQ(grid[0], q.value);
}

TEST(MeshVolume, SameVolumeFarFromTheOrigin) {
  // Regression (issue 14): the volume was summed about the origin, and a molecule moved
  // 1e5 Å away gained 0.2 % (4x at 1e6 Å) from cancellation between large terms.
  const SurfaceMesh s = ses_mesh({Vector3d(0, 0, 0), Vector3d(1.5, 0, 0), Vector3d(2.3, 1.2, 0)},
                                 {1.7, 1.7, 1.7});
  TriMesh moved = s.mesh;
  for (auto v : moved.vertices()) moved.set_point(v, moved.point(v) + OpenMesh::Vec3d(1e6, -1e6, 1e6));
  EXPECT_NEAR(mesh_volume(moved), s.volume, 1e-6 * s.volume);
}
