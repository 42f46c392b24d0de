#include "surfalign/prepare.hpp"
#include "surfalign/validate.hpp"

#include "surfalign/properties.hpp"
#include "surfalign/ses.hpp"
#include "surfalign/surface.hpp"

#include "stopwatch.hpp"

#include <algorithm>
#include <atomic>
#include <charconv>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <thread>

namespace surfalign {

namespace {

using detail::Clock;
using detail::seconds_since;
using detail::thread_cpu_seconds;

std::string shortest(double x) {
  char buf[32];
  const auto res = std::to_chars(buf, buf + sizeof buf, x);  // round-trips
  return std::string(buf, res.ptr);
}

// An optional per-atom array (k values) of n atoms: one per atom, or none. `caller`
// prefixes the message when the check is not prepare()'s own.
void check_per_atom(size_t k, size_t n, const char* what, const std::string& caller = "") {
  if (k != 0 && k != n)
    throw std::invalid_argument(caller + std::to_string(k) + " " + what + " for " +
                                std::to_string(n) + " atoms (one per atom, or none)");
}

// The positions and radii by the surface's one rule (validate_atoms, which every
// surface-building call asks), so prepare() and the surface and points stages refuse a
// bad atom in the same words; then the per-atom chemistry only prepare() reads.
void check_atoms(const MoleculeAtoms& a, double probe_radius) {
  validate_atoms(a.xyz, a.radii, probe_radius);
  const size_t n = a.xyz.size();
  check_per_atom(a.elements.size(), n, "elements");
  check_per_atom(a.atom_class.size(), n, "atom classes");
  check_per_atom(a.charges.size(), n, "charges");
  check_per_atom(a.logp.size(), n, "logP contributions");
  for (size_t i = 0; i < n; ++i) {
    if (!a.charges.empty() && !std::isfinite(a.charges[i]))
      throw std::invalid_argument("atom " + std::to_string(i + 1) + " has a non-finite charge");
    if (!a.logp.empty() && !std::isfinite(a.logp[i]))
      throw std::invalid_argument("atom " + std::to_string(i + 1) +
                                  " has a non-finite logP contribution");
  }
}

// Per atom, the heavy atom an H left out of the surface is bonded to (its charge and
// logP go there), -1 for an atom of the surface: surface_atom_indices' rule, worked out
// once for both the indices and the folding.
std::vector<int32_t> left_out_for(const std::vector<std::string>& elements,
                                  const std::vector<Eigen::Vector3d>& xyz, bool surface_hydrogens) {
  const size_t n = xyz.size();
  // checked whichever way: with the hydrogens on, elements of another length would pass
  check_per_atom(elements.size(), n, "elements", "surface_atom_indices: ");
  return surface_hydrogens || elements.empty() ? std::vector<int32_t>(n, -1)
                                               : bonded_heavy_atoms(elements, xyz);
}

// The atoms of the surface, in input order: those left out for no heavy atom.
std::vector<int32_t> kept(const std::vector<int32_t>& left_out_for) {
  std::vector<int32_t> index;
  for (size_t i = 0; i < left_out_for.size(); ++i)
    if (left_out_for[i] < 0) index.push_back(static_cast<int32_t>(i));
  return index;
}

// The atoms the SES is built from, as indices into the input, and at each the charge
// and logP contribution the potentials are computed from.
struct SurfaceAtoms {
  std::vector<int32_t> index;
  std::vector<Eigen::Vector3d> xyz;
  std::vector<double> radii, charges, logp;
};

// The surface atoms (surface_atom_indices), each H left out giving its charge and logP
// contribution to the heavy atom it is bonded to, so the molecule's net charge and logP
// stay what they were. An H bonded to no heavy atom is kept in the surface: dropping it
// would lose its charge, and a molecule of H alone (H2) keeps all its atoms, so it still
// has a surface.
//
// They come in canonical_atom_order, not in the input's: every sum and list of the
// stages below then runs alike for the same atoms listed in any order, so two files
// that list one molecule's atoms differently get the same mesh, points and properties
// to the bit (and score 1 against each other where they lie; the heavy atoms of the
// starts and the volume term stay in input order).
SurfaceAtoms surface_atoms(const MoleculeAtoms& a, const std::vector<std::string>& elements,
                           const std::vector<double>& charges, const std::vector<double>& logp,
                           bool hydrogens) {
  const size_t n = a.xyz.size();
  const std::vector<int32_t> parent = left_out_for(elements, a.xyz, hydrogens);
  const std::vector<int32_t> order = canonical_atom_order(a.xyz, a.radii);
  SurfaceAtoms s;
  for (int32_t i : order)
    if (parent[static_cast<size_t>(i)] < 0) s.index.push_back(i);
  std::vector<size_t> slot(n);
  for (size_t k = 0; k < s.index.size(); ++k) {
    const size_t i = static_cast<size_t>(s.index[k]);
    slot[i] = k;
    s.xyz.push_back(a.xyz[i]);
    s.radii.push_back(a.radii[i]);
    s.charges.push_back(charges[i]);
    s.logp.push_back(logp[i]);
  }
  for (int32_t o : order) {  // in that order too, so the sums are the same to the bit
    const size_t i = static_cast<size_t>(o);
    if (parent[i] < 0) continue;
    const size_t k = slot[static_cast<size_t>(parent[i])];
    s.charges[k] += charges[i];
    s.logp[k] += logp[i];
  }
  return s;
}

}  // namespace

const std::vector<PrepareOptionField>& prepare_option_fields() {
  using O = PrepareOptions;
  static const std::vector<PrepareOptionField> fields = {
      {"probe_radius", &O::probe_radius, nullptr, nullptr, nullptr, true,
       "solvent probe radius, Å"},
      {"vertex_density", &O::vertex_density, nullptr, nullptr, nullptr, true,
       "SES mesh vertices per Å²"},
      {"remesh_iterations", nullptr, &O::remesh_iterations, nullptr, nullptr, true,
       "isotropic remeshing passes of the mesh"},
      {"unbias", nullptr, nullptr, &O::unbias, nullptr, true,
       "remove the chord bias of the mesh vertices"},
      {"surface_hydrogens", nullptr, nullptr, &O::surface_hydrogens, nullptr, true,
       "build the surface from every atom; off: heavy atoms only (H charge and logP to "
       "their heavy atom)"},
      {"spacing", &O::spacing, nullptr, nullptr, nullptr, true,
       "approximate distance between surface points, Å"},
      {"point_density", &O::point_density, nullptr, nullptr, nullptr, true,
       "surface points per Å², overrides spacing when > 0"},
      {"relaxation_iterations", nullptr, &O::relaxation_iterations, nullptr, nullptr, true,
       "Lloyd relaxation steps of the points"},
      {"tolerance", &O::tolerance, nullptr, nullptr, nullptr, true,
       "relaxation stops when the points move less than this times the spacing"},
      {"over_relaxation", &O::over_relaxation, nullptr, nullptr, nullptr, true,
       "relaxation step factor (1: plain Lloyd)"},
      {"init", nullptr, nullptr, nullptr, &O::init, true,
       "initial points: farthest_point or metis (the paper)"},
      {"seed", nullptr, &O::seed, nullptr, nullptr, true, "METIS seed (init=metis)"},
      {"curvature_radius", &O::curvature_radius, nullptr, nullptr, nullptr, true,
       "radius of the shape index fit, Å"},
      {"atom_typing", nullptr, nullptr, nullptr, &O::atom_typing, true,
       "heavy-atom types of the starts: pharmacophore, element or any"},
      {"threads", nullptr, &O::threads, nullptr, nullptr, false,
       "molecules prepared at once (0: one per core); the result does not depend on it"},
      {"keep_surface", nullptr, nullptr, &O::keep_surface, nullptr, false,
       "keep the SES mesh with the prepared surface"},
  };
  return fields;
}

std::string fingerprint(const PrepareOptions& o) {
  std::string s = std::string("surfalign ") + SURFALIGN_VERSION;
  for (const PrepareOptionField& f : prepare_option_fields()) {
    if (!f.fingerprinted) continue;
    s += std::string("; ") + f.name + "=";
    if (f.real) s += shortest(o.*(f.real));
    if (f.integer) s += std::to_string(o.*(f.integer));
    if (f.boolean) s += o.*(f.boolean) ? "true" : "false";
    if (f.text) s += o.*(f.text);
  }
  return s;
}

SurfaceOptions surface_options(const PrepareOptions& o) {
  SurfaceOptions s;
  s.probe_radius = o.probe_radius;
  s.vertex_density = o.vertex_density;
  s.remesh_iterations = o.remesh_iterations;
  s.unbias = o.unbias;
  s.threads = o.threads;
  return s;
}

PointOptions point_options(const PrepareOptions& o) {
  PointOptions p;
  p.spacing = o.spacing;
  p.point_density = o.point_density;
  p.max_iterations = o.relaxation_iterations;
  p.tolerance = o.tolerance;
  p.over_relaxation = o.over_relaxation;
  p.init = o.init == "farthest_point" ? PointInit::farthest_point : PointInit::metis;
  p.seed = o.seed;
  return p;
}

// The surface and point options are checked by their stages' own rules
// (surfalign/validate.hpp), so a range is written once; here only what is prepare()'s.
void validate(const PrepareOptions& o) {
  validate(surface_options(o));
  validate(point_options(o));
  if (!(o.curvature_radius > 0) || !std::isfinite(o.curvature_radius))
    throw std::invalid_argument("curvature_radius must be > 0 Å, not " + shortest(o.curvature_radius));
  if (o.init != "metis" && o.init != "farthest_point")
    throw std::invalid_argument("init must be 'metis' or 'farthest_point', not '" + o.init + "'");
  const auto& typings = atom_typings();
  if (std::find(typings.begin(), typings.end(), o.atom_typing) == typings.end())
    throw std::invalid_argument("atom_typing must be one of pharmacophore, element, any, not '" +
                                o.atom_typing + "'");
}

std::vector<int32_t> surface_atom_indices(const std::vector<std::string>& elements,
                                          const std::vector<Eigen::Vector3d>& xyz,
                                          bool surface_hydrogens) {
  return kept(left_out_for(elements, xyz, surface_hydrogens));
}

PreparedSurface prepare(const MoleculeAtoms& atoms, const PrepareOptions& options) {
  validate(options);
  check_atoms(atoms, options.probe_radius);
  const size_t n_atoms = atoms.xyz.size();
  PreparedSurface out;
  SurfaceDescriptor& d = out.descriptor;
  std::vector<std::string> elements = atoms.elements;
  if (elements.empty()) elements.assign(n_atoms, "X");
  const std::vector<double> charges =
      atoms.charges.empty() ? std::vector<double>(n_atoms, 0.0) : atoms.charges;
  const std::vector<double> logp =
      atoms.logp.empty() ? std::vector<double>(n_atoms, 0.0) : atoms.logp;
  // The stages below see the surface atoms only; their atom indices are mapped back to
  // the input's as they come out (to_input), so a caller never sees the subset's.
  const SurfaceAtoms s = surface_atoms(atoms, elements, charges, logp, options.surface_hydrogens);
  const size_t n_surface = s.index.size();
  auto to_input = [&s](std::vector<int32_t>* indices) {
    for (int32_t& a : *indices)
      if (a >= 0 && static_cast<size_t>(a) < s.index.size()) a = s.index[static_cast<size_t>(a)];
  };

  auto t0 = Clock::now();
  double c0 = thread_cpu_seconds();
  // s.index: an atom refused is named by the input's number, and a symmetric
  // molecule's frame takes its atoms in the input's order (surface.hpp)
  SurfaceMesh mesh = ses_mesh(s.xyz, s.radii, surface_options(options), s.index);
  out.seconds.surface = seconds_since(t0);
  out.cpu_seconds.surface = thread_cpu_seconds() - c0;

  t0 = Clock::now();
  c0 = thread_cpu_seconds();
  SurfacePoints sp = PointSampler(mesh.mesh, mesh.nearest_atom).sample(point_options(options));
  // The points lie on the mesh; inside a triangle that spans a crease that is up to
  // ~0.07 Å off the SES, so they go onto the exact surface, normals too, where the
  // nearest surface point is unique (elsewhere they stay on the mesh).
  const SesDistance ses(s.xyz, s.radii, options.probe_radius);
  for (size_t i = 0; i < sp.positions.size(); ++i) {
    Eigen::Vector3d on = sp.positions[i], normal = sp.normals[i];
    if (ses.project(sp.positions[i], &on, &normal)) {
      sp.positions[i] = on;
      sp.normals[i] = normal;
    }
  }
  out.seconds.points = seconds_since(t0);
  out.cpu_seconds.points = thread_cpu_seconds() - c0;

  t0 = Clock::now();
  c0 = thread_cpu_seconds();
  out.atom_class = atoms.atom_class;
  if (out.atom_class.empty()) out.atom_class.assign(n_atoms, 0);

  d.points = sp.positions;
  d.normals = sp.normals;
  out.nearest_atom = sp.nearest_atom;
  out.triangle = sp.triangle;
  out.nearest_atom.resize(d.points.size(), -1);
  for (size_t i = 0; i < d.points.size(); ++i) {
    int32_t& a = out.nearest_atom[i];
    if (a < 0 || static_cast<size_t>(a) >= n_surface) {  // unknown: the nearest centre
      double best = std::numeric_limits<double>::infinity();
      for (size_t j = 0; j < n_surface; ++j) {
        const double r = (d.points[i] - s.xyz[j]).norm();
        if (r < best) best = r, a = static_cast<int32_t>(j);
      }
    }
  }
  to_input(&out.nearest_atom);
  // A point where a polar H was takes its class from the donor the H was folded into,
  // whose flags already say donor.
  d.point_class.resize(d.points.size());
  for (size_t i = 0; i < d.points.size(); ++i)
    d.point_class[i] = out.atom_class[static_cast<size_t>(out.nearest_atom[i])];
  d.potential = electrostatic_potential(d.points, s.xyz, s.charges);
  d.lipophilicity = lipophilicity_potential(d.points, s.xyz, s.logp);
  std::vector<Eigen::Vector3d> vx(mesh.mesh.n_vertices()), vn(mesh.mesh.n_vertices());
  for (const auto v : mesh.mesh.vertices()) {
    vx[static_cast<size_t>(v.idx())] = to_eigen(mesh.mesh.point(v));
    vn[static_cast<size_t>(v.idx())] = to_eigen(mesh.mesh.normal(v));
  }
  d.shape_index = shape_index(d.points, d.normals, vx, vn, options.curvature_radius);
  heavy_atom_types(elements, out.atom_class, options.atom_typing, &out.heavy_atoms, &d.atom_type);
  for (int32_t i : out.heavy_atoms) d.atom_xyz.push_back(atoms.xyz[static_cast<size_t>(i)]);
  d.ses_atoms = s.xyz;
  d.ses_radii = s.radii;
  out.surface_atoms = s.index;
  d.probe_radius = options.probe_radius;
  d.point_area = sp.cell_area;
  d.fingerprint = fingerprint(options);
  out.seconds.properties = seconds_since(t0);
  out.cpu_seconds.properties = thread_cpu_seconds() - c0;

  out.area = mesh.area;
  out.volume = mesh.volume;
  out.cavity_volume = mesh.cavity_volume;
  out.grid_spacing = mesh.grid_spacing;
  out.max_abs_distance = mesh.max_abs_distance;
  out.components = mesh.components;
  out.cavities = mesh.cavities;
  out.closed_manifold = mesh.closed_manifold;
  out.iterations = sp.iterations;
  out.converged = sp.converged;
  out.nn_distance_mean = sp.nn_distance_mean;
  out.nn_distance_cv = sp.nn_distance_cv;
  out.nn_distance_cv_initial = sp.nn_distance_cv_initial;
  if (options.keep_surface) {
    out.mesh = to_arrays(mesh.mesh);
    out.mesh_nearest_atom = std::move(mesh.nearest_atom);
    to_input(&out.mesh_nearest_atom);
    out.min_angles = std::move(mesh.min_angles);
  }
  return out;
}

size_t prepare_batch(int threads) { return 4 * static_cast<size_t>(thread_count(threads)); }

std::vector<PrepareResult> prepare_many(const std::vector<MoleculeAtoms>& molecules,
                                        const PrepareOptions& options) {
  validate(options);
  std::vector<PrepareResult> results(molecules.size());
  const int n_threads = thread_count(options.threads, molecules.size());
  // One molecule per thread: each builds its own SES distance (whose query caches are
  // per object), so nothing is shared; with one thread the mesh may use the cores.
  PrepareOptions each = options;
  if (n_threads > 1) each.threads = 1;
  std::atomic<size_t> next{0};
  auto work = [&]() {
    for (size_t i = next++; i < molecules.size(); i = next++) {
      try {
        results[i].surface = prepare(molecules[i], each);
      } catch (const std::invalid_argument& e) {
        results[i].error = e.what();
        results[i].invalid_input = true;
      } catch (const std::exception& e) {
        results[i].error = e.what();
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < n_threads; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  return results;
}

}  // namespace surfalign
