// Stage 2, points: N = round(A * rho) points spread uniformly over a surface mesh
// (Baum & Hege 2006, §2.1). METIS PartMeshDual cuts the mesh into N patches; each
// patch's area-weighted barycentre is projected onto the mesh along its normal
// (Embree rays); Lloyd relaxation with approximate geodesic Voronoi cells
// (multi-source Dijkstra on the extended dual graph) then evens the spacing.
#pragma once

#include "surfalign/mesh.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <vector>

namespace surfalign {

struct PointOptions {
  double spacing = 2.0;         // Å; hexagonal packing: rho = 2 / (sqrt(3) d^2)
  double point_density = 0.0;   // points per Å²; overrides spacing when > 0
  int max_iterations = 50;      // Lloyd relaxation steps
  int seed = 1;                 // METIS seed: the same mesh gives the same points
};

struct SurfacePoints {
  std::vector<Eigen::Vector3d> positions;
  std::vector<Eigen::Vector3d> normals;
  std::vector<double> cell_area;         // Å², of each point's Voronoi cell
  std::vector<int32_t> triangle;         // mesh face each point lies on
  std::vector<int32_t> nearest_atom;     // from the mesh's per-vertex nearest atom
  std::vector<int32_t> patch;            // per mesh face: the initial METIS patch
  std::vector<int32_t> cell;             // per mesh face: the final Voronoi cell
  int iterations = 0;
  bool converged = false;
};

SurfacePoints uniform_points(const TriMesh& mesh, const std::vector<int32_t>& nearest_atom,
                             const PointOptions& options = {});

}  // namespace surfalign
