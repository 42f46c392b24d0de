// surfalign-engine points: uniform points on each input's SES, as the engine's
// prepare() places them (on the exact surface), with CSV and JSON output.
#include "command.hpp"

#include <cstdio>
#include <fstream>

namespace surfalign::cli {

namespace {

const char* const kPointsHelp =
    "usage: surfalign-engine points FILE.pqr|FILE.xyzr... [--spacing D | --point-density RHO]\n"
    "                               [--probe R] [--density D] [--no-surface-hydrogens]\n"
    "                               [--max-iterations N] [--threads N] [--csv OUT]\n"
    "                               [--json OUT] [--max-atoms N] [--overwrite]\n"
    "\n"
    "N = area * rho points spread uniformly over each solvent-excluded surface, as\n"
    "align places them: a farthest-point start, geodesic Lloyd relaxation, then onto\n"
    "the exact SES.\n"
    "\n"
    "options:\n"
    "  --spacing D          approximate point spacing in Angstrom (default %g;\n"
    "                       hexagonal packing, rho = 2 / (sqrt(3) D^2))\n"
    "  --point-density RHO  points per square Angstrom (instead of --spacing)\n"
    "  --probe R            probe radius in Angstrom (default %g)\n"
    "  --density D          mesh vertices per square Angstrom (default %g; the points\n"
    "                       go onto the exact SES, `surface` meshes at 20)\n"
    "  --[no-]surface-hydrogens  build the surface from every atom (default on); off:\n"
    "                       the heavy atoms only, as `align --no-surface-hydrogens`\n"
    "                       (no effect on XYZR input: no elements)\n"
    "  --max-iterations N   Lloyd relaxation steps at most (default %d)\n"
    "  --threads N          molecules prepared at once (default 0: one per core); the\n"
    "                       output is the same for any N\n"
    "  --csv OUT            write the points as CSV (x,y,z,nx,ny,nz,cell_area,\n"
    "                       atom_index,atom_element; atom_index: the nearest atom,\n"
    "                       from 0), the points on the exact SES; with several\n"
    "                       inputs OUT is a directory\n"
    "  --json OUT           write the JSON record ('-' for standard output)\n"
    "  --max-atoms N        refuse a molecule of more atoms, hydrogens included\n"
    "                       (default %zu: made for drug-sized molecules, as\n"
    "                       `surfalign` is)\n"
    "  --overwrite          replace output files that exist (by default a file that\n"
    "                       exists stops the run before any work)\n"
    "\n"
    "exit status: 0 all records done, 1 some failed, 2 usage error or no readable input\n"
    "\n"
    "example:\n"
    "  surfalign-engine points ../shared/data/ses_reference/molecules/tipranavir.pqr \\\n"
    "      --spacing 1.0 --csv tipranavir_points.csv --json tipranavir_points.json\n";

// The columns of `surfalign points --points-out`: x,y,z,nx,ny,nz,cell_area,atom_index,
// atom_element (the element of the PQR atom name; "X" for XYZR input).
void write_points_csv(const std::string& path, const surfalign::PreparedSurface& p,
                      const std::vector<std::string>& elements) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("cannot write '" + path + "'");
  out << "x,y,z,nx,ny,nz,cell_area,atom_index,atom_element\n";
  char line[256];
  const auto& d = p.descriptor;
  for (size_t i = 0; i < d.points.size(); ++i) {
    const auto& x = d.points[i];
    const auto& n = d.normals[i];
    const int atom = p.nearest_atom[i];
    const std::string element =
        atom >= 0 && static_cast<size_t>(atom) < elements.size() ? elements[static_cast<size_t>(atom)] : "";
    std::snprintf(line, sizeof line, "%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%d,", x.x(), x.y(), x.z(),
                  n.x(), n.y(), n.z(), d.point_area[i], atom);
    out << line << element << "\n";
  }
  out.close();
  if (!out) throw std::runtime_error("error while writing '" + path + "'");
}

}  // namespace

