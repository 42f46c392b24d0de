// Stage 1, surface: a closed, oriented 2-manifold triangle mesh of the exact SES.
// Implicit route: the exact SES distance (ses.hpp) on a grid in the molecule's
// principal-axes frame, marching tetrahedra (Freudenthal cells, always a closed
// manifold), isotropic remeshing to the target density whose smoothing projects every
// vertex onto the exact surface, Delaunay flips, and a last step that removes the
// chord bias of an interpolating mesh. Interior cavities are counted and removed.
#pragma once

#include "surfalign/mesh.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

namespace surfalign {

struct SurfaceOptions {
  double probe_radius = 1.4;     // Å, water
  double vertex_density = 20.0;  // vertices per Å², as in Baum & Hege 2006
  int remesh_iterations = 2;     // isotropic remeshing passes (p01/p05 min angle ~32°/37°)
  bool unbias = true;            // zero-mean deviation placement (|offset| <= max_offset)
  double max_offset = 0.008;     // Å
  int threads = 0;               // 0: one per core, at most SesDistance::kCacheSlots;
                                 // the mesh does not depend on it
};

struct SurfaceMesh {
  TriMesh mesh;                    // outer surface(s), outward normals set per vertex
  std::vector<int32_t> nearest_atom;  // per vertex: atom whose vdW sphere is nearest
  double area = 0.0;               // of this mesh, Å²
  double volume = 0.0;             // enclosed by this mesh, Å³
  int components = 0;              // outer components kept
  int cavities = 0;                // interior cavities found and removed
  double cavity_volume = 0.0;      // their total volume, Å³
  bool closed_manifold = false;
  double grid_spacing = 0.0;       // Å, of the polygonisation grid
  // Max |SES signed distance| over the vertices, Å: measured where the remesher left a
  // vertex unplaced, elsewhere its unbiasing offset from the surface point it had (the
  // distance is 1-Lipschitz, so the offset bounds it).
  double max_abs_distance = 0.0;
  std::vector<double> min_angles;  // per triangle, degrees
  // Wall seconds per step: grid, polygonise, remesh, finish.
  double seconds_grid = 0, seconds_polygonise = 0, seconds_remesh = 0, seconds_finish = 0;
};

// The atoms' indices sorted by their coordinates (x, then y, z, then radius; equal
// atoms in the order given): one order for the same atoms however they are listed.
// The coordinates must be finite (validate_atoms first).
// ses_mesh and prepare() build from the atoms in this order, so their sums and lists,
// and so the mesh and its points, are the same to the bit for any order of the input.
std::vector<int32_t> canonical_atom_order(const std::vector<Eigen::Vector3d>& centres,
                                          const std::vector<double>& radii);

// input_index (empty, or one per atom): each atom's index in the caller's input, when
// the centres are some of its atoms or in another order (prepare()'s surface atoms):
// what an atom refused is named by, and the order the frame's fallbacks for symmetric
// molecules walk the atoms in (molecule_frame in surface.cpp), which must be the input's
// and not the canonical one for the mesh to move with the molecule.
// Throws std::invalid_argument for bad input (empty, non-finite, radii <= 0, options, an
// atom on the surface too small for the mesh: named by its 1-based input index).
SurfaceMesh ses_mesh(const std::vector<Eigen::Vector3d>& centres,
                     const std::vector<double>& radii, const SurfaceOptions& options = {},
                     const std::vector<int32_t>& input_index = {});

}  // namespace surfalign
