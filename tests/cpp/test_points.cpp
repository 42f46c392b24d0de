// The points stage on meshes built here: geodesic icospheres (the icosahedron's faces
// cut into f² triangles, pushed onto the sphere), a radially deformed "peanut", and two
// disjoint spheres. Invariants: exact N, connected patches, points on the mesh, the
// symmetric configurations Lloyd relaxation must keep, convergence, spacing better than
// farthest-point sampling, determinism, pose invariance.
#include "surfalign/points.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <map>
#include <set>
#include <stdexcept>
#include <vector>

namespace {

using surfalign::PointOptions;
using surfalign::PointSampler;
using surfalign::SurfacePoints;
using surfalign::TriMesh;
using Eigen::Vector3d;

const double kPhi = (1.0 + std::sqrt(5.0)) / 2.0;

std::vector<Vector3d> icosahedron_vertices() {
  std::vector<Vector3d> v;
  for (double s : {-1.0, 1.0})
    for (double t : {-1.0, 1.0}) {
      v.emplace_back(0.0, s, t * kPhi);
      v.emplace_back(s, t * kPhi, 0.0);
      v.emplace_back(t * kPhi, 0.0, s);
    }
  for (auto& p : v) p.normalize();
  return v;
}

// The 20 faces, outward: triples of mutually adjacent vertices.
std::vector<std::array<int, 3>> icosahedron_faces(const std::vector<Vector3d>& v) {
  double e = 1e9;  // edge length
  for (size_t i = 1; i < v.size(); ++i) e = std::min(e, (v[0] - v[i]).norm());
  auto adjacent = [&](int a, int b) { return std::abs((v[a] - v[b]).norm() - e) < 1e-9; };
  std::vector<std::array<int, 3>> faces;
  for (int a = 0; a < 12; ++a)
    for (int b = a + 1; b < 12; ++b)
      for (int c = b + 1; c < 12; ++c)
        if (adjacent(a, b) && adjacent(b, c) && adjacent(a, c)) {
          if ((v[b] - v[a]).cross(v[c] - v[a]).dot(v[a] + v[b] + v[c]) > 0)
            faces.push_back({a, b, c});
          else
            faces.push_back({a, c, b});
        }
  return faces;
}

struct MeshArrays {
  std::vector<Vector3d> vertices;
  std::vector<std::array<int, 3>> faces;
};

// Frequency-f geodesic sphere of unit radius, with icosahedral symmetry (every
// icosahedron face is cut the same way).
MeshArrays unit_icosphere(int f) {
  const auto ico = icosahedron_vertices();
  const auto ico_faces = icosahedron_faces(ico);
  MeshArrays m;
  std::map<std::array<int, 6>, int> index;  // canonical (corner, weight) pairs -> vertex
  auto vertex = [&](const std::array<int, 3>& corner, int i, int j) {
    const int w[3] = {i, j, f - i - j};
    std::vector<std::pair<int, int>> key;
    for (int k = 0; k < 3; ++k)
      if (w[k] > 0) key.emplace_back(corner[k], w[k]);
    std::sort(key.begin(), key.end());
    std::array<int, 6> k6{-1, -1, -1, -1, -1, -1};
    for (size_t k = 0; k < key.size(); ++k) {
      k6[2 * k] = key[k].first;
      k6[2 * k + 1] = key[k].second;
    }
    auto it = index.find(k6);
    if (it != index.end()) return it->second;
    Vector3d p = Vector3d::Zero();
    for (auto [c, wt] : key) p += wt * ico[c];
    m.vertices.push_back(p.normalized());
    return index[k6] = static_cast<int>(m.vertices.size()) - 1;
  };
  for (const auto& c : ico_faces) {
    for (int i = 0; i < f; ++i)
      for (int j = 0; i + j < f; ++j) {
        std::array<int, 3> up{vertex(c, i, j), vertex(c, i + 1, j), vertex(c, i, j + 1)};
        m.faces.push_back(up);
        if (i + j + 2 <= f)
          m.faces.push_back({vertex(c, i + 1, j), vertex(c, i + 1, j + 1), vertex(c, i, j + 1)});
      }
  }
  for (auto& t : m.faces) {
    const Vector3d &a = m.vertices[t[0]], &b = m.vertices[t[1]], &d = m.vertices[t[2]];
    if ((b - a).cross(d - a).dot(a + b + d) < 0) std::swap(t[1], t[2]);
  }
  return m;
}

// Radius as a function of direction; the mesh stays star-shaped, hence oriented.
MeshArrays radial_mesh(int f, const std::function<double(const Vector3d&)>& radius) {
  MeshArrays m = unit_icosphere(f);
  for (auto& p : m.vertices) p *= radius(p);
  return m;
}

TriMesh to_mesh(const MeshArrays& m, const Eigen::Matrix3d& rotation = Eigen::Matrix3d::Identity(),
                const Vector3d& shift = Vector3d::Zero()) {
  std::vector<double> v;
  std::vector<int32_t> f;
  for (const auto& p : m.vertices) {
    const Vector3d q = rotation * p + shift;
    v.insert(v.end(), {q[0], q[1], q[2]});
  }
  for (const auto& t : m.faces) f.insert(f.end(), {t[0], t[1], t[2]});
  return surfalign::from_arrays(v, f);
}

MeshArrays sphere(double r, int f) {
  return radial_mesh(f, [r](const Vector3d&) { return r; });
}

// Elongated, with a concave waist: r = 3 + 2.2 z² (unit direction z), 5.2 Å at the poles.
MeshArrays peanut(int f) {
  return radial_mesh(f, [](const Vector3d& u) { return 3.0 - 1.2 * u[0] * u[0] + 2.2 * u[2] * u[2]; });
}

MeshArrays two_spheres() {
  MeshArrays a = sphere(4.0, 20), b = sphere(3.0, 15);
  const int offset = static_cast<int>(a.vertices.size());
  for (auto p : b.vertices) a.vertices.push_back(p + Vector3d(10.0, 0.0, 0.0));
  for (auto t : b.faces) a.faces.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  return a;
}

double mean_edge(const TriMesh& mesh) {
  double s = 0.0;
  for (auto e : mesh.edges()) s += mesh.calc_edge_length(e);
  return s / mesh.n_edges();
}

// Each label's faces form one piece, connected across edges (patches) or, with
// by_vertex, across shared vertices (the Voronoi cells of the extended dual graph);
// returns the number of labels seen.
int check_connected(const TriMesh& mesh, const std::vector<int32_t>& label, int n_labels,
                    bool by_vertex = false) {
  std::vector<int> pieces(n_labels, 0);
  std::vector<char> seen(mesh.n_faces(), 0);
  for (auto f0 : mesh.faces()) {
    if (seen[f0.idx()] || label[f0.idx()] < 0) continue;
    const int l = label[f0.idx()];
    ++pieces[l];
    std::vector<TriMesh::FaceHandle> stack{f0};
    seen[f0.idx()] = 1;
    while (!stack.empty()) {
      auto f = stack.back();
      stack.pop_back();
      auto visit = [&](TriMesh::FaceHandle g) {
        if (!seen[g.idx()] && label[g.idx()] == l) {
          seen[g.idx()] = 1;
          stack.push_back(g);
        }
      };
      if (by_vertex) {
        for (auto v : mesh.fv_range(f))
          for (auto g : mesh.vf_range(v)) visit(g);
      } else {
        for (auto g : mesh.ff_range(f)) visit(g);
      }
    }
  }
  int present = 0;
  for (int l = 0; l < n_labels; ++l) {
    EXPECT_LE(pieces[l], 1) << "label " << l << " falls into " << pieces[l] << " pieces";
    present += pieces[l] > 0;
  }
  return present;
}

// Distance of p from triangle f's plane and whether it lies inside the triangle.
void expect_on_triangle(const TriMesh& mesh, const Vector3d& p, int f) {
  auto it = mesh.cfv_iter(TriMesh::FaceHandle(f));
  const Vector3d a = surfalign::to_eigen(mesh.point(*it));
  const Vector3d b = surfalign::to_eigen(mesh.point(*++it));
  const Vector3d c = surfalign::to_eigen(mesh.point(*++it));
  const Vector3d n = (b - a).cross(c - a);
  EXPECT_LT(std::abs(n.normalized().dot(p - a)), 1e-9);
  for (auto [u, v] : {std::pair{a, b}, std::pair{b, c}, std::pair{c, a}})
    EXPECT_GE((v - u).cross(p - u).dot(n), -1e-9 * n.squaredNorm()) << "point outside its triangle";
}

int expected_n(double area, double spacing) {
  return static_cast<int>(std::lround(area * 2.0 / (std::sqrt(3.0) * spacing * spacing)));
}

class PointsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    sphere_ = new TriMesh(to_mesh(sphere(4.0, 20)));
    peanut_ = new TriMesh(to_mesh(peanut(24)));
  }
  static void TearDownTestSuite() {
    delete sphere_;
    delete peanut_;
  }
  static TriMesh* sphere_;
  static TriMesh* peanut_;
};
TriMesh* PointsTest::sphere_ = nullptr;
TriMesh* PointsTest::peanut_ = nullptr;

