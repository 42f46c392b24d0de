// Preparation, stages 1-3 in one call: from atoms with their per-atom chemistry to the
// surface a molecule is aligned by (the SES mesh, uniform points on it projected onto the
// exact SES, and per point what the nearest atoms say), as a SurfaceDescriptor the
// Aligner takes as it is. Both front ends (the Python package after RDKit's perception,
// surfalign-engine after reading PQR/XYZR) call this, so they prepare alike.
#pragma once

#include "surfalign/alignment.hpp"
#include "surfalign/mesh.hpp"
#include "surfalign/points.hpp"
#include "surfalign/surface.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

namespace surfalign {

// One molecule's atoms, hydrogens included, as the chemistry perception left them.
struct MoleculeAtoms {
  std::vector<Eigen::Vector3d> xyz;   // Å
  std::vector<double> radii;          // van der Waals, Å
  std::vector<std::string> elements;  // "C", "Cl", ...; "X" unknown. Empty: all "X"
  std::vector<int32_t> atom_class;    // PointClass bits per atom; empty: none (match any)
  std::vector<double> charges;        // partial charges, e; empty: all 0
  std::vector<double> logp;           // Crippen logP contributions; empty: all 0
};

// Every option of the preparation, with its default. The surface and point defaults are
// those of SurfaceOptions and PointOptions (documented there), not repeated here, except
// three the preparation sets for itself, because it needs the points, not the mesh:
// - vertex_density: a coarser mesh than the surface stage's (whose default is for the
//   accuracy of area and volume). The points are projected onto the exact SES, so the
//   mesh only has to carry the Voronoi cells of points 2 Å apart (some 70 triangles per
//   cell at 10 per Å²) and the shape index's fit (some 70 vertices within 1.5 Å); the
//   mesh costs about its vertex count.
// - init: the farthest-point start, a small fraction of METIS's time (METIS took most
//   of the points stage and, its random generator being process-wide, could only run
//   one molecule at a time); with the tighter tolerance its points end as even.
// - tolerance: tighter than the points stage's, since a farthest-point start is further
//   from the centroids than METIS's patches and the relaxation steps are cheap.
// docs/method.md ("Preparation's choices") and the README's benchmarks give the
// measurements behind these choices.
struct PrepareOptions {
  // surface (SurfaceOptions)
  double probe_radius = SurfaceOptions{}.probe_radius;
  double vertex_density = 10.0;       // SES mesh vertices per Å² (the surface stage: 20)
  int remesh_iterations = SurfaceOptions{}.remesh_iterations;
  bool unbias = SurfaceOptions{}.unbias;
  // false: the SES (mesh, points, the aligner's exact surface) is built from the heavy
  // atoms only, as ROCS and rdShapeAlign build their shapes: hydrogen positions are not
  // observed in crystal structures, a conformer generator places the rotatable ones (OH,
  // NH3+, CH3) by rule, and a heavy-atom surface is cheaper. Each H bonded to a heavy
  // atom (bonded_heavy_atoms, properties.hpp) gives that atom its partial charge and
  // logP contribution; an H bonded to none (H2, a stray H) stays in the surface, so no
  // charge is lost. Every per-atom index of the result still refers to the input atoms.
  bool surface_hydrogens = true;
  // points (PointOptions)
  double spacing = PointOptions{}.spacing;
  double point_density = PointOptions{}.point_density;
  int relaxation_iterations = PointOptions{}.max_iterations;  // PointOptions::max_iterations
  double tolerance = 0.003;           // PointOptions::tolerance (the points stage: 0.01)
  double over_relaxation = PointOptions{}.over_relaxation;
  std::string init = "farthest_point";  // "metis" (the paper, the points stage's) or
                                        // "farthest_point" (PointInit)
  int seed = PointOptions{}.seed;
  // properties: the shape index's fitting radius (Å; a few mesh edges, well below an
  // atom's radius, so caps, seams and cups stay apart) and the starts' atom typing.
  double curvature_radius = 1.5;
  std::string atom_typing = "pharmacophore";  // one of atom_typings()
  // Not part of the result (nor of its fingerprint):
  int threads = 0;                    // molecules prepared at once; 0: one per core
  bool keep_surface = true;           // false: PreparedSurface::mesh is left empty
};

// The options by name, for the bindings and both command lines, so a default exists
// once: exactly one member pointer is set. `fingerprinted` options shape the result.
struct PrepareOptionField {
  const char* name;
  double PrepareOptions::*real;
  int PrepareOptions::*integer;
  bool PrepareOptions::*boolean;
  std::string PrepareOptions::*text;
  bool fingerprinted;
  const char* help;                   // one line, with the unit
};
const std::vector<PrepareOptionField>& prepare_option_fields();

// Throws std::invalid_argument naming the first bad option.
void validate(const PrepareOptions& options);
// The options that shape a prepared surface and the engine version, as one line
// ("surfalign 0.1.0; probe_radius=1.4; ..."): SurfaceDescriptor::fingerprint.
std::string fingerprint(const PrepareOptions& options);
SurfaceOptions surface_options(const PrepareOptions& options);
PointOptions point_options(const PrepareOptions& options);

struct PrepareTimings {  // seconds per stage
  double surface = 0.0;
  double points = 0.0;
  double properties = 0.0;
};

struct PreparedSurface {
  // What the Aligner compares: points (on the exact SES where the projection is unique,
  // else on the mesh), normals, classes, potential, lipophilicity, shape index, the
  // heavy atoms and their types, the SES atoms and radii (all atoms, or with
  // surface_hydrogens = false the heavy ones and unbonded H), probe, point areas and the
  // fingerprint. Every atom index below (nearest atoms, heavy and surface atoms) is an
  // index into the input atoms.
  SurfaceDescriptor descriptor;
  std::vector<int32_t> nearest_atom;  // per point: atom whose vdW sphere is nearest
  std::vector<int32_t> triangle;      // per point: mesh face it was placed on
  std::vector<int32_t> heavy_atoms;   // per descriptor.atom_xyz: its index in the atoms
  std::vector<int32_t> surface_atoms; // per descriptor.ses_atoms: its index in the atoms
  std::vector<int32_t> atom_class;    // per atom, the classes used (after defaults)
  // The mesh (empty with keep_surface = false) and its figures.
  MeshArrays mesh;
  std::vector<int32_t> mesh_nearest_atom;  // per vertex
  std::vector<double> min_angles;          // per triangle, degrees
  double area = 0.0, volume = 0.0, cavity_volume = 0.0, grid_spacing = 0.0;
  double max_abs_distance = 0.0;
  int components = 0, cavities = 0;
  bool closed_manifold = false;
  // The points' figures (SurfacePoints).
  int iterations = 0;
  bool converged = false;
  double nn_distance_mean = 0.0, nn_distance_cv = 0.0, nn_distance_cv_initial = 0.0;
  PrepareTimings seconds;      // wall
  // CPU of the thread that ran prepare(); with threads = 1 (as prepare_many gives each
  // molecule when it runs several at once) that is all of it, else the mesh's helper
  // threads are not counted.
  PrepareTimings cpu_seconds;
};

// The atoms a molecule's SES is built from, as indices into its atoms, in input order:
// every atom, or with surface_hydrogens = false every atom but the H bonded to a heavy
// atom (bonded_heavy_atoms). prepare() builds its surface from these atoms (taken in
// canonical_atom_order, as ses_mesh takes any); the Python surface stage asks the same,
// so a heavy-atom mesh of `surfalign points` is prepare()'s.
// elements: one per atom, or empty (all "X": no H); another length is std::invalid_argument.
std::vector<int32_t> surface_atom_indices(const std::vector<std::string>& elements,
                                          const std::vector<Eigen::Vector3d>& xyz,
                                          bool surface_hydrogens);

// Mesh, points and properties of one molecule. Throws std::invalid_argument for bad
// atoms (empty, non-finite, radii <= 0, arrays of the wrong length, unknown element
// arrays) or options, std::runtime_error when a stage fails (METIS, Embree).
PreparedSurface prepare(const MoleculeAtoms& atoms, const PrepareOptions& options = {});

// Many molecules, options.threads at once (one molecule per thread, each with its own
// SES distance and its caches); the results do not depend on the thread count. A
// molecule that fails leaves its error in `error` and the others go on.
struct PrepareResult {
  PreparedSurface surface;
  std::string error;                  // empty: prepared
  bool invalid_input = false;         // the error is bad input (std::invalid_argument)
};
std::vector<PrepareResult> prepare_many(const std::vector<MoleculeAtoms>& molecules,
                                        const PrepareOptions& options = {});

// Molecules handed to prepare_many at once by a front end on `threads` (thread_count):
// 4 per thread, so that a thread that finishes early takes the next molecule while the
// slowest one runs, and few enough that only a batch's surfaces are held at once.
size_t prepare_batch(int threads);

}  // namespace surfalign
