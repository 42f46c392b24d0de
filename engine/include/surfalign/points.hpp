// Stage 2, points: N = round(A * rho) points spread uniformly over a surface mesh
// (Baum & Hege 2006, §2.1). METIS cuts the mesh's edge-dual graph into N patches; each
// patch's area-weighted barycentre is projected onto the mesh along its normal
// (Embree rays); Lloyd relaxation with approximate geodesic Voronoi cells
// (multi-source Dijkstra on the extended dual graph) then evens the spacing.
// Unlike the paper, the Dijkstra starts at the points rather than at their triangles,
// and steps may be over-relaxed; both are measured choices (see PointOptions).
#pragma once

#include "surfalign/mesh.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <memory>
#include <vector>

namespace surfalign {

// How the points start before relaxation.
enum class PointInit {
  metis,           // the paper: METIS patches of the dual graph, barycentres projected onto the mesh
  // Euclidean farthest-point sample of the face barycentres: a small fraction of
  // METIS's time, after relaxation slightly less even on some molecules (figures in
  // the README's benchmark section). Points are not shared out per mesh component as
  // with METIS.
  farthest_point,
};

struct PointOptions {
  double spacing = 2.0;          // Å; hexagonal packing: rho = 2 / (sqrt(3) d^2)
  double point_density = 0.0;    // points per Å²; overrides spacing when > 0
  int max_iterations = 50;       // Lloyd relaxation steps; 0 keeps the initial points
  // Converged when a step moves no point to another triangle (the paper's test) or when
  // the RMS distance from the points to their cell barycentres is below tolerance * d
  // (d the spacing, or the spacing that point_density implies).
  double tolerance = 0.01;
  // Each step moves a point by omega * (cell barycentre - point), then back onto the
  // mesh; 1 is plain Lloyd (the paper); 1.7 reaches a lower spacing CV in fewer steps.
  double over_relaxation = 1.7;
  PointInit init = PointInit::metis;
  int seed = 1;                  // METIS seed: the same mesh gives the same points
};

// Wall time of each step, seconds (setup = dual graphs and the Embree scene;
// partition = METIS and its repair, or the farthest-point sample).
struct PointTimings {
  double setup = 0.0;
  double partition = 0.0;
  double projection = 0.0;
  double relaxation = 0.0;
};

struct SurfacePoints {
  std::vector<Eigen::Vector3d> positions;  // on the mesh
  std::vector<Eigen::Vector3d> normals;    // unit, vertex normals interpolated on the triangle
  std::vector<double> cell_area;         // Å², of each point's Voronoi cell
  std::vector<int32_t> triangle;         // mesh face each point lies on
  std::vector<int32_t> nearest_atom;     // of the triangle's vertex nearest the point; -1 if unknown
  std::vector<int32_t> patch;            // per mesh face: initial patch (METIS, or the start cells)
  // Per mesh face: the Voronoi cell of the last step, whose barycentres the points are
  // (after max_iterations = 0: the cells of the initial points); -1 where unreached.
  std::vector<int32_t> cell;
  int iterations = 0;                    // relaxation steps done
  bool converged = false;                // stopped by the test in PointOptions::tolerance
  double last_step_rms = 0.0;            // Å, RMS point-to-barycentre distance of the last step
  double area = 0.0;                     // of the mesh, Å²
  // Euclidean nearest-neighbour distance between the points, before (initial) and
  // after relaxation: mean (Å) and coefficient of variation (std / mean).
  double nn_distance_mean_initial = 0.0;
  double nn_distance_cv_initial = 0.0;
  double nn_distance_mean = 0.0;
  double nn_distance_cv = 0.0;
  PointTimings seconds;
};

// Builds the dual graphs and the ray-casting scene of one mesh once, for repeated
// sampling (several densities) or relaxation from given points. It copies what it needs,
// so the mesh may go away afterwards. Throws std::invalid_argument for an empty mesh,
// non-finite coordinates or a nearest_atom that is neither empty nor one per vertex.
class PointSampler {
 public:
  PointSampler(const TriMesh& mesh, const std::vector<int32_t>& nearest_atom);
  ~PointSampler();
  PointSampler(PointSampler&&) noexcept;
  PointSampler& operator=(PointSampler&&) noexcept;

  double area() const;
  // N = round(A * rho); throws std::invalid_argument for bad options or an N that is
  // < 1 or larger than the number of triangles.
  int point_count(const PointOptions& options) const;
  // The full pipeline: initial points (METIS patches' projected barycentres), relaxation.
  SurfacePoints sample(const PointOptions& options = {}) const;
  // Relaxation only, from the given positions (each snapped to the nearest point of the
  // mesh); spacing, point_density and seed are ignored; patch holds the initial cells.
  SurfacePoints relax(const std::vector<Eigen::Vector3d>& start,
                      const PointOptions& options = {}) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One-shot form of PointSampler(mesh, nearest_atom).sample(options).
SurfacePoints uniform_points(const TriMesh& mesh, const std::vector<int32_t>& nearest_atom,
                             const PointOptions& options = {});

struct NnDistanceStats {
  double mean = 0.0;  // Å
  double cv = 0.0;    // std / mean (population std); 0 for fewer than two points
};
// Euclidean nearest-neighbour distance of each point to the others, summarised.
NnDistanceStats nn_distance_stats(const std::vector<Eigen::Vector3d>& points);

// Farthest-point sampling of the mesh vertices, the baseline uniform sampling: starts at
// the vertex farthest from the area centroid, then repeatedly takes the vertex farthest
// from those taken. geodesic: distances are shortest paths along mesh edges (Dijkstra),
// otherwise Euclidean. Returns n vertex indices; throws std::invalid_argument unless
// 1 <= n <= number of vertices.
std::vector<int32_t> farthest_point_sample(const TriMesh& mesh, int n, bool geodesic = true);

}  // namespace surfalign