TEST_F(PointsTest, TestMeshesHaveTheSurfaceStageResolution) {
  for (const TriMesh* m : {sphere_, peanut_}) {
    EXPECT_TRUE(surfalign::check_manifold(*m).closed_manifold);
    EXPECT_GT(surfalign::mesh_volume(*m), 0.0);
    EXPECT_NEAR(mean_edge(*m), 0.24, 0.06);
  }
}

TEST_F(PointsTest, ExactlyNPoints) {
  for (const TriMesh* m : {sphere_, peanut_})
    for (double spacing : {2.0, 1.5, 1.0}) {
      PointOptions o;
      o.spacing = spacing;
      const SurfacePoints p = surfalign::uniform_points(*m, {}, o);
      const int n = expected_n(surfalign::mesh_area(*m), spacing);
      EXPECT_EQ(static_cast<int>(p.positions.size()), n) << "spacing " << spacing;
      EXPECT_EQ(p.normals.size(), p.positions.size());
      EXPECT_EQ(p.cell_area.size(), p.positions.size());
      EXPECT_EQ(p.triangle.size(), p.positions.size());
      EXPECT_EQ(p.nearest_atom.size(), p.positions.size());
      EXPECT_EQ(p.patch.size(), m->n_faces());
      EXPECT_EQ(p.cell.size(), m->n_faces());
    }
  PointOptions o;
  o.point_density = 0.5;
  const SurfacePoints p = surfalign::uniform_points(*sphere_, {}, o);
  EXPECT_EQ(static_cast<long>(p.positions.size()), std::lround(0.5 * surfalign::mesh_area(*sphere_)));
}

