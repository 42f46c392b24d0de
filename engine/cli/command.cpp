#include "command.hpp"

#include "prepare.hpp"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace surfalign::cli {

// Engine failures name the file; the message itself is the engine's, one line.
std::string one_line(const std::string& source, const std::string& what) {
  std::string msg = source + ": " + what;
  std::replace(msg.begin(), msg.end(), '\n', ' ');
  return msg;
}

std::vector<Molecule> read_inputs(const std::vector<std::string>& paths, size_t max_atoms,
                                  Report* report) {
  std::vector<Molecule> mols;
  for (const auto& path : paths) {
    try {
      Molecule m;
      m.source = path;
      m.name = surfalign::cli::file_stem(path);
      m.atoms = surfalign::cli::read_atoms(path, max_atoms);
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

namespace {

// Whether a file can be made in dir, by making one: permissions alone do not say it
// (read-only mounts, ACLs, root); "" when it can, else the reason.
std::string cannot_create_in(const std::filesystem::path& dir) {
  std::string probe = (dir / ".surfalign-check.XXXXXX").string();
  const int fd = ::mkstemp(probe.data());
  if (fd < 0) return std::strerror(errno);
  ::close(fd);
  std::error_code ec;
  std::filesystem::remove(probe, ec);
  return "";
}

}  // namespace

void check_output(const std::optional<std::string>& path, bool overwrite,
                  const std::vector<std::string>& inputs) {
  if (!path || *path == "-") return;
  // every reader of a .gz (zcat, pandas, surfalign's own) expects gzip there; the same
  // words as the Python front end's check_output_file
  if (path->size() >= 3) {
    std::string end = path->substr(path->size() - 3);
    std::transform(end.begin(), end.end(), end.begin(), [](unsigned char c) { return std::tolower(c); });
    if (end == ".gz")
      throw UsageError("cannot write " + *path + ": surfalign writes it uncompressed; give a name "
                       "without .gz (and gzip it afterwards)");
  }
  namespace fs = std::filesystem;
  std::error_code ec;
  for (const auto& input : inputs)
    if (fs::exists(*path, ec) && fs::equivalent(input, *path, ec))
      throw UsageError("cannot write " + *path + ": it is an input of this run");
  if (fs::is_directory(*path, ec)) throw UsageError("cannot write " + *path + ": it is a directory");
  if (fs::exists(fs::symlink_status(*path, ec)) && !overwrite)
    throw UsageError("cannot write " + *path + ": it exists; give a new name or --overwrite to replace it");
  const fs::path parent = fs::path(*path).parent_path();
  if (!parent.empty() && !fs::is_directory(parent, ec))
    throw UsageError("cannot write " + *path + ": directory " + parent.string() + " does not exist");
  const std::string why = cannot_create_in(parent.empty() ? fs::path(".") : parent);
  if (!why.empty()) throw UsageError("cannot write " + *path + ": " + why);
}

void prepare_output_dir(const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    throw UsageError("cannot write into " + dir + ": it is a file, not a directory");
  fs::create_directories(dir, ec);
  if (ec) throw UsageError("cannot create directory " + dir + ": " + ec.message());
  const std::string why = cannot_create_in(dir);
  if (!why.empty()) throw UsageError("cannot write " + dir + ": " + why);
}

void check_distinct(const std::vector<std::optional<std::string>>& outputs) {
  std::set<std::string> seen;
  for (const auto& path : outputs) {
    if (!path || *path == "-") continue;
    std::error_code ec;
    auto canonical = std::filesystem::weakly_canonical(std::filesystem::absolute(*path, ec), ec);
    if (!canonical.has_filename()) canonical = canonical.parent_path();  // "dir/" is "dir"
    if (!seen.insert(ec ? *path : canonical.string()).second)
      throw UsageError("cannot write " + *path + ": it is given for two outputs of this run; give each its own name");
  }
}

bool check_run_outputs(const Args& args, const std::vector<std::string>& files,
                       const std::string& per_molecule) {
  const bool overwrite = args.flag("--overwrite");
  need_file_name(args, per_molecule);
  std::vector<std::optional<std::string>> paths;
  for (const auto& flag : files) paths.push_back(args.text(flag));
  paths.push_back(args.text(per_molecule));
  check_distinct(paths);
  for (const auto& flag : files) check_output(args.text(flag), overwrite, args.positional());
  return overwrite;
}

// The JSON file (or standard output for "-"); false when it cannot be written.
bool write_json(const Json& doc, const std::string& path) {
  if (path == "-") {
    doc.write(std::cout);
    std::cout << "\n";
    return static_cast<bool>(std::cout.flush());
  }
  try {
    write_atomically(path, [&](const std::string& temp) {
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

void usage_if_no_input(const Args& args, const char* command) {
  if (args.positional().empty())
    throw UsageError(std::string("no input file (see: ") + kProgram + " " + command + " --help)");
}

int threads_option(const Args& args) {
  const long long threads = args.whole("--threads", surfalign::PrepareOptions{}.threads);
  try {
    surfalign::thread_count(threads);  // the engine's range, in its words of any number
  } catch (const std::invalid_argument& e) {
    std::string said = e.what();
    // a number beyond a long long was read as LLONG_MAX: its message names the number given
    const std::string largest = std::to_string(std::numeric_limits<long long>::max());
    if (threads == std::numeric_limits<long long>::max() && said.find(largest) != std::string::npos)
      said.replace(said.find(largest), largest.size(), *args.text("--threads"));
    throw UsageError("--" + said);
  }
  return static_cast<int>(threads);  // within kMaxThreads
}

size_t max_atoms_option(const Args& args) {
  return static_cast<size_t>(
      args.integer("--max-atoms", static_cast<int>(surfalign::kDefaultMaxAtoms), 1));
}

bool surface_hydrogens_option(const Args& args) {
  if (args.flag("--surface-hydrogens") && args.flag("--no-surface-hydrogens"))
    throw UsageError("give --surface-hydrogens or --no-surface-hydrogens, not both");
  return args.flag("--no-surface-hydrogens") ? false : surfalign::PrepareOptions{}.surface_hydrogens;
}

surfalign::PrepareOptions prepare_options(const Args& args) {
  surfalign::PrepareOptions o;
  o.probe_radius = args.number("--probe", o.probe_radius);
  o.vertex_density = args.number("--density", o.vertex_density);
  o.spacing = args.number("--spacing", o.spacing);
  o.point_density = args.number("--point-density", o.point_density);
  o.relaxation_iterations = args.integer("--max-iterations", o.relaxation_iterations);
  o.surface_hydrogens = surface_hydrogens_option(args);
  o.threads = threads_option(args);
  check_options(o);
  return o;
}

Json vectors_json(const std::vector<Eigen::Vector3d>& v) {
  Json a = Json::array();
  for (const auto& x : v) a.push(Json::array().push(x.x()).push(x.y()).push(x.z()));
  return a;
}


std::vector<PrepareResult> prepare_batch(const std::vector<Molecule>& mols, size_t start,
                                         size_t n, const PrepareOptions& options,
                                         std::vector<MoleculeAtoms>* inputs) {
  inputs->clear();
  for (size_t k = 0; k < n; ++k) inputs->push_back(molecule_atoms(mols[start + k].atoms));
  return surfalign::prepare_many(*inputs, options);
}

}  // namespace surfalign::cli
