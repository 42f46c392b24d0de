#include "surfalign/validate.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <thread>
#include <unordered_map>

namespace surfalign {

namespace {

// The remesher keeps edges in [0.8 L, 4/3 L], shorter than L on average; this factor
// makes the output carry the asked density (measured 19.8-20.4 per Å² on drugs at 20).
constexpr double kEdgeScale = 1.1;

[[noreturn]] void refuse(const std::string& what, const std::string& message) {
  throw std::invalid_argument(what.empty() ? message : what + ": " + message);
}

// The vertex density at which the mesh edge is `edge` (mesh_edge_length inverted).
double density_for_edge(double edge) {
  return 2.0 * kEdgeScale * kEdgeScale / (std::sqrt(3.0) * edge * edge);
}

std::string atom(size_t i) { return "atom " + std::to_string(i + 1); }

}  // namespace

std::string format_number(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", x);
  return buf;
}

double mesh_edge_length(double vertex_density) {
  // Regular triangles of edge L carry 2 / (sqrt(3) L^2) vertices per Å².
  return kEdgeScale * std::sqrt(2.0 / (std::sqrt(3.0) * vertex_density));
}

void validate_atoms(const std::vector<Eigen::Vector3d>& centres, const std::vector<double>& radii,
                    double probe_radius, const std::string& what) {
  if (centres.empty()) refuse(what, "the molecule has no atoms");
  if (centres.size() != radii.size())
    refuse(what, std::to_string(centres.size()) + " atom positions but " +
                     std::to_string(radii.size()) + " radii");
  if (centres.size() > kMaxAtoms)
    refuse(what, std::to_string(centres.size()) + " atoms, more than the " +
                     std::to_string(kMaxAtoms) + " the engine takes");
  if (!std::isfinite(probe_radius) || !(probe_radius > 0) || probe_radius > kMaxProbeRadius)
    refuse(what, "probe radius " + format_number(probe_radius) + " Å: it must be a number in (0, " +
                     format_number(kMaxProbeRadius) + "] Å (water: 1.4 Å)");
  const char* const axis = "xyz";
  for (size_t i = 0; i < centres.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      const double c = centres[i](k);
      if (!std::isfinite(c))
        refuse(what, atom(i) + " has a coordinate that is not a number (" + axis[k] + " = " +
                         format_number(c) + ")");
      if (std::abs(c) > kMaxCoordinate)
        refuse(what, atom(i) + " has " + axis[k] + " = " + format_number(c) +
                         " Å: coordinates must lie within ±" + format_number(kMaxCoordinate) + " Å");
    }
    const double r = radii[i];
    if (!std::isfinite(r))
      refuse(what, atom(i) + " has a radius that is not a number (" + format_number(r) + ")");
    if (!(r > 0) || r > kMaxAtomRadius)
      refuse(what, atom(i) + " has radius " + format_number(r) + " Å: atom radii must lie in (0, " +
                       format_number(kMaxAtomRadius) + "] Å (van der Waals radii are 1-3.5 Å)");
  }
}