TEST_F(PointsTest, PartitionHasNConnectedBalancedPatches) {
  for (const TriMesh* m : {sphere_, peanut_})
    for (double spacing : {2.0, 1.0}) {
      PointOptions o;
      o.spacing = spacing;
      o.max_iterations = 0;
      const SurfacePoints p = surfalign::uniform_points(*m, {}, o);
      const int n = static_cast<int>(p.positions.size());
      EXPECT_EQ(check_connected(*m, p.patch, n), n);
      std::vector<double> area(n, 0.0);
      for (auto f : m->faces()) area[p.patch[f.idx()]] += m->calc_face_area(f);
      const double mean = surfalign::mesh_area(*m) / n;
      for (double a : area) {
        EXPECT_GT(a, 0.7 * mean);
        EXPECT_LT(a, 1.3 * mean);
      }
      // The final Voronoi cells cover the mesh, one cell per point, each around its point.
      EXPECT_EQ(check_connected(*m, p.cell, n, true), n);
      for (int i = 0; i < n; ++i) EXPECT_EQ(p.cell[p.triangle[i]], i);
    }
}

TEST_F(PointsTest, ManyPatchesStayConnectedAndNonEmpty) {
  // Near one patch per few triangles METIS may return empty or split parts: repaired.
  for (int per_patch : {12, 4, 2, 1}) {
    PointOptions o;
    o.point_density = static_cast<double>(sphere_->n_faces()) / per_patch / surfalign::mesh_area(*sphere_);
    o.max_iterations = 2;
    const SurfacePoints p = surfalign::uniform_points(*sphere_, {}, o);
    const int n = static_cast<int>(p.positions.size());
    EXPECT_EQ(check_connected(*sphere_, p.patch, n), n) << per_patch << " triangles per patch";
    std::set<int> tris(p.triangle.begin(), p.triangle.end());
    EXPECT_EQ(static_cast<int>(tris.size()), n) << "two points on one triangle";
  }
}

