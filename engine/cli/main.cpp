// surfalign-engine: the native command line over the engine library, for PQR and XYZR
// input (radii and charges from the file, so no chemistry toolkit is needed). It mirrors
// the subcommands of the Python `surfalign` and writes the same JSON records; one small
// function per subcommand, as gemmi's prog/ does.
#include "input.hpp"
#include "json.hpp"
#include "output.hpp"
#include "prepare.hpp"

#include "surfalign/alignment.hpp"
#include "surfalign/mesh.hpp"
#include "surfalign/points.hpp"
#include "surfalign/ses.hpp"
#include "surfalign/surface.hpp"
#include "surfalign/validate.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using surfalign::cli::Json;

constexpr int kOk = 0;            // every record succeeded
constexpr int kRecordFailed = 1;  // some record failed; the others are still written
constexpr int kUsage = 2;         // usage error, or no readable input

const char* const kProgram = "surfalign-engine";

const char* const kUsageText =
    "usage: surfalign-engine [--version] [--help] COMMAND [ARGS]\n"
    "\n"
    "Native surfalign engine for PQR and XYZR files (radii taken from the file).\n"
    "Same subcommands and JSON records as the Python command `surfalign`.\n"
    "\n"
    "commands:\n"
    "  surface   solvent-excluded surface mesh: area, volume, manifold check, PLY\n"
    "  points    uniform points on the surface (Baum & Hege 2006, section 2.1)\n"
    "  align     align probe molecules onto a reference by their surface points\n"
    "\n"
    "`surfalign-engine COMMAND --help` shows the options of one command.\n";

const char* const kSurfaceHelp =
    "usage: surfalign-engine surface FILE.pqr|FILE.xyzr... [--probe R] [--density D]\n"
    "                                [--ply OUT] [--json OUT]\n"
    "\n"
    "Closed 2-manifold mesh of the exact solvent-excluded surface of each input.\n"
    "\n"
    "options:\n"
    "  --probe R     probe radius in Angstrom (default 1.4)\n"
    "  --density D   mesh vertices per square Angstrom (default 20)\n"
    "  --ply OUT     write the mesh as binary PLY (vertex x y z nx ny nz, face\n"
    "                vertex_indices); with several inputs OUT is a directory\n"
    "  --json OUT    write the JSON record ('-' for standard output)\n"
    "\n"
    "exit status: 0 all records done, 1 some failed, 2 usage error or no readable input\n"
    "\n"
    "example:\n"
    "  surfalign-engine surface ../shared/data/ses_reference/molecules/aspirin.pqr \\\n"
    "      --ply aspirin.ply --json aspirin.json\n";

const char* const kPointsHelp =
    "usage: surfalign-engine points FILE.pqr|FILE.xyzr... [--spacing D | --point-density RHO]\n"
    "                               [--probe R] [--density D] [--max-iterations N]\n"
    "                               [--csv OUT] [--json OUT]\n"
    "\n"
    "N = area * rho points spread uniformly over each solvent-excluded surface: METIS\n"
    "patches, projected barycentres, geodesic Lloyd relaxation.\n"
    "\n"
    "options:\n"
    "  --spacing D          approximate point spacing in Angstrom (default 2.0;\n"
    "                       hexagonal packing, rho = 2 / (sqrt(3) D^2))\n"
    "  --point-density RHO  points per square Angstrom (instead of --spacing)\n"
    "  --probe R            probe radius in Angstrom (default 1.4)\n"
    "  --density D          mesh vertices per square Angstrom (default 20)\n"
    "  --max-iterations N   Lloyd relaxation steps at most (default 50)\n"
    "  --csv OUT            write the points as CSV (x,y,z,nx,ny,nz,cell_area,\n"
    "                       atom_index,atom_element), the points on the exact SES;\n"
    "                       with several inputs OUT is a directory\n"
    "  --json OUT           write the JSON record ('-' for standard output)\n"
    "\n"
    "exit status: 0 all records done, 1 some failed, 2 usage error or no readable input\n"
    "\n"
    "example:\n"
    "  surfalign-engine points ../shared/data/ses_reference/molecules/tipranavir.pqr \\\n"
    "      --spacing 1.0 --csv tipranavir_points.csv --json tipranavir_points.json\n";