std::optional<CoincidentAtoms> coincident_atoms(const std::vector<Eigen::Vector3d>& xyz,
                                                const std::vector<std::string>& elements) {
  // A hash of cells of edge kMinAtomDistance: two atoms that close lie in the same or
  // neighbouring cells, so each atom looks at its 27 cells, not at all n. The cells span
  // every coordinate validate_atoms takes (±kMaxCoordinate); atoms beyond it, which it
  // refuses, are left out here as the non-finite ones are (clamped into one plane of
  // cells, a pile of them would be compared pair by pair). Each cell lists its atoms by
  // index, so the first partner after i in a cell is that cell's least.
  constexpr long long kHalf = (1 << 20) - 2;  // ±104,857 Å of cells; with a neighbour, 21 bits a key
  static_assert(kHalf * kMinAtomDistance > kMaxCoordinate, "the cells span the coordinates taken");
  auto cell = [](double v) {
    return static_cast<long long>(std::floor(std::clamp(v / kMinAtomDistance, -double(kHalf), double(kHalf))));
  };
  auto key = [](long long x, long long y, long long z) {
    return ((z + kHalf + 1) << 42) | ((y + kHalf + 1) << 21) | (x + kHalf + 1);
  };
  auto taken = [](const Eigen::Vector3d& x) { return x.allFinite() && x.cwiseAbs().maxCoeff() <= kMaxCoordinate; };
  std::unordered_map<long long, std::vector<size_t>> cells;
  for (size_t i = 0; i < xyz.size(); ++i)
    if (taken(xyz[i])) cells[key(cell(xyz[i].x()), cell(xyz[i].y()), cell(xyz[i].z()))].push_back(i);
  constexpr double d2_min = kMinAtomDistance * kMinAtomDistance;
  std::optional<CoincidentAtoms> found;
  for (size_t i = 0; i < xyz.size() && !found; ++i) {
    if (!taken(xyz[i])) continue;
    const long long cx = cell(xyz[i].x()), cy = cell(xyz[i].y()), cz = cell(xyz[i].z());
    size_t best = xyz.size();
    double best_d2 = 0.0;
    for (long long dz = -1; dz <= 1; ++dz)
      for (long long dy = -1; dy <= 1; ++dy)
        for (long long dx = -1; dx <= 1; ++dx) {
          const auto it = cells.find(key(cx + dx, cy + dy, cz + dz));
          if (it == cells.end()) continue;
          for (size_t j : it->second) {
            if (j <= i) continue;
            if (j >= best) break;
            const Eigen::Vector3d d = xyz[j] - xyz[i];
            const double d2 = d.x() * d.x() + d.y() * d.y() + d.z() * d.z();
            if (d2 < d2_min) {
              best = j, best_d2 = d2;
              break;
            }
          }
        }
    if (best < xyz.size()) found = CoincidentAtoms{i, best, std::sqrt(best_d2), ""};
  }
  if (!found) return found;
  auto label = [&](size_t k) {
    const std::string n = std::to_string(k + 1);
    return k < elements.size() && elements[k] != "X" && !elements[k].empty() ? n + " (" + elements[k] + ")" : n;
  };
  char apart[32];
  std::snprintf(apart, sizeof apart, "%.3f", found->distance);
  found->message = "atoms " + label(found->first) + " and " + label(found->second) +
                   " are on top of each other (" + apart + " Å apart, less than " +
                   format_number(kMinAtomDistance) + " Å)";
  return found;
}

std::optional<AtomsProblem> atoms_problem(const std::vector<Eigen::Vector3d>& xyz,
                                          const std::vector<std::string>& elements) {
  for (size_t i = 0; i < xyz.size(); ++i)
    if (!xyz[i].allFinite())
      return AtomsProblem{i, "NaN or infinite coordinates (atom " + std::to_string(i + 1) + ")"};
  if (const auto pair = coincident_atoms(xyz, elements)) return AtomsProblem{pair->second, pair->message};
  return std::nullopt;
}

std::string too_many_atoms(size_t n_atoms, size_t max_atoms, const std::string& limit,
                           const std::string& option) {
  if (n_atoms <= max_atoms) return "";
  return std::to_string(n_atoms) + " atoms (hydrogens included), more than " + limit +
         ": surfalign is made for drug-sized molecules (a protein? raise " + option +
         " to take it anyway)";
}