TEST_F(PointsTest, PointsLieOnTheirTriangles) {
  const double r = 4.0;
  const double sagitta = 0.3 * 0.3 / (8 * r) * 4;  // generous bound for the chord depth
  for (int iterations : {0, 50}) {
    PointOptions o;
    o.max_iterations = iterations;
    const SurfacePoints p = surfalign::uniform_points(*sphere_, {}, o);
    for (size_t i = 0; i < p.positions.size(); ++i) {
      expect_on_triangle(*sphere_, p.positions[i], p.triangle[i]);
      EXPECT_LE(p.positions[i].norm(), r + 1e-9);
      EXPECT_GE(p.positions[i].norm(), r - sagitta);
      EXPECT_NEAR(p.normals[i].norm(), 1.0, 1e-12);
      EXPECT_GT(p.normals[i].dot(p.positions[i].normalized()), 0.999);
    }
  }
  const SurfacePoints q = surfalign::uniform_points(*peanut_, {});
  for (size_t i = 0; i < q.positions.size(); ++i) expect_on_triangle(*peanut_, q.positions[i], q.triangle[i]);
}

// Relaxation from a symmetric configuration on the icosahedrally symmetric sphere.
std::vector<Vector3d> relax_on_sphere(const TriMesh& mesh, const std::vector<Vector3d>& start,
                                      int max_iterations, SurfacePoints* out = nullptr) {
  PointSampler sampler(mesh, {});
  PointOptions o;
  o.max_iterations = max_iterations;
  o.tolerance = 0.0;  // run until no point changes triangle
  SurfacePoints p = sampler.relax(start, o);
  if (out) *out = p;
  return p.positions;
}

TEST_F(PointsTest, DodecahedralPointsAreAFixedPoint) {
  // 20 points at the icosahedron's face centres: each Voronoi cell is that face's
  // spherical triangle, which the mesh's 3-fold symmetry about the face centre maps to
  // itself, so its barycentre projects back onto the point.
  const auto ico = icosahedron_vertices();
  std::vector<Vector3d> start;
  for (const auto& t : icosahedron_faces(ico))
    start.push_back(4.0 * (ico[t[0]] + ico[t[1]] + ico[t[2]]).normalized());
  SurfacePoints p;
  const auto end = relax_on_sphere(*sphere_, start, 1, &p);
  for (size_t i = 0; i < start.size(); ++i) EXPECT_LT((end[i] - start[i]).norm(), 0.05) << i;
  const double cell = surfalign::mesh_area(*sphere_) / 20.0;
  for (double a : p.cell_area) EXPECT_NEAR(a, cell, 0.05 * cell);
}

// Sorted pairwise distances: the shape of a point set, whatever its orientation.
std::vector<double> pair_distances(const std::vector<Vector3d>& x) {
  std::vector<double> d;
  for (size_t i = 0; i < x.size(); ++i)
    for (size_t j = i + 1; j < x.size(); ++j) d.push_back((x[i] - x[j]).norm());
  std::sort(d.begin(), d.end());
  return d;
}

void expect_same_shape(const std::vector<Vector3d>& a, const std::vector<Vector3d>& b,
                       double relative) {
  const auto da = pair_distances(a), db = pair_distances(b);
  ASSERT_EQ(da.size(), db.size());
  for (size_t k = 0; k < da.size(); ++k) EXPECT_NEAR(da[k], db[k], relative * db[k]) << "pair " << k;
}

// On a sphere a rotated CVT is a CVT again: the mesh pins the orientation only weakly, so
// these tests compare shapes (pair distances), not positions.
TEST_F(PointsTest, PerturbedIcosahedralPointsConvergeBack) {
  const auto ico = icosahedron_vertices();
  std::vector<Vector3d> start, ideal;
  for (size_t i = 0; i < ico.size(); ++i) {
    // A tangential push of 0.5 Å in a direction that differs per point.
    Vector3d t = ico[i].cross(Vector3d(std::cos(i), std::sin(i), 0.3)).normalized();
    start.push_back(4.0 * ico[i] + 0.5 * t);
    ideal.push_back(4.0 * ico[i]);
  }
  SurfacePoints p;
  const auto end = relax_on_sphere(*sphere_, start, 100, &p);
  EXPECT_TRUE(p.converged);
  EXPECT_LT(p.nn_distance_cv, 0.01);
  EXPECT_GT(p.nn_distance_cv_initial, 0.04);
  // Cells this large (~1700 triangles) show the anisotropy of shortest paths on the
  // extended dual graph: distances come out within ~2 % of the icosahedron's.
  expect_same_shape(end, ideal, 0.03);
}