class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The arguments of one subcommand: options that take a value (--name V or --name=V),
// flags, and positional arguments (after "--" everything is positional).
class Args {
 public:
  Args(const std::vector<std::string>& argv, const std::set<std::string>& with_value,
       const std::set<std::string>& flags) {
    bool only_positional = false;
    for (size_t i = 0; i < argv.size(); ++i) {
      const std::string& a = argv[i];
      if (only_positional || a.size() < 2 || a[0] != '-') {
        positional_.push_back(a);
        continue;
      }
      if (a == "--") {
        only_positional = true;
        continue;
      }
      if (a == "-h") {
        flags_.insert("--help");
        continue;
      }
      const auto eq = a.find('=');
      const std::string name = a.substr(0, eq);
      if (with_value.count(name)) {
        if (eq != std::string::npos) {
          values_[name] = a.substr(eq + 1);
        } else {
          if (i + 1 >= argv.size()) throw UsageError(name + " needs a value");
          values_[name] = argv[++i];
        }
      } else if (flags.count(name) && eq == std::string::npos) {
        flags_.insert(name);
      } else {
        throw UsageError("unknown option " + a);
      }
    }
  }

  bool flag(const std::string& name) const { return flags_.count(name) > 0; }
  bool has(const std::string& name) const { return values_.count(name) > 0; }
  std::optional<std::string> text(const std::string& name) const {
    auto it = values_.find(name);
    if (it == values_.end()) return std::nullopt;
    return it->second;
  }
  double number(const std::string& name, double fallback) const {
    auto t = text(name);
    if (!t) return fallback;
    char* end = nullptr;
    const double d = std::strtod(t->c_str(), &end);
    if (t->empty() || end != t->c_str() + t->size() || !std::isfinite(d))
      throw UsageError(name + ": expected a number, got '" + *t + "'");
    return d;
  }
  int integer(const std::string& name, int fallback) const {
    auto t = text(name);
    if (!t) return fallback;
    char* end = nullptr;
    const long v = std::strtol(t->c_str(), &end, 10);
    if (t->empty() || end != t->c_str() + t->size() || v < std::numeric_limits<int>::min() ||
        v > std::numeric_limits<int>::max())
      throw UsageError(name + ": expected an integer, got '" + *t + "'");
    return static_cast<int>(v);
  }
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::map<std::string, std::string> values_;
  std::set<std::string> flags_;
  std::vector<std::string> positional_;
};

// Where each molecule's file goes: OUT itself for one input; for several, OUT is a
// directory (created when missing) holding STEM.EXT, STEM_2.EXT, ... (unique names).
class OutputFiles {
 public:
  OutputFiles(std::optional<std::string> out, size_t n_inputs, std::string ext)
      : out_(std::move(out)), as_directory_(n_inputs > 1), ext_(std::move(ext)) {
    if (out_ && as_directory_) std::filesystem::create_directories(*out_);
  }
  std::optional<std::string> next(const std::string& stem) {
    if (!out_) return std::nullopt;
    if (!as_directory_) return out_;
    std::string name = stem + ext_;
    for (int k = 2; used_.count(name); ++k) name = stem + "_" + std::to_string(k) + ext_;
    used_.insert(name);
    return (std::filesystem::path(*out_) / name).string();
  }

 private:
  std::optional<std::string> out_;
  bool as_directory_;
  std::string ext_;
  std::set<std::string> used_;
};

struct Molecule {
  std::string source;  // the path as given
  std::string name;    // file stem
  int index = 0;       // record index in the file (PQR and XYZR hold one)
  surfalign::cli::Atoms atoms;
};

// The record list and the error list of one run; every error also goes to stderr.
struct Report {
  Json molecules = Json::array();
  Json errors = Json::array();
  size_t n_failed = 0;

