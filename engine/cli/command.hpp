// What the subcommands of surfalign-engine share: the argument parser, the report of
// records and errors, reading the inputs, writing the JSON record, the preparation
// options every command reads the same way, and running a batch of molecules one per
// thread. Each subcommand is one file (surface.cpp, points.cpp, align.cpp), as gemmi's
// prog/ does; main.cpp only dispatches.
#pragma once

#include "input.hpp"
#include "json.hpp"
#include "output.hpp"

#include "surfalign/prepare.hpp"
#include "surfalign/validate.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace surfalign::cli {

constexpr int kOk = 0;            // every record succeeded
constexpr int kRecordFailed = 1;  // some record failed; the others are still written
constexpr int kUsage = 2;         // usage error, or no readable input

inline constexpr const char* kProgram = "surfalign-engine";

class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// printf-style text of any length: help texts that state an engine constant take its
// value, so the text cannot drift from the rule.
template <typename... T>
std::string formatted(const char* format, T... values) {
  const int n = std::snprintf(nullptr, 0, format, values...);
  std::string out(static_cast<size_t>(std::max(n, 0)) + 1, '\0');
  std::snprintf(out.data(), out.size(), format, values...);
  out.pop_back();
  return out;
}

// The engine's range checks on a stage's options (surfalign/validate.hpp), said before
// any work as a usage error.
template <class Options>
void check_options(const Options& options) {
  try {
    surfalign::validate(options);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
}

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
  // The words of the Python command line's whole_number, so that the same mistake reads
  // the same in both front ends; `minimum` is the option's own least value, if it has one.
  int integer(const std::string& name, int fallback,
              int minimum = std::numeric_limits<int>::min()) const {
    const long long v = whole(name, fallback);
    if (v < minimum)
      throw UsageError(name + ": must be " +
                       (minimum == 0 ? std::string("0 or more")
                                     : "at least " + std::to_string(minimum)) +
                       ", got " + *text(name));
    if (v > std::numeric_limits<int>::max())
      throw UsageError(name + ": must be at most " +
                       std::to_string(std::numeric_limits<int>::max()) + ", got " + *text(name));
    return static_cast<int>(v);
  }
  // A whole number as wide as the engine's widest count argument (thread_count's), for an
  // option whose bound the engine states in its own words; one beyond even that is
  // LLONG_MAX or LLONG_MIN (strtoll's saturation), beyond any bound all the same.
  long long whole(const std::string& name, long long fallback) const {
    auto t = text(name);
    if (!t) return fallback;
    char* end = nullptr;
    const long long v = std::strtoll(t->c_str(), &end, 10);
    if (t->empty() || end != t->c_str() + t->size())
      throw UsageError(name + ": expected a whole number, got '" + *t + "'");
    return v;
  }
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::map<std::string, std::string> values_;
  std::set<std::string> flags_;
  std::vector<std::string> positional_;
};

// Creates the output directory if needed; a UsageError unless files can be made in it
// (a file of that name, a parent that cannot be created, no permission), as the Python
// CLI's prepare_output_dir says it: before any work.
void prepare_output_dir(const std::string& dir);