TEST_F(PointsTest, PerturbedOctahedralPointsConvergeBack) {
  std::vector<Vector3d> axes;
  for (int k = 0; k < 3; ++k)
    for (double s : {-1.0, 1.0}) axes.push_back(4.0 * s * Vector3d::Unit(k));
  std::vector<Vector3d> start;
  for (size_t i = 0; i < axes.size(); ++i)
    start.push_back(4.0 * (axes[i] + 0.12 * axes[(i + 2) % 6] + 0.07 * axes[(i + 4) % 6]).normalized());
  SurfacePoints p;
  const auto end = relax_on_sphere(*sphere_, start, 100, &p);
  EXPECT_TRUE(p.converged);
  EXPECT_LT(p.nn_distance_cv, 0.01);
  expect_same_shape(end, axes, 0.015);
}

TEST_F(PointsTest, ConvergenceIsReported) {
  PointSampler sampler(*sphere_, {});
  PointOptions o;
  const SurfacePoints full = sampler.sample(o);
  EXPECT_TRUE(full.converged);
  EXPECT_GE(full.iterations, 2);
  EXPECT_LT(full.iterations, o.max_iterations);
  o.max_iterations = 1;
  const SurfacePoints one = sampler.sample(o);
  EXPECT_EQ(one.iterations, 1);
  EXPECT_FALSE(one.converged);
  o.max_iterations = 0;
  const SurfacePoints none = sampler.sample(o);
  EXPECT_EQ(none.iterations, 0);
  EXPECT_FALSE(none.converged);
  EXPECT_EQ(none.nn_distance_cv, none.nn_distance_cv_initial);
}

double fps_cv(const TriMesh& mesh, int n, bool geodesic) {
  const auto idx = surfalign::farthest_point_sample(mesh, n, geodesic);
  std::vector<Vector3d> x;
  for (int v : idx) x.push_back(surfalign::to_eigen(mesh.point(TriMesh::VertexHandle(v))));
  return surfalign::nn_distance_stats(x).cv;
}

TEST_F(PointsTest, RelaxedSpacingBeatsFarthestPointSampling) {
  for (const TriMesh* m : {sphere_, peanut_}) {
    const SurfacePoints p = surfalign::uniform_points(*m, {});
    const int n = static_cast<int>(p.positions.size());
    const double geodesic = fps_cv(*m, n, true), euclidean = fps_cv(*m, n, false);
    std::printf("[ points   ] N %d  NN mean %.3f -> %.3f Å  CV %.4f -> %.4f  (%d steps)  "
                "farthest-point CV %.4f geodesic, %.4f Euclidean\n",
                n, p.nn_distance_mean_initial, p.nn_distance_mean, p.nn_distance_cv_initial,
                p.nn_distance_cv, p.iterations, geodesic, euclidean);
    EXPECT_LT(p.nn_distance_cv, p.nn_distance_cv_initial);
    EXPECT_LT(p.nn_distance_cv, geodesic);
    EXPECT_LT(p.nn_distance_cv, euclidean);
    // Hexagonal packing gives neighbours at d = 2 Å on a plane; a closed surface of ~50
    // points needs 12 pentagons and chords are shorter than arcs.
    EXPECT_GT(p.nn_distance_mean, 0.8 * 2.0);
    EXPECT_LT(p.nn_distance_mean, 2.0);
  }
}

TEST_F(PointsTest, FarthestPointStartIsAsGoodAfterRelaxation) {
  for (const TriMesh* m : {sphere_, peanut_}) {
    PointOptions o;
    o.init = surfalign::PointInit::farthest_point;
    const SurfacePoints p = surfalign::uniform_points(*m, {}, o);
    const int n = static_cast<int>(p.positions.size());
    EXPECT_EQ(n, expected_n(surfalign::mesh_area(*m), 2.0));
    EXPECT_EQ(check_connected(*m, p.patch, n, true), n);  // the start points' cells
    for (int i = 0; i < n; ++i) expect_on_triangle(*m, p.positions[i], p.triangle[i]);
    EXPECT_TRUE(p.converged);
    EXPECT_LT(p.nn_distance_cv, fps_cv(*m, n, false));
  }
}

TEST_F(PointsTest, SamplerServesRepeatedCallsAlike) {
  PointSampler sampler(*peanut_, {});
  PointOptions fine;
  fine.spacing = 1.0;
  const SurfacePoints a = sampler.sample();
  const SurfacePoints b = sampler.sample(fine);
  const SurfacePoints c = sampler.sample();
  EXPECT_GT(b.positions.size(), 3 * a.positions.size());
  EXPECT_EQ(a.positions, c.positions);
  EXPECT_EQ(a.cell, c.cell);
}