  // index and name are null when the file as a whole failed, as in the Python CLI.
  void fail(const std::string& source, Json index, Json name, const std::string& message) {
    std::cerr << kProgram << ": " << message << "\n";
    errors.push(Json::object()
                    .set("source", source)
                    .set("index", std::move(index))
                    .set("name", std::move(name))
                    .set("message", message));
    ++n_failed;
  }
};

// Engine failures name the file; the message itself is the engine's, one line.
std::string one_line(const std::string& source, const std::string& what) {
  std::string msg = source + ": " + what;
  std::replace(msg.begin(), msg.end(), '\n', ' ');
  return msg;
}

std::vector<Molecule> read_inputs(const std::vector<std::string>& paths, Report* report) {
  std::vector<Molecule> mols;
  for (const auto& path : paths) {
    try {
      Molecule m;
      m.source = path;
      m.name = surfalign::cli::file_stem(path);
      m.atoms = surfalign::cli::read_atoms(path);
      mols.push_back(std::move(m));
    } catch (const surfalign::cli::InputError& e) {
      if (e.line() > 0)
        report->fail(path, 0, surfalign::cli::file_stem(path), e.what());
      else
        report->fail(path, Json(), Json(), e.what());
    } catch (const std::exception& e) {
      report->fail(path, Json(), Json(), one_line(path, e.what()));
    }
  }
  return mols;
}

// The JSON file (or standard output for "-"); false when it cannot be written.
bool write_json(const Json& doc, const std::string& path) {
  if (path == "-") {
    doc.write(std::cout);
    std::cout << "\n";
    return static_cast<bool>(std::cout.flush());
  }
  try {
    surfalign::cli::write_atomically(path, [&](const std::string& temp) {
      std::ofstream out(temp);
      doc.write(out);
      out << "\n";
      out.close();
      if (!out) throw std::runtime_error("cannot write '" + temp + "'");
    });
  } catch (const std::exception& e) {
    std::cerr << kProgram << ": " << e.what() << "\n";
    return false;
  }
  return true;
}

