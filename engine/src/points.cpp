#include "surfalign/points.hpp"
#include "surfalign/validate.hpp"

#include "stopwatch.hpp"
#include "embree_scene.hpp"
#include "face_graph.hpp"
#include "metis_partition.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>

namespace surfalign {

using detail::DualDijkstra;
using detail::EmbreeScene;
using detail::FaceGraph;
using detail::SurfaceHit;

namespace {

using detail::Clock;
using detail::seconds_since;

std::string fmt(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", x);
  return buf;
}

// Euclidean farthest-point sample of n face barycentres, from the face farthest from
// the area centroid. One face in stride is a candidate, ~16 per point: the relaxation
// needs no finer start. A grid of spacing-sized cells limits each update to candidates
// nearer the new sample than the largest distance left (the new sample's own), and a
// lazy max-heap finds the next sample: about linear in n instead of quadratic.
std::vector<int32_t> farthest_faces(const FaceGraph& g, int n, double spacing) {
  const int stride = std::max(1, g.n_faces / (16 * n));
  const int m = (g.n_faces + stride - 1) / stride;
  std::vector<Eigen::Vector3d> x(m);
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (int i = 0; i < m; ++i) {
    x[i] = g.face_centre[static_cast<size_t>(i) * stride];
    lo = lo.cwiseMin(x[i]);
    hi = hi.cwiseMax(x[i]);
  }
  const double h = std::max(spacing, (hi - lo).maxCoeff() / 48.0);
  int dim[3];
  for (int k = 0; k < 3; ++k) dim[k] = static_cast<int>((hi[k] - lo[k]) / h) + 1;
  auto cell_coord = [&](double v, int k) {
    return std::clamp(static_cast<int>(std::floor((v - lo[k]) / h)), 0, dim[k] - 1);
  };
  const size_t n_cells = static_cast<size_t>(dim[0]) * dim[1] * dim[2];
  std::vector<int32_t> start(n_cells + 1, 0), member(m), cell(m);
  for (int i = 0; i < m; ++i) {
    cell[i] = (cell_coord(x[i][2], 2) * dim[1] + cell_coord(x[i][1], 1)) * dim[0] +
              cell_coord(x[i][0], 0);
    ++start[cell[i] + 1];
  }
  for (size_t c = 0; c < n_cells; ++c) start[c + 1] += start[c];
  {
    std::vector<int32_t> fill(start.begin(), start.end() - 1);
    for (int i = 0; i < m; ++i) member[fill[cell[i]]++] = i;
  }

  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (int f = 0; f < g.n_faces; ++f) centroid += g.face_area[f] * g.face_centre[f];
  centroid /= g.area > 0.0 ? g.area : 1.0;
  int s = 0;
  for (int i = 1; i < m; ++i)
    if ((x[i] - centroid).squaredNorm() > (x[s] - centroid).squaredNorm()) s = i;

  std::vector<double> dist(m, std::numeric_limits<double>::infinity());
  std::vector<std::pair<double, int32_t>> heap;  // max-heap, entries may be stale (too large)
  std::vector<int32_t> sample;
  sample.reserve(n);
  double reach2 = std::numeric_limits<double>::infinity();  // largest distance² left
  for (int k = 0; k < n; ++k) {
    sample.push_back(static_cast<int32_t>(s) * stride);
    if (k + 1 == n) break;
    const double reach = std::sqrt(reach2);
    int c0[3], c1[3];
    for (int a = 0; a < 3; ++a) {
      c0[a] = std::isfinite(reach) ? cell_coord(x[s][a] - reach, a) : 0;
      c1[a] = std::isfinite(reach) ? cell_coord(x[s][a] + reach, a) : dim[a] - 1;
    }
    for (int cz = c0[2]; cz <= c1[2]; ++cz)
      for (int cy = c0[1]; cy <= c1[1]; ++cy)
        for (int cx = c0[0]; cx <= c1[0]; ++cx) {
          const size_t c = (static_cast<size_t>(cz) * dim[1] + cy) * dim[0] + cx;
          for (int32_t j = start[c]; j < start[c + 1]; ++j) {
            const int32_t i = member[j];
            dist[i] = std::min(dist[i], (x[i] - x[s]).squaredNorm());
          }
        }
    if (k == 0) {
      heap.reserve(m);
      for (int i = 0; i < m; ++i) heap.emplace_back(dist[i], i);
      std::make_heap(heap.begin(), heap.end());
    }
    // The top is the farthest candidate once its entry is current.
    while (heap.front().first > dist[heap.front().second]) {
      std::pop_heap(heap.begin(), heap.end());
      heap.back().first = dist[heap.back().second];
      std::push_heap(heap.begin(), heap.end());
    }
    s = heap.front().second;
    reach2 = heap.front().first;
  }
  return sample;
}

}  // namespace

// Per-label sums of area, area-weighted barycentre and normal; one per call, reused
// across its relaxation steps (so that a sampler may serve several threads).
namespace detail {
struct CellSums {
  std::vector<Eigen::Vector3d> centre, normal;
  std::vector<double> area;
};
}  // namespace detail
using detail::CellSums;

struct PointSampler::Impl {
  FaceGraph graph;
  std::vector<int32_t> nearest_atom;
  std::unique_ptr<EmbreeScene> scene;  // refers to graph: Impl never moves
  double setup_seconds = 0.0;