int cmd_points(const std::vector<std::string>& argv) {
  const Args args(argv,
                  {"--spacing", "--point-density", "--probe", "--density", "--max-iterations",
                   "--threads", "--csv", "--json", "--max-atoms"},
                  {"--help", "--overwrite", "--surface-hydrogens", "--no-surface-hydrogens"});
  if (args.flag("--help")) {
    const surfalign::PrepareOptions d;
    std::cout << formatted(kPointsHelp, d.spacing, d.probe_radius, d.vertex_density,
                           d.relaxation_iterations, surfalign::kDefaultMaxAtoms);
    return kOk;
  }
  usage_if_no_input(args, "points");
  if (args.has("--spacing") && args.has("--point-density"))
    throw UsageError("give --spacing or --point-density, not both");
  surfalign::PrepareOptions options = prepare_options(args);
  options.keep_surface = false;

  const bool overwrite = check_run_outputs(args, {"--json"}, "--csv");
  Report report;
  const auto mols = read_inputs(args.positional(), max_atoms_option(args), &report);
  OutputFiles csv(args.text("--csv"), args.positional().size(), ".csv");
  for (const auto& path : csv.planned(names_of(mols)))
    check_output(path, overwrite, args.positional());
  const bool table = !args.has("--json");

  // The engine's preparation (mesh, points on the exact SES, properties), as the
  // Python `surfalign points` and both align commands place their points.
  const size_t batch = surfalign::prepare_batch(options.threads);
  std::vector<MoleculeAtoms> inputs;
  for (size_t start = 0; start < mols.size(); start += batch) {
    const size_t n = std::min(batch, mols.size() - start);
    auto results = prepare_batch(mols, start, n, options, &inputs);
    for (size_t k = 0; k < n; ++k) {
      const auto& m = mols[start + k];
      const auto& p = results[k].surface;
      try {
        if (!results[k].error.empty()) throw std::runtime_error(results[k].error);
        if (auto path = csv.next(m.name))
          write_atomically(*path, [&](const std::string& temp) {
            write_points_csv(temp, p, inputs[k].elements);
          });
        Json rec = Json::object();
        rec.set("name", m.name)
            .set("source", m.source)
            .set("index", m.index)
            .set("area", p.area)
            .set("n_points", p.descriptor.points.size())
            .set("iterations", p.iterations)
            .set("converged", p.converged)
            .set("nn_distance_mean", p.nn_distance_mean)
            .set("nn_distance_cv", p.nn_distance_cv)
            .set("nn_distance_cv_initial", p.nn_distance_cv_initial)
            .set("points", vectors_json(p.descriptor.points))
            .set("normals", vectors_json(p.descriptor.normals))
            .set("atom_index", Json::numbers(p.nearest_atom.begin(), p.nearest_atom.end()))
            .set("seconds", p.seconds.points)
            .set("surface_seconds", p.seconds.surface);
        report.molecules.push(std::move(rec));
        if (table)
          std::printf("%-24s area %10.3f A^2  %6zu points  nn %.3f A (cv %.3f)  %d iterations%s  %.3f s\n",
                      m.name.c_str(), p.area, p.descriptor.points.size(), p.nn_distance_mean,
                      p.nn_distance_cv, p.iterations, p.converged ? "" : " (not converged)",
                      p.seconds.points);
      } catch (const std::exception& e) {
        report.fail(m.source, m.index, m.name, one_line(m.source, e.what()));
      }
    }
  }
  const Json parameters = Json::object()
                              .set("probe_radius", options.probe_radius)
                              .set("vertex_density", options.vertex_density)
                              .set("spacing", options.spacing)
                              .set("point_density", options.point_density)
                              .set("max_iterations", options.relaxation_iterations)
                              .set("surface_hydrogens", options.surface_hydrogens);
  return finish(report, parameters, mols.size(), args.text("--json"));
}

}  // namespace surfalign::cli
