// Isotropic remeshing (Botsch & Kobbelt 2004) onto an exact surface: split long
// edges, collapse short ones, flip towards valence 6, tangential smoothing, each
// moved vertex re-projected onto the surface by its closest-point function. Moves
// that would fold a triangle against the surface normal are refused.
#pragma once

#include "surfalign/mesh.hpp"

#include <Eigen/Core>

#include <functional>

namespace surfalign::detail {

// Closest point on the surface and the outward normal there; false where undefined.
// Calls with different slots (0 .. threads - 1) may run at once.
using Projector = std::function<bool(const Eigen::Vector3d& x, Eigen::Vector3d* on_surface,
                                     Eigen::Vector3d* normal, int slot)>;

struct RemeshOptions {
  double target_edge = 0.24;  // Å
  int iterations = 4;
  int threads = 1;  // for the projections; the result does not depend on it
};

// Runs body(begin, end, slot) over [0, n) cut into `threads` contiguous ranges, range
// t on its own thread with slot t (the caller runs range 0).
void parallel_for(size_t n, int threads, const std::function<void(size_t, size_t, int)>& body);

// Vertex normals of `mesh` must hold the surface normals on entry; they are kept up
// to date.
void isotropic_remesh(TriMesh& mesh, const Projector& project, const RemeshOptions& options);

}  // namespace surfalign::detail