void validate(const SurfaceOptions& o) {
  if (!std::isfinite(o.vertex_density) || !(o.vertex_density > 0) ||
      o.vertex_density > kMaxVertexDensity)
    throw std::invalid_argument("vertex density " + format_number(o.vertex_density) +
                                " per Å²: it must be a number in (0, " +
                                format_number(kMaxVertexDensity) + "] (the paper's: 20)");
  if (!std::isfinite(o.probe_radius) || !(o.probe_radius > 0) || o.probe_radius > kMaxProbeRadius)
    throw std::invalid_argument("probe radius " + format_number(o.probe_radius) +
                                " Å: it must be a number in (0, " +
                                format_number(kMaxProbeRadius) + "] Å (water: 1.4 Å)");
  const double edge = mesh_edge_length(o.vertex_density);
  if (o.probe_radius < edge) {
    const double denser = density_for_edge(o.probe_radius);
    throw std::invalid_argument(
        "probe radius " + format_number(o.probe_radius) + " Å is below the mesh edge, " +
        format_number(edge) + " Å at " + format_number(o.vertex_density) +
        " vertices per Å²: the concave and toroidal parts of the surface, of that radius, "
        "would be narrower than one triangle; use a larger probe" +
        (denser <= kMaxVertexDensity ? " or a vertex density of at least " + format_number(denser)
                                     : std::string(" (at least ") +
                                           format_number(mesh_edge_length(kMaxVertexDensity)) +
                                           " Å at the densest mesh)"));
  }
  if (o.remesh_iterations < 0 || o.remesh_iterations > 100)
    throw std::invalid_argument("remesh iterations must be in [0, 100], not " +
                                std::to_string(o.remesh_iterations));
  thread_count(o.threads);  // its range
  if (!std::isfinite(o.max_offset) || !(o.max_offset >= 0))
    throw std::invalid_argument("max_offset must be a number >= 0 Å, not " +
                                format_number(o.max_offset));
}

int thread_count(long long threads) {
  const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  if (threads < 0) throw std::invalid_argument("threads must be >= 0 (0: one per core)");
  if (threads > kMaxThreads)
    throw std::invalid_argument("threads " + std::to_string(threads) + ": at most " +
                                std::to_string(kMaxThreads) + " (0: one per core, " +
                                std::to_string(cores) + " here)");
  return threads > 0 ? static_cast<int>(threads) : cores;
}

int thread_count(long long threads, size_t work) {
  return static_cast<int>(std::min<size_t>(static_cast<size_t>(thread_count(threads)), std::max<size_t>(work, 1)));
}

void validate(const PointOptions& o) {
  if (!(o.point_density >= 0.0) || !std::isfinite(o.point_density))
    throw std::invalid_argument("point density must be a number >= 0 per Å² (0: use the "
                                "spacing), not " + format_number(o.point_density));
  if (o.point_density == 0.0 && (!(o.spacing > 0.0) || !std::isfinite(o.spacing)))
    throw std::invalid_argument("point spacing must be a number > 0 Å, not " +
                                format_number(o.spacing));
  if (o.max_iterations < 0)
    throw std::invalid_argument("max_iterations must be >= 0, not " +
                                std::to_string(o.max_iterations));
  if (!(o.tolerance >= 0.0) || !std::isfinite(o.tolerance))
    throw std::invalid_argument("tolerance must be a number >= 0, not " + format_number(o.tolerance));
  if (!(o.over_relaxation > 0.0 && o.over_relaxation < 2.0))
    throw std::invalid_argument("over_relaxation must lie in (0, 2), not " +
                                format_number(o.over_relaxation));
}

void check_grid_size(const Eigen::Vector3d& extent, double h, double vertex_density) {
  // As polygonise() lays it out: the box padded by two cells on each side, plus the ends.
  double points = 1.0;
  for (int k = 0; k < 3; ++k) points *= std::ceil(extent(k) / h) + 7.0;
  if (!(points <= kMaxGridPoints))
    throw std::invalid_argument(
        "the molecule spans " + format_number(extent(0)) + " x " + format_number(extent(1)) +
        " x " + format_number(extent(2)) + " Å: its surface grid at " + format_number(h) +
        " Å (vertex density " + format_number(vertex_density) + ") would hold " +
        format_number(points) + " points, about " + format_number(points * 8e-9) +
        " GB for the distances alone, more than the " + format_number(kMaxGridPoints) +
        " points allowed (is an atom far from the others?)");
}

}  // namespace surfalign
