// The engine's boundary: every range an input must lie in, checked once, before any
// work or allocation, with a message a chemist can act on (what is wrong, the value,
// the range). The stages (ses_mesh, uniform_points, SesDistance) call these, and so
// may any caller that wants to refuse an input early; each throws std::invalid_argument.
#pragma once

#include "surfalign/points.hpp"
#include "surfalign/surface.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

namespace surfalign {

// The ranges, in Å unless said otherwise. Coordinates: PDB columns hold ±9999.999 Å;
// beyond ±1e5 Å the single-precision PLY output loses a hundredth of an Ångström.
inline constexpr double kMaxCoordinate = 1e5;
// Van der Waals radii are 1-3.5 Å (Bondi 1964, Mantina 2009); force fields put smaller
// ones on hydrogens inside their heavy atom, which is why there is no fixed lower bound
// above 0: an *exposed* atom must still be resolvable by the mesh (ses_mesh checks it).
inline constexpr double kMaxAtomRadius = 10.0;
// Water is 1.4 Å. The lower bound of the probe, like that of an exposed atom, is the
// mesh edge (mesh_edge_length): a concave or toroidal patch of radius r_p narrower than
// one triangle cannot be followed by the mesh.
inline constexpr double kMaxProbeRadius = 10.0;
inline constexpr double kMaxVertexDensity = 2000.0;  // per Å² (edge 0.026 Å)
inline constexpr size_t kMaxAtoms = 200000;
// The records both front ends read (a file's molecules, before any work on them):
// atoms closer than kMinAtomDistance are taken to be one atom given twice (a record
// repeated, two alternate locations kept), and more than a max_atoms option, by default
// kDefaultMaxAtoms (hydrogens included), are refused unless the caller raises it:
// surfalign is made for drug-sized molecules, and a protein given by mistake would take
// seconds per surface and align meaninglessly.
inline constexpr double kMinAtomDistance = 0.1;
inline constexpr size_t kDefaultMaxAtoms = 1000;
// SAS spheres that overlap, counted over all atoms (each pair twice). A drug has some
// 20 per atom; atoms repeated on top of each other make it n^2, and the neighbour
// lists and burial tests grow with it.
inline constexpr double kMaxOverlaps = 4e6;
// Points of the surface grid: 8 bytes each for the distance, more for the polygoniser.
inline constexpr double kMaxGridPoints = 1e8;
// A `threads` option above this is a slip, not a machine: the threads beyond the cores
// only wait, and the Python side gives RDKit's embedding the same number, which then
// fails every molecule ("Resource temporarily unavailable").
inline constexpr int kMaxThreads = 1024;

// The remesher's target edge length at a vertex density (vertices per Å²); the grid
// and the lower bounds of radii and probe follow from it.
double mesh_edge_length(double vertex_density);

// Atom centres and radii (one per atom), and the probe radius. `what` names the input
// in the message ("caffeine.pqr: atom 3 has ..."); empty for none.
void validate_atoms(const std::vector<Eigen::Vector3d>& centres, const std::vector<double>& radii,
                    double probe_radius, const std::string& what = "");

// The first pair of atoms (i < j: the least i, then the least j) closer than
// kMinAtomDistance, and the message that refuses the record for it ("atoms 3 (C) and 7
// (C) are on top of each other (0.000 Å apart, less than 0.1 Å)"); none when no pair is.
// elements: per atom, naming it in the message ("X", or none given: the number alone).
// Atoms with a coordinate that is not finite or beyond ±kMaxCoordinate are skipped
// (validate_atoms names them).
struct CoincidentAtoms {
  size_t first = 0, second = 0;
  double distance = 0.0;  // Å
  std::string message;
};
std::optional<CoincidentAtoms> coincident_atoms(const std::vector<Eigen::Vector3d>& xyz,
                                                const std::vector<std::string>& elements = {});

// What refuses a record's atoms before any work on them, the rule of both front ends
// in its order: the first atom with a coordinate that is not finite ("NaN or infinite
// coordinates (atom 3)"), then coincident_atoms (atom: the second of the pair); none
// when neither. A record's size (too_many_atoms) is judged after these.
struct AtomsProblem {
  size_t atom = 0;
  std::string message;
};
std::optional<AtomsProblem> atoms_problem(const std::vector<Eigen::Vector3d>& xyz,
                                          const std::vector<std::string>& elements = {});

// The message that refuses a record of n_atoms atoms (hydrogens included) when there are
// more than max_atoms, else "". limit and option: the front end's spelling of the option
// with this value and alone ("--max-atoms 1000" and "--max-atoms", "max_atoms=1000" and
// "max_atoms"), so that the advice names an option the caller has.
std::string too_many_atoms(size_t n_atoms, size_t max_atoms, const std::string& limit,
                           const std::string& option);

// The options alone (probe radius against the mesh it asks for, density, passes).
void validate(const SurfaceOptions& options);
void validate(const PointOptions& options);

// The surface grid over a molecule spanning `extent` (its box, Å) at grid spacing h,
// refused with its size before it is allocated.
void check_grid_size(const Eigen::Vector3d& extent, double h, double vertex_density);

// The threads a `threads` option means: itself when > 0, else one per core (at least 1);
// std::invalid_argument below 0 or above kMaxThreads. The one rule of every stage and
// front end that runs threads (the options' validation calls it too).
int thread_count(long long threads);
// The same, for work that splits into at most `work` parts: no more threads than parts
// (and at least one).
int thread_count(long long threads, size_t work);

// Short form of a number for messages (4 significant digits, "nan", "inf").
std::string format_number(double x);

}  // namespace surfalign