// Where each molecule's file goes: OUT itself for one input; for several, OUT is a
// directory (created when missing) holding STEM.EXT, STEM_2.EXT, ... (unique names).
class OutputFiles {
 public:
  OutputFiles(std::optional<std::string> out, size_t n_inputs, std::string ext)
      : out_(std::move(out)), as_directory_(n_inputs > 1), ext_(std::move(ext)) {
    if (out_ && as_directory_) prepare_output_dir(*out_);
  }
  // The paths next() will hand out for these stems, in order (next() itself unchanged):
  // checked against the one output rule before any work.
  std::vector<std::string> planned(const std::vector<std::string>& stems) const {
    OutputFiles copy = *this;
    std::vector<std::string> paths;
    for (const auto& stem : stems)
      if (auto path = copy.next(stem)) paths.push_back(*path);
    return paths;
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

inline std::vector<std::string> names_of(const std::vector<Molecule>& mols) {
  std::vector<std::string> names;
  for (const auto& m : mols) names.push_back(m.name);
  return names;
}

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
std::string one_line(const std::string& source, const std::string& what);
// Every input file read; a file that cannot be read is reported and left out.
std::vector<Molecule> read_inputs(const std::vector<std::string>& paths, size_t max_atoms,
                                  Report* report);
// The one output rule of both command lines (the Python CLI's, README "Command line"):
// an output that exists is never replaced unless --overwrite is given, and a file that
// cannot be created (no such directory, a directory of that name, a directory that takes
// no files) stops the run, and so does an output that is one of the run's `inputs`
// (even with --overwrite: a run never writes over what it reads); all are a UsageError
// before any work. No path, or "-" (standard output), passes.
void check_output(const std::optional<std::string>& path, bool overwrite,
                  const std::vector<std::string>& inputs = {});
// An output written as a file only (a PLY, CSV or pose directory) given as "-": a
// UsageError, as the Python command says it (standard output is for the JSON).
inline void need_file_name(const Args& args, const std::string& flag) {
  if (args.text(flag) == std::optional<std::string>("-"))
    throw UsageError(flag + " needs a file name, not '-'");
}
// Two outputs of one run (the options' values: files or directories) may not name one
// path, as the second written would replace the first: a UsageError before any work.
void check_distinct(const std::vector<std::optional<std::string>>& outputs);
// The output options of a run, by the rule above, before any work: `files` (each one
// file, "-" allowed: the JSON, the descriptors) are checked, `per_molecule` (a file or
// directory of one file per molecule, checked once the molecules are read: the planned
// paths) may not be "-", and no two name one path. Returns --overwrite.
bool check_run_outputs(const Args& args, const std::vector<std::string>& files,
                       const std::string& per_molecule);
// The JSON file (or standard output for "-"); false when it cannot be written.
bool write_json(const Json& doc, const std::string& path);
// Writes the record of a surface/points run and returns the exit status.
int finish(const Report& report, Json parameters, size_t n_read,
           const std::optional<std::string>& json_path);
double seconds_since(std::chrono::steady_clock::time_point t0);
void usage_if_no_input(const Args& args, const char* command);
Json vectors_json(const std::vector<Eigen::Vector3d>& v);  // (n, 3) as rows

// --threads N (0: one per core).
int threads_option(const Args& args);
// --max-atoms N (N >= 1; default the engine's kDefaultMaxAtoms, as the Python CLI's).
size_t max_atoms_option(const Args& args);
// The preparation options of the command line (--probe, --density, --spacing,
// --point-density, --max-iterations, --threads); the rest keep the engine's defaults.
PrepareOptions prepare_options(const Args& args);
// --[no-]surface-hydrogens (both: a usage error; neither: PrepareOptions' default).
bool surface_hydrogens_option(const Args& args);

// fn(i) for every i in [0, n), `threads` at once (0: one per core), each i once; fn
// must not touch what another i touches. The results do not depend on the threads.
template <typename F>
void parallel_for(size_t n, int threads, F&& fn) {
  const size_t k = static_cast<size_t>(surfalign::thread_count(threads, n));
  std::atomic<size_t> next{0};
  auto work = [&]() {
    for (size_t i = next++; i < n; i = next++) fn(i);
  };
  std::vector<std::thread> pool;
  for (size_t t = 1; t < k; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
}

// The engine's input of mols[start, start + n) (inputs, by the rules of prepare.hpp)
// and their preparation, one molecule per thread.
std::vector<PrepareResult> prepare_batch(const std::vector<Molecule>& mols, size_t start,
                                         size_t n, const PrepareOptions& options,
                                         std::vector<MoleculeAtoms>* inputs);

// The subcommands: argv after the command name; return the exit status.
int cmd_surface(const std::vector<std::string>& argv);
int cmd_points(const std::vector<std::string>& argv);
int cmd_align(const std::vector<std::string>& argv);

}  // namespace surfalign::cli