  // For every label 0..n-1 of the faces: the area-weighted barycentre of its faces,
  // projected onto the mesh along ± their area-weighted normal (the nearer hit); the
  // closest mesh point where no ray hits or the normal cancels (a patch that wraps
  // around a whole sphere). A label without faces gets face -1.
  void place(const std::vector<int32_t>& label, int n, CellSums* sums,
             std::vector<SurfaceHit>* out) const;
  SurfacePoints relax_from(std::vector<SurfaceHit> points, std::vector<int32_t> patch,
                           const PointOptions& options, double spacing,
                           SurfacePoints&& result) const;
  // The point spacing d of the options (given, or implied by the density).
  static double spacing_of(const PointOptions& o);
  static void check_relaxation(const PointOptions& o);
};

void PointSampler::Impl::place(const std::vector<int32_t>& label, int n, CellSums* sums,
                               std::vector<SurfaceHit>* out) const {
  std::vector<Eigen::Vector3d>& sum_centre = sums->centre;
  std::vector<Eigen::Vector3d>& sum_normal = sums->normal;
  std::vector<double>& sum_area = sums->area;
  sum_centre.assign(n, Eigen::Vector3d::Zero());
  sum_normal.assign(n, Eigen::Vector3d::Zero());
  sum_area.assign(n, 0.0);
  for (int f = 0; f < graph.n_faces; ++f) {
    const int32_t l = label[f];
    if (l < 0) continue;
    const double a = graph.face_area[f];
    sum_area[l] += a;
    sum_centre[l] += a * graph.face_centre[f];
    sum_normal[l] += a * graph.face_normal[f];
  }
  out->resize(n);
  for (int l = 0; l < n; ++l) {
    SurfaceHit& hit = (*out)[l];
    if (!(sum_area[l] > 0.0)) {
      hit = SurfaceHit{};
      continue;
    }
    const Eigen::Vector3d centre = sum_centre[l] / sum_area[l];
    const bool has_normal = sum_normal[l].norm() > 1e-6 * sum_area[l];
    if (!has_normal || !scene->project_along(centre, sum_normal[l], &hit))
      hit = scene->closest_point(centre);
  }
}

SurfacePoints PointSampler::Impl::relax_from(std::vector<SurfaceHit> points,
                                             std::vector<int32_t> patch,
                                             const PointOptions& options, double spacing,
                                             SurfacePoints&& r) const {
  const auto t0 = Clock::now();
  const int n = static_cast<int>(points.size());
  std::vector<int32_t> tri(n);
  std::vector<Eigen::Vector3d> xyz(n);
  for (int i = 0; i < n; ++i) {
    tri[i] = points[i].face;
    xyz[i] = points[i].point;
  }
  const NnDistanceStats before = nn_distance_stats(xyz);
  r.nn_distance_mean_initial = before.mean;
  r.nn_distance_cv_initial = before.cv;

  DualDijkstra cells(graph);
  CellSums sums;
  std::vector<SurfaceHit> next;
  std::vector<char> taken(graph.n_faces, 0);
  const double omega = options.over_relaxation;
  // Sources start at the points themselves, not at their triangles' barycentres (the
  // paper): with the triangle as the source the cells only change when a point changes
  // triangle, and the iteration stalls about a triangle's width short of the centroids
  // (measured: nearest-neighbour CV 0.10 instead of 0.05 on a sphere of 58 points).
  for (int it = 0; it < options.max_iterations; ++it) {
    cells.run(tri, xyz);
    if (patch.empty()) patch = cells.owner();  // no partition given: the start points' cells
    place(cells.owner(), n, &sums, &next);
    bool relocated = false;
    double step2 = 0.0;
    for (int i = 0; i < n; ++i) {
      if (next[i].face < 0) {
        // An empty cell (its point shares a triangle with another): move the point to
        // the face farthest from every point, the largest gap.
        relocated = true;
        for (int32_t t : tri) taken[t] = 1;
        for (const SurfaceHit& h : next)
          if (h.face >= 0) taken[h.face] = 1;
        int32_t far = -1;
        for (int f = 0; f < graph.n_faces; ++f)
          if (!taken[f] && (far < 0 || cells.distance()[f] > cells.distance()[far])) far = f;
        std::fill(taken.begin(), taken.end(), 0);
        if (far < 0) far = tri[i];  // every face holds a point: stay
        next[i].face = far;
        next[i].bary = Eigen::Vector3d::Constant(1.0 / 3.0);
        next[i].point = graph.face_centre[far];
        continue;
      }
      const Eigen::Vector3d step = next[i].point - xyz[i];
      step2 += step.squaredNorm();
      if (omega != 1.0) next[i] = scene->closest_point(xyz[i] + omega * step);
    }
    int moved = 0;
    for (int i = 0; i < n; ++i) {
      if (next[i].face != tri[i]) ++moved;
      tri[i] = next[i].face;
      xyz[i] = next[i].point;
    }
    points.swap(next);
    r.iterations = it + 1;
    r.last_step_rms = std::sqrt(step2 / n);
    if (!relocated && (moved == 0 || r.last_step_rms < options.tolerance * spacing)) {
      r.converged = true;
      break;
    }
  }
  if (r.iterations == 0) {
    cells.run(tri, xyz);
    if (patch.empty()) patch = cells.owner();
  }

  r.positions.resize(n);
  r.normals.resize(n);
  r.triangle = tri;
  r.nearest_atom.assign(n, -1);
  for (int i = 0; i < n; ++i) {
    const SurfaceHit& h = points[i];
    const int32_t* c = graph.corners(h.face);
    r.positions[i] = h.point;
    Eigen::Vector3d nrm = h.bary[0] * graph.vertex_normal[c[0]] +
                          h.bary[1] * graph.vertex_normal[c[1]] +
                          h.bary[2] * graph.vertex_normal[c[2]];
    const double len = nrm.norm();
    r.normals[i] = len > 1e-12 ? Eigen::Vector3d(nrm / len) : graph.face_normal[h.face];
    if (!nearest_atom.empty()) {
      int best = 0;
      double best_d = std::numeric_limits<double>::infinity();
      for (int k = 0; k < 3; ++k) {
        const double d = (graph.vertex[c[k]] - h.point).squaredNorm();
        if (d < best_d) {
          best_d = d;
          best = k;
        }
      }
      r.nearest_atom[i] = nearest_atom[c[best]];
    }
  }
  r.cell = cells.owner();
  r.cell_area.assign(n, 0.0);
  for (int f = 0; f < graph.n_faces; ++f)
    if (r.cell[f] >= 0) r.cell_area[r.cell[f]] += graph.face_area[f];
  r.patch = std::move(patch);
  const NnDistanceStats after = nn_distance_stats(r.positions);
  r.nn_distance_mean = after.mean;
  r.nn_distance_cv = after.cv;
  r.area = graph.area;
  r.seconds.setup = setup_seconds;
  r.seconds.relaxation = seconds_since(t0);
  return std::move(r);
}

PointSampler::PointSampler(const TriMesh& mesh, const std::vector<int32_t>& nearest_atom)
    : impl_(std::make_unique<Impl>()) {
  const auto t0 = Clock::now();
  if (!nearest_atom.empty() && nearest_atom.size() != mesh.n_vertices())
    throw std::invalid_argument("nearest_atom has " + std::to_string(nearest_atom.size()) +
                                " entries for a mesh of " + std::to_string(mesh.n_vertices()) +
                                " vertices");
  impl_->graph = detail::build_face_graph(mesh);
  impl_->nearest_atom = nearest_atom;
  impl_->scene = std::make_unique<EmbreeScene>(impl_->graph);
  impl_->setup_seconds = seconds_since(t0);
}

PointSampler::~PointSampler() = default;
PointSampler::PointSampler(PointSampler&&) noexcept = default;
PointSampler& PointSampler::operator=(PointSampler&&) noexcept = default;

double PointSampler::area() const { return impl_->graph.area; }

double PointSampler::Impl::spacing_of(const PointOptions& o) {
  validate(o);
  if (o.point_density > 0.0) return std::sqrt(2.0 / (std::sqrt(3.0) * o.point_density));
  return o.spacing;
}

// relax() ignores spacing and point density: only the relaxation's own options count.
void PointSampler::Impl::check_relaxation(const PointOptions& o) {
  PointOptions relaxation = o;
  relaxation.spacing = PointOptions{}.spacing;
  relaxation.point_density = 0.0;
  validate(relaxation);
}

int PointSampler::point_count(const PointOptions& o) const {
  const double d = Impl::spacing_of(o);
  const double rho = o.point_density > 0.0 ? o.point_density : 2.0 / (std::sqrt(3.0) * d * d);
  const std::string how = o.point_density > 0.0 ? "point density " + fmt(rho) + " per Å²"
                                                : "spacing " + fmt(d) + " Å";
  const double a = impl_->graph.area, n = std::round(a * rho);
  if (n < 1.0)
    throw std::invalid_argument("a surface of " + fmt(a) + " Å² gets no point at " + how +
                                " (N = round(area * density) = 0); use a smaller spacing");
  if (n > impl_->graph.n_faces)
    throw std::invalid_argument(fmt(n) + " points at " + how + " exceed the " +
                                std::to_string(impl_->graph.n_faces) +
                                " triangles of the mesh; use a larger spacing or a finer mesh");
  return static_cast<int>(n);
}

SurfacePoints PointSampler::sample(const PointOptions& options) const {
  const int n = point_count(options);
  Impl::check_relaxation(options);
  const FaceGraph& g = impl_->graph;
  SurfacePoints r;
  std::vector<SurfaceHit> points;
  std::vector<int32_t> patch;
  auto t0 = Clock::now();
  if (options.init == PointInit::metis) {
    detail::FacePartition partition = detail::partition_faces(g, n, options.seed);
    patch = std::move(partition.part);
    r.seconds.partition = seconds_since(t0);
    t0 = Clock::now();
    CellSums sums;
    impl_->place(patch, n, &sums, &points);
    r.seconds.projection = seconds_since(t0);
  } else {
    const std::vector<int32_t> faces = farthest_faces(g, n, Impl::spacing_of(options));
    points.resize(n);
    for (int k = 0; k < n; ++k)
      points[k] = {faces[k], g.face_centre[faces[k]], Eigen::Vector3d::Constant(1.0 / 3.0), 0.0};
    r.seconds.partition = seconds_since(t0);
    // patch: the first relaxation step's cells, the start points' own.
  }
  return impl_->relax_from(std::move(points), std::move(patch), options, Impl::spacing_of(options),
                           std::move(r));
}

SurfacePoints PointSampler::relax(const std::vector<Eigen::Vector3d>& start,
                                  const PointOptions& options) const {
  Impl::check_relaxation(options);
  if (start.empty()) throw std::invalid_argument("no start points to relax");
  if (start.size() > static_cast<size_t>(impl_->graph.n_faces))
    throw std::invalid_argument("more start points than mesh triangles");
  SurfacePoints r;
  const auto t0 = Clock::now();
  std::vector<SurfaceHit> points(start.size());
  for (size_t i = 0; i < start.size(); ++i) {
    if (!start[i].allFinite()) throw std::invalid_argument("a start point is not finite");
    points[i] = impl_->scene->closest_point(start[i]);
  }
  r.seconds.projection = seconds_since(t0);
  // The tolerance refers to the spacing these points have on this area.
  const double spacing = std::sqrt(2.0 * impl_->graph.area / (std::sqrt(3.0) * start.size()));
  return impl_->relax_from(std::move(points), {}, options, spacing, std::move(r));
}

SurfacePoints uniform_points(const TriMesh& mesh, const std::vector<int32_t>& nearest_atom,
                             const PointOptions& options) {
  return PointSampler(mesh, nearest_atom).sample(options);
}

NnDistanceStats nn_distance_stats(const std::vector<Eigen::Vector3d>& points) {
  NnDistanceStats s;
  const size_t n = points.size();
  if (n < 2) return s;
  // Sweep along x: a neighbour farther in x than the best so far cannot be nearer.
  std::vector<int32_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int32_t a, int32_t b) {
    return points[a][0] < points[b][0] || (points[a][0] == points[b][0] && a < b);
  });
  double sum = 0.0, sum2 = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& p = points[order[i]];
    double best = std::numeric_limits<double>::infinity();
    for (size_t j = i + 1; j < n; ++j) {
      const double dx = points[order[j]][0] - p[0];
      if (dx * dx >= best) break;
      best = std::min(best, (points[order[j]] - p).squaredNorm());
    }
    for (size_t j = i; j-- > 0;) {
      const double dx = p[0] - points[order[j]][0];
      if (dx * dx >= best) break;
      best = std::min(best, (points[order[j]] - p).squaredNorm());
    }
    const double d = std::sqrt(best);
    sum += d;
    sum2 += d * d;
  }
  s.mean = sum / static_cast<double>(n);
  const double var = std::max(0.0, sum2 / static_cast<double>(n) - s.mean * s.mean);
  s.cv = s.mean > 0.0 ? std::sqrt(var) / s.mean : 0.0;
  return s;
}