int finish(const Report& report, Json parameters, size_t n_read,
           const std::optional<std::string>& json_path) {
  if (json_path) {
    Json doc = Json::object();
    doc.set("molecules", report.molecules)
        .set("errors", report.errors)
        .set("parameters", std::move(parameters))
        .set("surfalign_version", SURFALIGN_VERSION);
    if (!write_json(doc, *json_path)) return kUsage;
  }
  if (n_read == 0) return kUsage;
  return report.n_failed ? kRecordFailed : kOk;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Linear interpolation between order statistics (numpy's default percentile).
double percentile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return std::numeric_limits<double>::quiet_NaN();
  const double pos = q / 100.0 * static_cast<double>(sorted.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, sorted.size() - 1);
  return sorted[lo] + (pos - static_cast<double>(lo)) * (sorted[hi] - sorted[lo]);
}

Json min_angle_summary(std::vector<double> angles) {
  std::sort(angles.begin(), angles.end());
  return Json::object()
      .set("min", angles.empty() ? std::numeric_limits<double>::quiet_NaN() : angles.front())
      .set("p01", percentile(angles, 1))
      .set("p05", percentile(angles, 5))
      .set("median", percentile(angles, 50));
}

// The engine's range checks on a stage's options, said before any work as a usage error.
template <class Options>
void check_options(const Options& options) {
  try {
    surfalign::validate(options);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
}

surfalign::SurfaceOptions surface_options(const Args& args) {
  surfalign::SurfaceOptions o;
  o.probe_radius = args.number("--probe", o.probe_radius);
  o.vertex_density = args.number("--density", o.vertex_density);
  check_options(o);
  return o;
}

void usage_if_no_input(const Args& args, const char* command) {
  if (args.positional().empty())
    throw UsageError(std::string("no input file (see: ") + kProgram + " " + command + " --help)");
}

// ---- surface ---------------------------------------------------------------------

int cmd_surface(const std::vector<std::string>& argv) {
  const Args args(argv, {"--probe", "--density", "--ply", "--json"}, {"--help"});
  if (args.flag("--help")) {
    std::cout << kSurfaceHelp;
    return kOk;
  }
  usage_if_no_input(args, "surface");
  const auto options = surface_options(args);
  Report report;
  const auto mols = read_inputs(args.positional(), &report);
  OutputFiles ply(args.text("--ply"), args.positional().size(), ".ply");
  const bool table = !args.has("--json");

  for (const auto& m : mols) {
    try {
      const auto t0 = std::chrono::steady_clock::now();
      const auto s = surfalign::ses_mesh(m.atoms.xyz, m.atoms.radius, options);
      const double seconds = seconds_since(t0);
      const auto mesh_file = ply.next(m.name);
      if (mesh_file)
        surfalign::cli::write_atomically(*mesh_file, [&](const std::string& temp) {
          surfalign::write_ply(temp, surfalign::to_arrays(s.mesh));
        });
      Json rec = Json::object();
      rec.set("name", m.name)
          .set("source", m.source)
          .set("index", m.index)
          .set("n_atoms", m.atoms.xyz.size())
          .set("area", s.area)
          .set("volume", s.volume)
          .set("n_vertices", s.mesh.n_vertices())
          .set("n_triangles", s.mesh.n_faces())
          .set("closed_manifold", s.closed_manifold)
          .set("components", s.components)
          .set("cavities", s.cavities)
          .set("seconds", seconds)
          .set("mesh_file", mesh_file ? Json(*mesh_file) : Json())
          .set("cavity_volume", s.cavity_volume)
          .set("max_abs_distance", s.max_abs_distance)
          .set("min_angle_deg", min_angle_summary(s.min_angles))
          .set("grid_spacing", s.grid_spacing);
      report.molecules.push(std::move(rec));
      if (table)
        std::printf("%-24s %5zu atoms  area %10.3f A^2  volume %10.3f A^3  %7zu vertices  %s  %.3f s\n",
                    m.name.c_str(), m.atoms.xyz.size(), s.area, s.volume, s.mesh.n_vertices(),
                    s.closed_manifold ? "closed" : "NOT closed", seconds);
    } catch (const std::exception& e) {
      report.fail(m.source, m.index, m.name, one_line(m.source, e.what()));
    }
  }
  const Json parameters = Json::object()
                              .set("probe_radius", options.probe_radius)
                              .set("vertex_density", options.vertex_density);
  return finish(report, parameters, mols.size(), args.text("--json"));
}

// ---- points ----------------------------------------------------------------------

Json vectors_json(const std::vector<Eigen::Vector3d>& v) {
  Json a = Json::array();
  for (const auto& x : v) a.push(Json::array().push(x.x()).push(x.y()).push(x.z()));
  return a;
}

// The columns of `surfalign points --points-out`: x,y,z,nx,ny,nz,cell_area,atom_index,
// atom_element (the element guessed from a PQR atom name; empty for XYZR input).
void write_points_csv(const std::string& path, const surfalign::SurfacePoints& sp,
                      const std::vector<std::string>& atom_names) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("cannot write '" + path + "'");
  out << "x,y,z,nx,ny,nz,cell_area,atom_index,atom_element\n";
  char line[256];
  for (size_t i = 0; i < sp.positions.size(); ++i) {
    const auto& x = sp.positions[i];
    const Eigen::Vector3d n = i < sp.normals.size() ? sp.normals[i] : Eigen::Vector3d::Zero();
    const int atom = i < sp.nearest_atom.size() ? sp.nearest_atom[i] : -1;
    const double cell = i < sp.cell_area.size() ? sp.cell_area[i] : 0.0;
    const std::string element =
        atom >= 0 && static_cast<size_t>(atom) < atom_names.size() ? surfalign::cli::guess_element(atom_names[atom]) : "";
    std::snprintf(line, sizeof line, "%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%d,", x.x(), x.y(), x.z(),
                  n.x(), n.y(), n.z(), cell, atom);
    out << line << element << "\n";
  }
  out.close();
  if (!out) throw std::runtime_error("error while writing '" + path + "'");
}

// The paper's points lie on the mesh; like `surfalign points`, put them onto the exact
// SES (with its normals) where the nearest surface point is unique.
void project_onto_ses(const surfalign::cli::Atoms& atoms, double probe,
                      surfalign::SurfacePoints* sp) {
  const surfalign::SesDistance f(atoms.xyz, atoms.radius, probe);
  for (size_t i = 0; i < sp->positions.size(); ++i) {
    Eigen::Vector3d on, n;
    if (!f.project(sp->positions[i], &on, &n)) continue;
    sp->positions[i] = on;
    if (i < sp->normals.size()) sp->normals[i] = n;
  }
}

int cmd_points(const std::vector<std::string>& argv) {
  const Args args(argv,
                  {"--spacing", "--point-density", "--probe", "--density", "--max-iterations",
                   "--csv", "--json"},
                  {"--help"});
  if (args.flag("--help")) {
    std::cout << kPointsHelp;
    return kOk;
  }
  usage_if_no_input(args, "points");
  if (args.has("--spacing") && args.has("--point-density"))
    throw UsageError("give --spacing or --point-density, not both");
  const auto surface = surface_options(args);
  surfalign::PointOptions options;
  options.spacing = args.number("--spacing", options.spacing);
  options.point_density = args.number("--point-density", options.point_density);
  options.max_iterations = args.integer("--max-iterations", options.max_iterations);
  check_options(options);

  Report report;
  const auto mols = read_inputs(args.positional(), &report);
  OutputFiles csv(args.text("--csv"), args.positional().size(), ".csv");
  const bool table = !args.has("--json");

  for (const auto& m : mols) {
    try {
      auto t0 = std::chrono::steady_clock::now();
      const auto s = surfalign::ses_mesh(m.atoms.xyz, m.atoms.radius, surface);
      const double surface_seconds = seconds_since(t0);
      t0 = std::chrono::steady_clock::now();
      auto sp = surfalign::uniform_points(s.mesh, s.nearest_atom, options);
      project_onto_ses(m.atoms, surface.probe_radius, &sp);
      const double seconds = seconds_since(t0);
      if (auto path = csv.next(m.name))
        surfalign::cli::write_atomically(
            *path, [&](const std::string& temp) { write_points_csv(temp, sp, m.atoms.name); });
      Json rec = Json::object();
      rec.set("name", m.name)
          .set("source", m.source)
          .set("index", m.index)
          .set("area", s.area)
          .set("n_points", sp.positions.size())
          .set("iterations", sp.iterations)
          .set("converged", sp.converged)
          .set("nn_distance_mean", sp.nn_distance_mean)
          .set("nn_distance_cv", sp.nn_distance_cv)
          .set("nn_distance_cv_initial", sp.nn_distance_cv_initial)
          .set("points", vectors_json(sp.positions))
          .set("normals", vectors_json(sp.normals))
          .set("atom_index", Json::numbers(sp.nearest_atom.begin(), sp.nearest_atom.end()))
          .set("seconds", seconds)
          .set("surface_seconds", surface_seconds);
      report.molecules.push(std::move(rec));
      if (table)
        std::printf("%-24s area %10.3f A^2  %6zu points  nn %.3f A (cv %.3f)  %d iterations%s  %.3f s\n",
                    m.name.c_str(), s.area, sp.positions.size(), sp.nn_distance_mean, sp.nn_distance_cv,
                    sp.iterations,
                    sp.converged ? "" : " (not converged)", seconds);
    } catch (const std::exception& e) {
      report.fail(m.source, m.index, m.name, one_line(m.source, e.what()));
    }
  }
  const Json parameters = Json::object()
                              .set("probe_radius", surface.probe_radius)
                              .set("vertex_density", surface.vertex_density)
                              .set("spacing", options.spacing)
                              .set("point_density", options.point_density)
                              .set("max_iterations", options.max_iterations);
  return finish(report, parameters, mols.size(), args.text("--json"));
}

// ---- align -----------------------------------------------------------------------

const char* const kAlignHelp =
    "usage: surfalign-engine align REFERENCE PROBE... [--json OUT] [--top K] [--spacing D]\n"
    "                              [--probe R] [--density D] [engine options]\n"
    "\n"
    "Aligns each PROBE (PQR or XYZR) onto REFERENCE by matching uniform points on their\n"
    "solvent-excluded surfaces (Baum & Hege 2006): clique and principal-axes starts,\n"
    "greedy point matching scored k/min(|P|,|Q|)*exp(-alpha*rmsd), rigid refits. The\n"
    "point chemistry comes from the file alone: elements guessed from PQR atom names\n"
    "(C and halogens apolar, N and O polar, H on N/O polar), the potential from the PQR\n"
    "charges; an XYZR file gives no classes (see the notes in the JSON).\n"
    "\n"
    "options:\n"
    "  --json OUT     write the results ('-' for standard output): the record of the\n"
    "                 Python `surfalign align --json`\n"
    "  --top K        distinct poses kept per probe (default 1)\n"
    "  --spacing D    distance between surface points in Angstrom (default 2.0)\n"
    "  --probe R      solvent probe radius in Angstrom (default 1.4)\n"
    "  --density D    surface mesh vertices per square Angstrom (default 20)\n"
    "\n"
    "engine options (AlignOptions in surfalign/alignment.hpp; defaults are the engine's):\n"
    "%s"
    "\n"
    "exit status: 0 all probes aligned, 1 some probes failed, 2 usage error, an\n"
    "unusable reference or no readable probe\n"
    "\n"
    "example:\n"
    "  surfalign-engine align ../shared/data/ses_reference/molecules/aspirin.pqr \\\n"
    "      ../shared/data/ses_reference/molecules/ibuprofen.pqr --json align.json --top 3\n";

// "--d-max" for d_max.
std::string option_flag(const char* name) {
  std::string flag = std::string("--") + name;
  std::replace(flag.begin(), flag.end(), '_', '-');
  return flag;
}

// The engine options the command line sets under its own names (--top).
bool own_option(const surfalign::AlignOptionField& f) { return std::string(f.name) == "top_k"; }

std::string engine_options_help() {
  const surfalign::AlignOptions defaults;
  std::string text;
  char line[160];
  for (const auto& f : surfalign::align_option_fields()) {
    if (own_option(f)) continue;
    const std::string flag = option_flag(f.name);
    if (f.real)
      std::snprintf(line, sizeof line, "  %-28s (default %g)\n", (flag + " X").c_str(), defaults.*(f.real));
    else if (f.integer)
      std::snprintf(line, sizeof line, "  %-28s (default %d)\n", (flag + " N").c_str(), defaults.*(f.integer));
    else
      std::snprintf(line, sizeof line, "  %-28s (default %s)\n",
                    ("--[no-]" + flag.substr(2)).c_str(), defaults.*(f.boolean) ? "on" : "off");
    text += line;
  }
  return text;
}

Json options_json(const surfalign::AlignOptions& o) {
  Json d = Json::object();
  for (const auto& f : surfalign::align_option_fields()) {
    if (f.real) d.set(f.name, o.*(f.real));
    if (f.integer) d.set(f.name, o.*(f.integer));
    if (f.boolean) d.set(f.name, o.*(f.boolean));
  }
  return d;
}

Json alignment_json(const surfalign::Alignment& a, int rank) {
  Json transform = Json::array();
  for (int i = 0; i < 4; ++i) {
    Json row = Json::array();
    for (int j = 0; j < 4; ++j) row.push(a.transform(i, j));
    transform.push(std::move(row));
  }
  Json matched = Json::array();
  for (const auto& [r, p] : a.matched) matched.push(Json::array().push(r).push(p));
  return Json::object()
      .set("rank", rank)
      .set("score", a.score)
      .set("rmsd", a.rmsd)
      .set("n_matched", a.n_matched)
      .set("transform", std::move(transform))
      .set("start", a.start)
      .set("start_kind", a.start_kind)
      .set("matched", std::move(matched));
}

Json notes_json(const std::vector<std::string>& notes) {
  Json a = Json::array();
  for (const auto& n : notes) a.push(n);
  return a;
}

double rounded(double seconds) { return std::round(seconds * 1e4) / 1e4; }

int cmd_align(const std::vector<std::string>& argv) {
  std::set<std::string> with_value = {"--json", "--top", "--spacing", "--probe", "--density"};
  std::set<std::string> flags = {"--help"};
  for (const auto& f : surfalign::align_option_fields()) {
    if (own_option(f)) continue;
    const std::string flag = option_flag(f.name);
    if (f.boolean) {
      flags.insert(flag);
      flags.insert("--no-" + flag.substr(2));
    } else {
      with_value.insert(flag);
    }
  }
  const Args args(argv, with_value, flags);
  if (args.flag("--help")) {
    std::vector<char> text(std::strlen(kAlignHelp) + 8192);
    std::snprintf(text.data(), text.size(), kAlignHelp, engine_options_help().c_str());
    std::cout << text.data();
    return kOk;
  }
  if (args.positional().size() < 2)
    throw UsageError(std::string("give a REFERENCE and at least one PROBE (see: ") + kProgram +
                     " align --help)");

  const auto surface = surface_options(args);
  surfalign::PointOptions points;
  points.spacing = args.number("--spacing", points.spacing);
  surfalign::AlignOptions options;
  options.top_k = args.integer("--top", 1);  // the Python CLI's default: the best pose
  for (const auto& f : surfalign::align_option_fields()) {
    if (own_option(f)) continue;
    const std::string flag = option_flag(f.name);
    if (f.real) options.*(f.real) = args.number(flag, options.*(f.real));
    if (f.integer) options.*(f.integer) = args.integer(flag, options.*(f.integer));
    if (f.boolean) {
      const std::string no = "--no-" + flag.substr(2);
      if (args.flag(flag) && args.flag(no)) throw UsageError("give " + flag + " or " + no + ", not both");
      if (args.flag(flag)) options.*(f.boolean) = true;
      if (args.flag(no)) options.*(f.boolean) = false;
    }
  }
  if (options.top_k < 1) throw UsageError("--top: must be at least 1");
  if (points.spacing <= 0) throw UsageError("--spacing: must be positive");
  check_options(options);

  // The reference: any failure is a usage error (nothing can be aligned onto it).
  const std::string& reference_path = args.positional()[0];
  Molecule reference;
  reference.source = reference_path;
  reference.name = surfalign::cli::file_stem(reference_path);
  try {
    reference.atoms = surfalign::cli::read_atoms(reference_path);
  } catch (const std::exception& e) {
    std::string what = e.what();  // an InputError names the file (and line) itself
    std::replace(what.begin(), what.end(), '\n', ' ');
    throw UsageError("reference " + what);
  }
  auto t0 = std::chrono::steady_clock::now();
  std::optional<surfalign::Aligner> aligner;
  surfalign::cli::PreparedSurface ref;
  try {
    ref = surfalign::cli::prepare_surface(reference.atoms, surface, points);
    aligner.emplace(ref.descriptor, options);
  } catch (const std::exception& e) {
    throw UsageError("reference " + one_line(reference_path, e.what()));
  }
  const double seconds_reference = seconds_since(t0);

  Report report;
  const std::vector<std::string> probe_paths(args.positional().begin() + 1, args.positional().end());
  const auto mols = read_inputs(probe_paths, &report);
  const bool table = !args.has("--json") || *args.text("--json") != "-";
  Json results = Json::array();
  struct Row { std::string name; size_t n_points; std::optional<surfalign::Alignment> best; double seconds; };
  std::vector<Row> rows;
  for (const auto& m : mols) {
    try {
      t0 = std::chrono::steady_clock::now();
      const auto probe = surfalign::cli::prepare_surface(m.atoms, surface, points);
      const auto t1 = std::chrono::steady_clock::now();
      const auto alignments = aligner->align(probe.descriptor);
      const auto t2 = std::chrono::steady_clock::now();
      if (alignments.empty())
        std::cerr << kProgram << ": note: " << m.source
                  << ": no alignment matched 3 or more surface points\n";
      Json list = Json::array();
      for (size_t k = 0; k < alignments.size(); ++k)
        list.push(alignment_json(alignments[k], static_cast<int>(k) + 1));
      results.push(Json::object()
                       .set("name", m.name)
                       .set("source", m.source)
                       .set("index", m.index)
                       .set("n_points", probe.descriptor.points.size())
                       .set("alignments", std::move(list))
                       .set("seconds_prepare", rounded(std::chrono::duration<double>(t1 - t0).count()))
                       .set("seconds_align", rounded(std::chrono::duration<double>(t2 - t1).count()))
                       .set("notes", notes_json(probe.notes)));
      rows.push_back({m.name, probe.descriptor.points.size(),
                      alignments.empty() ? std::nullopt : std::optional(alignments[0]),
                      seconds_since(t0)});
    } catch (const std::exception& e) {
      report.fail(m.source, m.index, m.name, one_line(m.source, e.what()));
    }
  }

  if (const auto json_path = args.text("--json")) {
    Json doc = Json::object();
    doc.set("reference", Json::object()
                             .set("name", reference.name)
                             .set("source", reference.source)
                             .set("index", reference.index)
                             .set("n_atoms", reference.atoms.xyz.size())
                             .set("n_points", ref.descriptor.points.size())
                             .set("area", ref.area)
                             .set("seconds_prepare", rounded(seconds_reference))
                             .set("notes", notes_json(ref.notes)))
        .set("results", std::move(results))
        .set("errors", report.errors)
        .set("parameters", Json::object()
                               .set("spacing", points.spacing)
                               .set("probe_radius", surface.probe_radius)
                               .set("vertex_density", surface.vertex_density)
                               .set("top", options.top_k)
                               .set("options", options_json(options)))
        .set("surfalign_version", SURFALIGN_VERSION);
    if (!write_json(doc, *json_path)) return kUsage;
  }
  if (table) {
    std::printf("reference: %s (%zu points)\n", reference.name.c_str(), ref.descriptor.points.size());
    std::printf("%-28s %6s %7s %7s %7s %8s\n", "probe", "points", "score", "rmsd/A", "matched", "seconds");
    for (const auto& r : rows) {
      if (r.best)
        std::printf("%-28.28s %6zu %7.3f %7.2f %7d %8.2f\n", r.name.c_str(), r.n_points, r.best->score,
                    r.best->rmsd, r.best->n_matched, r.seconds);
      else
        std::printf("%-28.28s %6zu %7s %7s %7s %8.2f\n", r.name.c_str(), r.n_points, "-", "-", "-", r.seconds);
    }
  }
  if (mols.empty()) return kUsage;
  return report.n_failed ? kRecordFailed : kOk;
}

// ---- dispatch --------------------------------------------------------------------

int run(int argc, char** argv) {
  const std::vector<std::string> all(argv + 1, argv + argc);
  if (all.empty()) {
    std::cerr << kUsageText;
    return kUsage;
  }
  const std::string& command = all[0];
  const std::vector<std::string> rest(all.begin() + 1, all.end());
  if (command == "--version" || command == "-V") {
    std::cout << kProgram << " " << SURFALIGN_VERSION << "\n";
    return kOk;
  }
  if (command == "--help" || command == "-h" || command == "help") {
    std::cout << kUsageText;
    return kOk;
  }
  using Command = int (*)(const std::vector<std::string>&);
  static const std::map<std::string, Command> commands = {
      {"surface", cmd_surface},
      {"points", cmd_points},
      {"align", cmd_align},
  };
  auto it = commands.find(command);
  if (it == commands.end()) {
    std::cerr << kProgram << ": unknown command '" << command << "'\n\n" << kUsageText;
    return kUsage;
  }
  try {
    return it->second(rest);
  } catch (const UsageError& e) {
    std::cerr << kProgram << " " << command << ": " << e.what() << "\n";
    return kUsage;
  }
}

}  // namespace

int main(int argc, char** argv) {
  // Nothing may escape as a crash: an unexpected failure is still one line and a status.
  surfalign::cli::install_output_cleanup();
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::cerr << kProgram << ": " << e.what() << "\n";
  } catch (...) {
    std::cerr << kProgram << ": unknown error\n";
  }
  return kUsage;
}
