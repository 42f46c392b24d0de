// surfalign-engine align: each probe placed onto the reference by the engine's
// Aligner, with the poses as JSON and, on request, the placed probes as PQR and the
// descriptors the matcher compared.
#include "command.hpp"

#include "prepare.hpp"

#include "surfalign/alignment.hpp"
#include "surfalign/properties.hpp"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <map>

namespace surfalign::cli {

namespace {


const char* const kAlignHelp =
    "usage: surfalign-engine align REFERENCE PROBE... [--json OUT] [--top K] [--score-only]\n"
    "                              [--spacing D]\n"
    "                              [--probe R] [--density D] [--no-surface-hydrogens]\n"
    "                              [--threads N] [--out-dir DIR] [--descriptors OUT]\n"
    "                              [--max-atoms N] [--overwrite] [engine options]\n"
    "\n"
    "Aligns each PROBE (PQR or XYZR) onto REFERENCE by matching uniform points on their\n"
    "solvent-excluded surfaces (Baum & Hege 2006): clique and principal-axes starts,\n"
    "greedy point matching scored k/min(|P|,|Q|)*exp(-alpha*rmsd), rigid refits.\n"
    "\n"
    "%s"
    "\n"
    "Each pose is then fitted onto the reference's exact SES, climbed (a second\n"
    "candidate) on its heavy atoms' volume overlap, and ranked by the final score\n"
    "  similarity = (ws*S_surface + wv*S_volume + wc*S_colour) / (ws + wv + wc)\n"
    "(ws, wv, wc = surface-, volume-, colour-score-weight; tversky the same of the\n"
    "Tversky forms). Surface: the shared surface area I (each probe point, area a, at\n"
    "distance d from the reference's SES adds a*(1-(d/tol)^2)*cos(normals) where the\n"
    "chemistry agrees; I = min(that sum, A_ref)): S = I/(A_probe + A_ref - I), Tversky\n"
    "I/(b*A_probe + (1-b)*A_ref), b = tversky-probe-weight. Volume: heavy atoms as\n"
    "Gaussians (sigma 1.7 A, Grant & Pickup), O = overlap integral, S = O_PR/(O_PP + O_RR\n"
    "- O_PR), Tversky O_PR/(b*O_PP + (1-b)*O_RR); colour: the same of donor-like (donor,\n"
    "polar H, cation), acceptor-like (acceptor, anion) and aromatic Gaussians of the\n"
    "surface atoms, each with its own kind.\n"
    "Every term is in the JSON; the paper's score stays there as \"score\".\n"
    "--rank-by-tversky ranks the poses by tversky instead (fragment searches).\n"
    "\n"
    "options:\n"
    "  --json OUT     write the results ('-' for standard output): the record of the\n"
    "                 Python `surfalign align --json`\n"
    "  --top K        distinct poses kept per probe, at most: those the final score\n"
    "                 ranks; at least K candidates are refined (as --refine-starts),\n"
    "                 so a larger K also searches deeper and its best pose may beat\n"
    "                 --top 1's (default 1)\n"
    "  --score-only   score each probe where it lies, in the reference's frame (a\n"
    "                 docked pose, crystal ligands in a common frame), with no search\n"
    "                 and no fit: one pose per probe, its every score (default: each\n"
    "                 probe searched for its best poses)\n"
    "  --spacing D    distance between surface points in Angstrom (default %g)\n"
    "  --probe R      solvent probe radius in Angstrom (default %g)\n"
    "  --density D    surface mesh vertices per square Angstrom (default %g)\n"
    "  --[no-]surface-hydrogens  build the surface from every atom (default on); off:\n"
    "                 from the heavy atoms only, each H's charge and logP given to the\n"
    "                 heavy atom it is bonded to (nearest within %g Angstrom); an H\n"
    "                 bonded to none stays (no effect on XYZR input: no elements)\n"
    "  --threads N    probes prepared and aligned at once (default 0: one per core);\n"
    "                 the output is the same for any N\n"
    "  --out-dir DIR  write each pose's probe atoms placed in the reference frame as\n"
    "                 DIR/PROBE_poseK.pqr (atom and residue names, chains, residue\n"
    "                 numbers, charges and radii as read; a second probe of the same\n"
    "                 name is PROBE_2)\n"
    "  --descriptors OUT  write what the matcher compared, per molecule (reference\n"
    "                 first): points, normals, classes, fields, atoms, fingerprint\n"
    "  --max-atoms N  refuse a molecule of more atoms, hydrogens included (default\n"
    "                 %zu: made for drug-sized molecules, as `surfalign` is)\n"
    "  --overwrite    replace output files that exist (by default a file that exists\n"
    "                 stops the run before any work)\n"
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
  char line[320];
  char value[64];
  for (const auto& f : surfalign::align_option_fields()) {
    if (own_option(f)) continue;
    const std::string flag = option_flag(f.name);
    const std::string unit = *f.unit ? std::string(" ") + f.unit : "";
    std::string head;
    if (f.real) {
      head = flag + " X";
      std::snprintf(value, sizeof value, "%g%s", defaults.*(f.real), unit.c_str());
    } else if (f.integer) {
      head = flag + " N";
      std::snprintf(value, sizeof value, "%d", defaults.*(f.integer));
    } else {
      head = "--[no-]" + flag.substr(2);
      std::snprintf(value, sizeof value, "%s", defaults.*(f.boolean) ? "on" : "off");
    }
    std::snprintf(line, sizeof line, "  %-28s %s (default %s)\n", head.c_str(), f.help, value);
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

// One pose's record, naming which probe was placed onto which reference (as the Python
// command's Alignment.to_dict() does), so a record read alone still says what it is.
Json alignment_json(const surfalign::Alignment& a, int rank, const Molecule& reference,
                    const Molecule& probe) {
  Json transform = Json::array();
  for (int i = 0; i < 4; ++i) {
    Json row = Json::array();
    for (int j = 0; j < 4; ++j) row.push(a.transform(i, j));
    transform.push(std::move(row));
  }
  Json matched = Json::array();
  for (const auto& [r, p] : a.matched) matched.push(Json::array().push(r).push(p));
  return Json::object()
      .set("reference_name", reference.name)
      .set("reference_source", reference.source)
      .set("reference_index", reference.index)
      .set("probe_name", probe.name)
      .set("probe_source", probe.source)
      .set("probe_index", probe.index)
      .set("rank", rank)
      .set("similarity", a.similarity)
      .set("tversky", a.tversky)
      .set("surface_similarity", a.surface_similarity)
      .set("surface_tversky", a.surface_tversky)
      .set("volume_similarity", a.volume_similarity)
      .set("volume_tversky", a.volume_tversky)
      .set("colour_similarity", a.colour_similarity)
      .set("colour_tversky", a.colour_tversky)
      .set("probe_coverage", a.probe_coverage)
      .set("reference_coverage", a.reference_coverage)
      .set("score", a.score)
      .set("surface_rmsd", a.surface_rmsd)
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

// What the matcher compares of one molecule, every array at full precision (the
// record of `--descriptors`; the field names are SurfaceDescriptor's).
Json descriptor_json(const std::string& name, const surfalign::SurfaceDescriptor& d) {
  return Json::object()
      .set("name", name)
      .set("points", vectors_json(d.points))
      .set("normals", vectors_json(d.normals))
      .set("point_class", Json::numbers(d.point_class.begin(), d.point_class.end()))
      .set("potential", Json::numbers(d.potential.begin(), d.potential.end()))
      .set("lipophilicity", Json::numbers(d.lipophilicity.begin(), d.lipophilicity.end()))
      .set("shape_index", Json::numbers(d.shape_index.begin(), d.shape_index.end()))
      .set("atom_xyz", vectors_json(d.atom_xyz))
      .set("atom_type", Json::numbers(d.atom_type.begin(), d.atom_type.end()))
      .set("ses_atoms", vectors_json(d.ses_atoms))
      .set("ses_radii", Json::numbers(d.ses_radii.begin(), d.ses_radii.end()))
      .set("probe_radius", d.probe_radius)
      .set("point_area", Json::numbers(d.point_area.begin(), d.point_area.end()))
      .set("fingerprint", d.fingerprint);
}

// DIR/STEM_poseK.pqr of a probe: `stem` is DIR/STEM, unique in the run (OutputFiles).
std::string pose_path(const std::string& stem, int rank) {
  return stem + "_pose" + std::to_string(rank) + ".pqr";
}

// The probe's atoms in the pose, as PQR (atom and residue names, chains, residue
// numbers, charges and radii as read; XYZR input gets the name X in residue LIG 1) at
// `path` (pose_path; checked against the output rule before any work).
std::string write_placed_pqr(const std::string& path, const Molecule& m,
                             const surfalign::Alignment& a, int rank) {
  write_atomically(path, [&](const std::string& temp) {
    std::ofstream out(temp);
    if (!out) throw std::runtime_error("cannot write '" + temp + "'");
    out << "REMARK   placed by " << kProgram << " " << SURFALIGN_VERSION << ": pose " << rank
        << ", similarity " << a.similarity << ", score " << a.score << "\n";
    char line[128];
    for (size_t i = 0; i < m.atoms.xyz.size(); ++i) {
      const Eigen::Vector3d x =
          a.transform.topLeftCorner<3, 3>() * m.atoms.xyz[i] + a.transform.topRightCorner<3, 1>();
      auto field = [&m, i](const std::vector<std::string>& v, const char* otherwise) {
        return i < v.size() && !v[i].empty() ? v[i] : std::string(otherwise);
      };
      const std::string name = field(m.atoms.name, "X"), residue = field(m.atoms.residue, "LIG"),
                        chain = field(m.atoms.chain, " "), number = field(m.atoms.residue_number, "1");
      const double q = i < m.atoms.charge.size() ? m.atoms.charge[i] : 0.0;
      std::snprintf(line, sizeof line, "ATOM  %5zu %-4.4s %-3.3s %1.1s%4.4s    %8.3f%8.3f%8.3f %8.4f %7.4f\n",
                    i + 1, name.c_str(), residue.c_str(), chain.c_str(), number.c_str(), x.x(), x.y(),
                    x.z(), q, m.atoms.radius[i]);
      out << line;
    }
    out << "END\n";
    out.close();
    if (!out) throw std::runtime_error("error while writing '" + temp + "'");
  });
  return path;
}

}  // namespace

int cmd_align(const std::vector<std::string>& argv) {
  std::set<std::string> with_value = {"--json", "--top", "--spacing", "--probe", "--density",
                                      "--threads", "--descriptors", "--out-dir", "--max-atoms"};
  std::set<std::string> flags = {"--help", "--overwrite", "--surface-hydrogens",
                                 "--no-surface-hydrogens", "--score-only"};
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
    const surfalign::PrepareOptions d;
    std::cout << formatted(kAlignHelp, chemistry_help().c_str(), d.spacing, d.probe_radius,
                           d.vertex_density, surfalign::kBondedHydrogen, surfalign::kDefaultMaxAtoms,
                           engine_options_help().c_str());
    return kOk;
  }
  if (args.positional().size() < 2)
    throw UsageError(std::string("give a REFERENCE and at least one PROBE (see: ") + kProgram +
                     " align --help)");

  surfalign::PrepareOptions prep = prepare_options(args);
  const size_t max_atoms = max_atoms_option(args);
  prep.keep_surface = false;
  surfalign::AlignOptions options;
  options.top_k = args.integer("--top", 1, 1);  // the Python CLI's default: the best pose
  const bool score_only = args.flag("--score-only");
  if (score_only && options.top_k != 1)  // as the Python CLI tells it: --top away from 1
    throw UsageError("--score-only scores the one pose each probe has: --top does not apply");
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
  check_options(options);
  const bool overwrite = check_run_outputs(args, {"--json", "--descriptors"}, "--out-dir");

  // The reference: any failure is a usage error (nothing can be aligned onto it).
  const std::string& reference_path = args.positional()[0];
  Molecule reference;
  reference.source = reference_path;
  reference.name = surfalign::cli::file_stem(reference_path);
  try {
    reference.atoms = surfalign::cli::read_atoms(reference_path, max_atoms);
  } catch (const std::exception& e) {
    std::string what = e.what();  // an InputError names the file (and line) itself
    std::replace(what.begin(), what.end(), '\n', ' ');
    throw UsageError("reference " + what);
  }
  auto t0 = std::chrono::steady_clock::now();
  std::optional<surfalign::Aligner> aligner;
  const surfalign::MoleculeAtoms reference_input = surfalign::cli::molecule_atoms(reference.atoms);
  surfalign::PreparedSurface ref;
  try {
    ref = surfalign::prepare(reference_input, prep);
    aligner.emplace(ref.descriptor, options);
  } catch (const std::exception& e) {
    throw UsageError("reference " + one_line(reference_path, e.what()));
  }
  const double seconds_reference = seconds_since(t0);

  Report report;
  const std::vector<std::string> probe_paths(args.positional().begin() + 1, args.positional().end());
  const auto mols = read_inputs(probe_paths, max_atoms, &report);
  // Every pose file a probe may get (ranks 1 to --top), checked before any work: the
  // directory is listed once (--top may be large) for STEM_poseK.pqr with K <= --top.
  std::vector<std::string> pose_stems;
  if (const auto dir = args.text("--out-dir")) {
    OutputFiles stems(dir, 2, "");  // a directory, created; one unique stem per probe
    pose_stems = stems.planned(names_of(mols));
    const std::set<std::string> ours(pose_stems.begin(), pose_stems.end());
    std::set<std::string> existing;  // sorted: the message names the first, as Python's
    for (const auto& entry : std::filesystem::directory_iterator(*dir)) {
      const std::string path = entry.path().string();
      const size_t at = path.rfind("_pose");
      if (at == std::string::npos || path.size() < 4 ||
          path.compare(path.size() - 4, 4, ".pqr") != 0 || !ours.count(path.substr(0, at)))
        continue;
      const std::string digits = path.substr(at + 5, path.size() - 4 - at - 5);
      if (digits.empty() || digits.size() > 9 ||
          digits.find_first_not_of("0123456789") != std::string::npos || digits[0] == '0')
        continue;
      if (std::stol(digits) > options.top_k) continue;
      check_output(path, true, args.positional());  // a pose file that is an input: refused
      if (!overwrite) existing.insert(path);
    }
    if (!existing.empty())
      throw UsageError("cannot write " + *existing.begin() + ": it exists" +
                       (existing.size() > 1 ? " (and " + std::to_string(existing.size() - 1) + " more)" : "") +
                       "; give a new name or --overwrite to replace it");
  }
  const bool table = !args.has("--json") || *args.text("--json") != "-";
  Json results = Json::array();
  Json descriptors = Json::array();
  if (args.has("--descriptors")) descriptors.push(descriptor_json(reference.name, ref.descriptor));
  struct Row {
    std::string name, source;
    size_t n_points;
    std::optional<surfalign::Alignment> best;
    double seconds;
  };
  std::vector<Row> rows;
  size_t fewer = 0;  // probes given fewer poses than --top asks for
  // A batch of probes is prepared and aligned `threads` at once (one probe per thread;
  // the Aligner is shared, its align() is const), then reported in input order.
  const size_t batch = surfalign::prepare_batch(prep.threads);
  std::vector<MoleculeAtoms> inputs;
  for (size_t start = 0; start < mols.size(); start += batch) {
    const size_t n = std::min(batch, mols.size() - start);
    auto prepared = prepare_batch(mols, start, n, prep, &inputs);
    std::vector<std::vector<surfalign::Alignment>> aligned(n);
    std::vector<double> align_seconds(n);
    std::vector<std::string> failed(n);
    parallel_for(n, prep.threads, [&](size_t k) {
      if (!prepared[k].error.empty()) return;
      try {
        const auto t = std::chrono::steady_clock::now();
        const auto& probe = prepared[k].surface.descriptor;
        aligned[k] = score_only ? std::vector{aligner->match(probe, Eigen::Matrix4d::Identity())}
                                : aligner->align(probe);
        align_seconds[k] = seconds_since(t);
      } catch (const std::exception& e) {
        failed[k] = e.what();
      }
    });
    for (size_t k = 0; k < n; ++k) {
      const auto& m = mols[start + k];
      const auto& probe = prepared[k].surface;
      const auto& alignments = aligned[k];
      try {
        if (!prepared[k].error.empty()) throw std::runtime_error(prepared[k].error);
        if (!failed[k].empty()) throw std::runtime_error(failed[k]);
        if (alignments.empty())
          std::cerr << kProgram << ": note: " << m.source
                    << ": no alignment matched 3 or more surface points\n";
        Json list = Json::array();
        for (size_t j = 0; j < alignments.size(); ++j) {
          Json rec = alignment_json(alignments[j], static_cast<int>(j) + 1, reference, m);
          if (!pose_stems.empty()) {
            const int rank = static_cast<int>(j) + 1;
            rec.set("pqr_file", write_placed_pqr(pose_path(pose_stems[start + k], rank), m,
                                                 alignments[j], rank));
          }
          list.push(std::move(rec));
        }
        const double prepare_seconds = probe.seconds.surface + probe.seconds.points + probe.seconds.properties;
        results.push(Json::object()
                         .set("name", m.name)
                         .set("source", m.source)
                         .set("index", m.index)
                         .set("n_points", probe.descriptor.points.size())
                         .set("alignments", std::move(list))
                         .set("seconds_prepare", rounded(prepare_seconds))
                         .set("seconds_align", rounded(align_seconds[k]))
                         .set("notes", notes_json(surfalign::cli::chemistry_notes(m.atoms, inputs[k]))));
        if (args.has("--descriptors")) descriptors.push(descriptor_json(m.name, probe.descriptor));
        rows.push_back({m.name, m.source, probe.descriptor.points.size(),
                        alignments.empty() ? std::nullopt : std::optional(alignments[0]),
                        prepare_seconds + align_seconds[k]});
        // counted with its row: a probe that fails after this has none
        if (!alignments.empty() && alignments.size() < static_cast<size_t>(options.top_k)) ++fewer;
      } catch (const std::exception& e) {
        report.fail(m.source, m.index, m.name, one_line(m.source, e.what()));
      }
    }
  }
  if (fewer)  // the Python `surfalign align`'s note
    std::cerr << kProgram << ": note: " << fewer << " of " << rows.size()
              << (rows.size() == 1 ? " probe " : " probes ") << (fewer == 1 ? "has" : "have")
              << " fewer than " << options.top_k
              << " distinct poses: a pose within --distinct-rmsd of a better one, or matched "
                 "far below the best, is not kept\n";
  if (const auto path = args.text("--descriptors"))
    if (!write_json(descriptors, *path)) return kUsage;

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
                             .set("notes", notes_json(surfalign::cli::chemistry_notes(reference.atoms, reference_input))))
        .set("results", std::move(results))
        .set("errors", report.errors)
        .set("parameters", Json::object()
                               .set("spacing", prep.spacing)
                               .set("probe_radius", prep.probe_radius)
                               .set("vertex_density", prep.vertex_density)
                               .set("surface_hydrogens", prep.surface_hydrogens)
                               .set("top", options.top_k)
                               .set("score_only", score_only)
                               .set("options", options_json(options)))
        .set("surfalign_version", SURFALIGN_VERSION)
        // the Python CLI's key: false there for a run interrupted part way, which this
        // one never writes (a signal ends it before its outputs)
        .set("complete", true);
    if (!write_json(doc, *json_path)) return kUsage;
  }
  // no probe read: the error lines say it all, as in the Python `surfalign align`, not
  // a table of no rows under the reference's line
  if (table && !rows.empty()) {
    std::printf("reference: %s (%zu points)\n", reference.name.c_str(), ref.descriptor.points.size());
    // the columns of the Python `surfalign align`: the final score that ranks the poses
    // first, then the paper's
    std::printf("%-28s %6s %7s %7s %7s %7s %7s %8s\n", "probe", "points", "simil.", "tversky", "score",
                "rmsd/A", "matched", "seconds");
    // a name (a file stem) more than one probe of the run has is followed by its path
    // as given (two directories' m.pqr), as the Python `surfalign align` labels its rows;
    // a long path keeps its end, which tells them apart
    std::map<std::string, int> seen;
    for (const auto& r : rows) ++seen[r.name];
    for (const auto& r : rows) {
      std::string label = r.name;
      if (seen[r.name] > 1) {
        const std::string where = r.source.size() > 20 ? "..." + r.source.substr(r.source.size() - 17) : r.source;
        label = r.name.substr(0, std::max<size_t>(1, 28 - where.size() - 3)) + " (" + where + ")";
      }
      if (r.best)
        std::printf("%-28.28s %6zu %7.3f %7.3f %7.3f %7.2f %7d %8.2f\n", label.c_str(), r.n_points,
                    r.best->similarity, r.best->tversky, r.best->score, r.best->rmsd, r.best->n_matched,
                    r.seconds);
      else
        std::printf("%-28.28s %6zu %7s %7s %7s %7s %7s %8.2f\n", label.c_str(), r.n_points, "-", "-", "-",
                    "-", "-", r.seconds);
    }
  }
  if (mols.empty()) return kUsage;
  return report.n_failed ? kRecordFailed : kOk;
}

}  // namespace surfalign::cli
