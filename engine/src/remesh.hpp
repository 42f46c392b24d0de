// Isotropic remeshing (Botsch & Kobbelt 2004) onto an exact surface: split long
// edges, collapse short ones, flip towards valence 6, tangential smoothing, each
// moved vertex re-projected onto the surface by its closest-point function; at the
// end Delaunay flips. The first pass splits at edge midpoints and smooths without
// projecting (on a polygoniser's mesh most of its vertices are collapsed again; the
// second pass projects the rest).
// Moves that would fold a triangle against the surface normal are refused. It works on a
// corner table (Rossignac's: per corner its vertex and the opposite corner), three
// flat arrays that the local operations rewrite in place; OpenMesh's general half-edge
// operations cost as much as all the projections.
#pragma once

#include "surfalign/mesh.hpp"

#include <Eigen/Core>

#include <array>
#include <functional>
#include <vector>

namespace surfalign::detail {

// A closed, oriented triangle mesh as a corner table. Corner c = 3 f + k is corner k
// of face f (counter-clockwise seen from outside); the edge opposite c joins
// V[next(c)] and V[prev(c)], and O[c] is the corner facing c across it.
struct LeanMesh {
  std::vector<Eigen::Vector3d> p, n;  // per vertex: position, surface normal
  std::vector<char> placed;           // per vertex: p is a projection onto the surface
  std::vector<int> vc;                // per vertex: a corner at it (-1: removed)
  std::vector<int> V, O;              // per corner
  std::vector<char> dead;             // per face: removed

  static int next(int c) { return c % 3 == 2 ? c - 2 : c + 1; }
  static int prev(int c) { return c % 3 == 0 ? c + 2 : c - 1; }
  // The next corner around the vertex of c.
  int swing(int c) const { return next(O[next(c)]); }
  int n_corners() const { return static_cast<int>(V.size()); }
  int n_vertices() const { return static_cast<int>(p.size()); }
};

// The corner table of triangles (counter-clockwise); false unless they form a closed
// oriented 2-manifold (every directed edge once with its twin, one fan per vertex).
// Vertices with a zero normal count as not placed on the surface.
bool build_lean_mesh(std::vector<Eigen::Vector3d> points, std::vector<Eigen::Vector3d> normals,
                     const std::vector<std::array<int, 3>>& triangles, LeanMesh* out,
                     int threads = 1);
// The mean of the unit normals of the faces at vertex v.
Eigen::Vector3d mesh_normal(const LeanMesh& mesh, int v);
// Drops removed faces and vertices, keeping the order of the rest.
void compact(LeanMesh& mesh);
// Euler characteristic V - E + F of each connected component (of a compact mesh).
std::vector<int> euler_characteristics(const LeanMesh& mesh);
// The OpenMesh form, vertex normals from n (of a compact mesh), into an empty `out`.
void to_trimesh(const LeanMesh& mesh, TriMesh* out);

// Closest point on the surface and the outward normal there; false where undefined.
// Calls with different slots (0 .. threads - 1) may run at once.
using Projector = std::function<bool(const Eigen::Vector3d& x, Eigen::Vector3d* on_surface,
                                     Eigen::Vector3d* normal, int slot)>;

// Space cut into slabs along z with about as many points each, one per thread: work at
// a point goes to the thread of its slab, so each thread's query cache covers its own
// part of the surface and no cell is set up twice.
struct Slabs {
  std::vector<double> cuts;  // ascending; slab t is [cuts[t - 1], cuts[t])
  int count() const { return static_cast<int>(cuts.size()) + 1; }
  int of(double z) const;
  static Slabs balanced(const std::vector<Eigen::Vector3d>& points, int threads);
};

// Runs body(i, slot) for every i in [0, n), slot = slabs.of(z(i)) taken before any body
// runs, slot t on thread t (the caller runs slot 0).
void parallel_for(size_t n, const Slabs& slabs, const std::function<double(size_t)>& z,
                  const std::function<void(size_t, int)>& body);

// Runs body(i) for every i in [0, n), in `threads` contiguous ranges, one per thread
// (the caller runs the first); for work that makes no queries.
void parallel_ranges(size_t n, int threads, const std::function<void(size_t)>& body);

struct RemeshOptions {
  double target_edge = 0.24;  // Å
  int iterations = 4;
  Slabs slabs;  // for the projections; the result does not depend on them
};

// Normals n of `mesh` must hold the surface normals on entry (mesh normals where a
// vertex is not placed); they are kept up to date. The result is compact.
void isotropic_remesh(LeanMesh& mesh, const Projector& project, const RemeshOptions& options);

}  // namespace surfalign::detail