std::vector<int32_t> farthest_point_sample(const TriMesh& mesh, int n, bool geodesic) {
  const int nv = static_cast<int>(mesh.n_vertices());
  if (n < 1 || n > nv)
    throw std::invalid_argument("farthest-point sample of " + std::to_string(n) +
                                " points from a mesh of " + std::to_string(nv) + " vertices");
  std::vector<Eigen::Vector3d> x(nv);
  for (auto v : mesh.vertices()) {
    x[v.idx()] = to_eigen(mesh.point(v));
    if (!x[v.idx()].allFinite())
      throw std::invalid_argument("the surface mesh has a vertex with non-finite coordinates");
  }
  // Start: the vertex farthest from the area centroid, so that the sample does not
  // depend on the vertex numbering.
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  double area = 0.0;
  for (auto f : mesh.faces()) {
    auto it = mesh.cfv_iter(f);
    const Eigen::Vector3d a = x[it->idx()], b = x[(++it)->idx()], c = x[(++it)->idx()];
    const double w = 0.5 * (b - a).cross(c - a).norm();
    centroid += w * (a + b + c) / 3.0;
    area += w;
  }
  if (area > 0.0) centroid /= area;

  std::vector<int32_t> offset(nv + 1, 0), nbr;
  std::vector<double> len;
  if (geodesic) {
    nbr.reserve(6 * static_cast<size_t>(nv));
    for (auto v : mesh.vertices()) {
      for (auto u : mesh.vv_range(v)) {
        nbr.push_back(u.idx());
        len.push_back((x[u.idx()] - x[v.idx()]).norm());
      }
      offset[v.idx() + 1] = static_cast<int32_t>(nbr.size());
    }
  }
  std::vector<double> dist(nv);
  for (int v = 0; v < nv; ++v) dist[v] = (x[v] - centroid).squaredNorm();
  std::vector<int32_t> sample;
  sample.reserve(n);
  using Entry = std::pair<double, int32_t>;
  std::vector<Entry> heap;
  const auto greater = std::greater<Entry>();
  for (int k = 0; k < n; ++k) {
    const int32_t s =
        static_cast<int32_t>(std::max_element(dist.begin(), dist.end()) - dist.begin());
    sample.push_back(s);
    if (k == 0) std::fill(dist.begin(), dist.end(), std::numeric_limits<double>::infinity());
    if (!geodesic) {
      for (int v = 0; v < nv; ++v) dist[v] = std::min(dist[v], (x[v] - x[s]).norm());
      continue;
    }
    // Dijkstra from s, pruned where an earlier sample is already nearer.
    dist[s] = 0.0;
    heap.assign(1, {0.0, s});
    while (!heap.empty()) {
      std::pop_heap(heap.begin(), heap.end(), greater);
      const auto [d, v] = heap.back();
      heap.pop_back();
      if (d > dist[v]) continue;
      for (int32_t i = offset[v]; i < offset[v + 1]; ++i) {
        const double nd = d + len[i];
        if (nd < dist[nbr[i]]) {
          dist[nbr[i]] = nd;
          heap.emplace_back(nd, nbr[i]);
          std::push_heap(heap.begin(), heap.end(), greater);
        }
      }
    }
  }
  return sample;
}

}  // namespace surfalign