TEST_F(PointsTest, SameInputSameOutput) {
  const SurfacePoints a = surfalign::uniform_points(*peanut_, {});
  const SurfacePoints b = surfalign::uniform_points(*peanut_, {});
  ASSERT_EQ(a.positions.size(), b.positions.size());
  for (size_t i = 0; i < a.positions.size(); ++i) {
    EXPECT_EQ(a.positions[i], b.positions[i]);
    EXPECT_EQ(a.normals[i], b.normals[i]);
  }
  EXPECT_EQ(a.triangle, b.triangle);
  EXPECT_EQ(a.patch, b.patch);
  EXPECT_EQ(a.cell, b.cell);
  EXPECT_EQ(a.cell_area, b.cell_area);
  EXPECT_EQ(a.iterations, b.iterations);
}

TEST_F(PointsTest, RigidlyMovedMeshGivesMovedPoints) {
  const MeshArrays shape = peanut(24);
  const Eigen::Matrix3d rot =
      Eigen::AngleAxisd(1.1, Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix();
  const Vector3d shift(12.5, -3.0, 7.25);
  const SurfacePoints a = surfalign::uniform_points(to_mesh(shape), {});
  const SurfacePoints b = surfalign::uniform_points(to_mesh(shape, rot, shift), {});
  ASSERT_EQ(a.positions.size(), b.positions.size());
  double dev = 0.0;
  for (size_t i = 0; i < a.positions.size(); ++i)
    dev += (rot * a.positions[i] + shift - b.positions[i]).norm();
  dev /= a.positions.size();
  EXPECT_LT(dev, 0.1);
}

// Embree holds the mesh in single precision: with absolute coordinates, a mesh 5e4 Å
// from the origin was rounded to 4 mÅ, the closest-point search radius (shrunk to the
// best distance plus 1e-6 Å) passed over the nearest triangle, and the points moved by
// up to 0.08 Å from those of the same mesh at the origin (surfalign-engine points on
// paracetamol moved by (5e4, -5e4, 5e4)).
TEST_F(PointsTest, MeshFarFromTheOriginGivesTheSamePointsMoved) {
  const MeshArrays shape = peanut(24);
  const Vector3d shift(5e4, -5e4, 5e4);
  for (const auto init : {surfalign::PointInit::metis, surfalign::PointInit::farthest_point}) {
    PointOptions o;
    o.init = init;
    const SurfacePoints a = surfalign::uniform_points(to_mesh(shape), {}, o);
    const SurfacePoints b =
        surfalign::uniform_points(to_mesh(shape, Eigen::Matrix3d::Identity(), shift), {}, o);
    ASSERT_EQ(a.positions.size(), b.positions.size());
    EXPECT_EQ(a.triangle, b.triangle);
    double worst = 0.0;
    for (size_t i = 0; i < a.positions.size(); ++i)
      worst = std::max(worst, (a.positions[i] + shift - b.positions[i]).norm());
    EXPECT_LT(worst, 1e-6);
  }
}

TEST_F(PointsTest, NearestAtomComesFromTheMesh) {
  // Two "atoms": the upper and the lower half of the sphere.
  std::vector<int32_t> atom(sphere_->n_vertices());
  for (auto v : sphere_->vertices()) atom[v.idx()] = sphere_->point(v)[2] > 0 ? 7 : 3;
  const SurfacePoints p = surfalign::uniform_points(*sphere_, atom);
  for (size_t i = 0; i < p.positions.size(); ++i) {
    if (std::abs(p.positions[i][2]) < 0.3) continue;
    EXPECT_EQ(p.nearest_atom[i], p.positions[i][2] > 0 ? 7 : 3);
  }
  const SurfacePoints q = surfalign::uniform_points(*sphere_, {});
  for (int32_t a : q.nearest_atom) EXPECT_EQ(a, -1);
}

TEST_F(PointsTest, OneAndTwoPoints) {
  const double area = surfalign::mesh_area(*sphere_);
  for (int n : {1, 2, 3}) {
    PointOptions o;
    o.point_density = n / area;
    const SurfacePoints p = surfalign::uniform_points(*sphere_, {}, o);
    ASSERT_EQ(static_cast<int>(p.positions.size()), n);
    EXPECT_EQ(check_connected(*sphere_, p.patch, n), n);
    for (int i = 0; i < n; ++i) {
      expect_on_triangle(*sphere_, p.positions[i], p.triangle[i]);
      EXPECT_NEAR(p.cell_area[i], area / n, 0.1 * area / n);
    }
    if (n == 2) EXPECT_GT((p.positions[0] - p.positions[1]).norm(), 7.0);  // antipodal-ish
  }
}

TEST_F(PointsTest, DisjointComponentsShareThePointsByArea) {
  const TriMesh mesh = to_mesh(two_spheres());
  const SurfacePoints p = surfalign::uniform_points(mesh, {});
  const int n = static_cast<int>(p.positions.size());
  EXPECT_EQ(n, expected_n(surfalign::mesh_area(mesh), 2.0));
  EXPECT_EQ(check_connected(mesh, p.patch, n), n);
  int on_small = 0;
  for (const auto& x : p.positions) on_small += x[0] > 5.0;
  const double small_share = 9.0 / 25.0;  // 3² / (3² + 4²)
  EXPECT_NEAR(on_small, small_share * n, 1.0);
  for (size_t i = 0; i < p.positions.size(); ++i) expect_on_triangle(mesh, p.positions[i], p.triangle[i]);
}

TEST_F(PointsTest, BadOptionsAreRejected) {
  PointSampler sampler(*sphere_, {});
  auto with = [](double spacing, double density, int iterations) {
    PointOptions o;
    o.spacing = spacing;
    o.point_density = density;
    o.max_iterations = iterations;
    return o;
  };
  EXPECT_THROW(sampler.sample(with(0.0, 0.0, 50)), std::invalid_argument);
  EXPECT_THROW(sampler.sample(with(-2.0, 0.0, 50)), std::invalid_argument);
  EXPECT_THROW(sampler.sample(with(NAN, 0.0, 50)), std::invalid_argument);
  EXPECT_THROW(sampler.sample(with(2.0, -1.0, 50)), std::invalid_argument);
  EXPECT_THROW(sampler.sample(with(100.0, 0.0, 50)), std::invalid_argument);   // N = 0
  EXPECT_THROW(sampler.sample(with(0.01, 0.0, 50)), std::invalid_argument);    // N > faces
  EXPECT_THROW(sampler.sample(with(2.0, 0.0, -1)), std::invalid_argument);
  EXPECT_NO_THROW(sampler.sample(with(-2.0, 0.3, 5)));  // density overrides spacing
  EXPECT_THROW(PointSampler(*sphere_, std::vector<int32_t>(5, 0)), std::invalid_argument);
  EXPECT_THROW(PointSampler(TriMesh(), {}), std::invalid_argument);
  EXPECT_THROW(sampler.relax({}, {}), std::invalid_argument);
  EXPECT_THROW(surfalign::farthest_point_sample(*sphere_, 0), std::invalid_argument);
}

TEST(PointsStats, NearestNeighbourDistances) {
  std::vector<Vector3d> grid;
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 4; ++j) grid.emplace_back(1.5 * i, 1.5 * j, 0.0);
  auto s = surfalign::nn_distance_stats(grid);
  EXPECT_NEAR(s.mean, 1.5, 1e-12);
  EXPECT_NEAR(s.cv, 0.0, 1e-12);
  // Two pairs: distances 1, 1, 3, 3 -> mean 2, std 1.
  s = surfalign::nn_distance_stats({{0, 0, 0}, {1, 0, 0}, {10, 0, 0}, {10, 3, 0}});
  EXPECT_NEAR(s.mean, 2.0, 1e-12);
  EXPECT_NEAR(s.cv, 0.5, 1e-12);
  EXPECT_EQ(surfalign::nn_distance_stats({{1, 2, 3}}).cv, 0.0);
}

TEST_F(PointsTest, FarthestPointSampleIsDistinctAndDeterministic) {
  for (bool geodesic : {true, false}) {
    const auto a = surfalign::farthest_point_sample(*peanut_, 100, geodesic);
    const auto b = surfalign::farthest_point_sample(*peanut_, 100, geodesic);
    EXPECT_EQ(a, b);
    EXPECT_EQ(std::set<int32_t>(a.begin(), a.end()).size(), 100u);
  }
}

}  // namespace
