// surfalign-engine surface: the SES mesh of each input, its figures and PLY.
#include "command.hpp"
#include "prepare.hpp"

#include "surfalign/mesh.hpp"
#include "surfalign/prepare.hpp"
#include "surfalign/surface.hpp"

#include <cstdio>

namespace surfalign::cli {

namespace {

const char* const kSurfaceHelp =
    "usage: surfalign-engine surface FILE.pqr|FILE.xyzr... [--probe R] [--density D]\n"
    "                                [--no-surface-hydrogens] [--threads N] [--ply OUT]\n"
    "                                [--json OUT] [--max-atoms N] [--overwrite]\n"
    "\n"
    "Closed 2-manifold mesh of the exact solvent-excluded surface of each input.\n"
    "\n"
    "options:\n"
    "  --probe R     probe radius in Angstrom (default %g)\n"
    "  --density D   mesh vertices per square Angstrom (default %g)\n"
    "  --[no-]surface-hydrogens  mesh every atom (default on); off: the heavy atoms\n"
    "                only, as `align --no-surface-hydrogens` builds its surface (no\n"
    "                effect on XYZR input: no elements)\n"
    "  --threads N   molecules meshed at once (default 0: one per core); the output is\n"
    "                the same for any N\n"
    "  --ply OUT     write the mesh as binary PLY (vertex x y z nx ny nz, face\n"
    "                vertex_indices); with several inputs OUT is a directory\n"
    "  --json OUT    write the JSON record ('-' for standard output)\n"
    "  --max-atoms N refuse a molecule of more atoms, hydrogens included (default\n"
    "                %zu: made for drug-sized molecules, as `surfalign` is)\n"
    "  --overwrite   replace output files that exist (by default a file that exists\n"
    "                stops the run before any work)\n"
    "\n"
    "exit status: 0 all records done, 1 some failed, 2 usage error or no readable input\n"
    "\n"
    "example:\n"
    "  surfalign-engine surface ../shared/data/ses_reference/molecules/aspirin.pqr \\\n"
    "      --ply aspirin.ply --json aspirin.json\n";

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

surfalign::SurfaceOptions surface_options(const Args& args) {
  surfalign::SurfaceOptions o;
  o.probe_radius = args.number("--probe", o.probe_radius);
  o.vertex_density = args.number("--density", o.vertex_density);
  check_options(o);
  return o;
}

}  // namespace

int cmd_surface(const std::vector<std::string>& argv) {
  const Args args(argv, {"--probe", "--density", "--threads", "--ply", "--json", "--max-atoms"},
                  {"--help", "--overwrite", "--surface-hydrogens", "--no-surface-hydrogens"});
  if (args.flag("--help")) {
    const surfalign::SurfaceOptions d;
    std::cout << formatted(kSurfaceHelp, d.probe_radius, d.vertex_density, surfalign::kDefaultMaxAtoms);
    return kOk;
  }
  usage_if_no_input(args, "surface");
  auto options = surface_options(args);
  const bool hydrogens = surface_hydrogens_option(args);
  const int threads = threads_option(args);
  const bool overwrite = check_run_outputs(args, {"--json"}, "--ply");
  Report report;
  const auto mols = read_inputs(args.positional(), max_atoms_option(args), &report);
  OutputFiles ply(args.text("--ply"), args.positional().size(), ".ply");
  for (const auto& path : ply.planned(names_of(mols)))
    check_output(path, overwrite, args.positional());
  const bool table = !args.has("--json");

  // A batch of molecules is meshed at once, one per thread (then each mesh on one
  // thread), and reported in input order.
  const size_t batch = surfalign::prepare_batch(threads);
  if (std::min(batch, mols.size()) > 1) options.threads = 1;
  for (size_t start = 0; start < mols.size(); start += batch) {
    const size_t n = std::min(batch, mols.size() - start);
    std::vector<surfalign::SurfaceMesh> meshes(n);
    std::vector<double> seconds(n);
    std::vector<std::string> failed(n);
    parallel_for(n, threads, [&](size_t k) {
      const auto& m = mols[start + k];
      try {
        const auto t0 = std::chrono::steady_clock::now();
        if (hydrogens) {
          meshes[k] = surfalign::ses_mesh(m.atoms.xyz, m.atoms.radius, options);
        } else {  // the atoms prepare() meshes heavy-only, by the one rule
          std::vector<Eigen::Vector3d> xyz;
          std::vector<double> radius;
          const std::vector<int32_t> index =
              surfalign::surface_atom_indices(elements_of(m.atoms), m.atoms.xyz, false);
          for (int32_t i : index) {
            xyz.push_back(m.atoms.xyz[static_cast<size_t>(i)]);
            radius.push_back(m.atoms.radius[static_cast<size_t>(i)]);
          }
          // the subset's atoms named, and a symmetric frame taken, by the file's order
          meshes[k] = surfalign::ses_mesh(xyz, radius, options, index);
        }
        seconds[k] = seconds_since(t0);
      } catch (const std::exception& e) {
        failed[k] = e.what();
        if (failed[k].empty()) failed[k] = "failed";
      }
    });
    for (size_t k = 0; k < n; ++k) {
      const auto& m = mols[start + k];
      const auto& s = meshes[k];
      try {
        if (!failed[k].empty()) throw std::runtime_error(failed[k]);
        const auto mesh_file = ply.next(m.name);
        if (mesh_file)
          write_atomically(*mesh_file, [&](const std::string& temp) {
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
            .set("seconds", seconds[k])
            .set("mesh_file", mesh_file ? Json(*mesh_file) : Json())
            .set("cavity_volume", s.cavity_volume)
            .set("max_abs_distance", s.max_abs_distance)
            .set("min_angle_deg", min_angle_summary(s.min_angles))
            .set("grid_spacing", s.grid_spacing);
        report.molecules.push(std::move(rec));
        if (table)
          std::printf("%-24s %5zu atoms  area %10.3f A^2  volume %10.3f A^3  %7zu vertices  %s  %.3f s\n",
                      m.name.c_str(), m.atoms.xyz.size(), s.area, s.volume, s.mesh.n_vertices(),
                      s.closed_manifold ? "closed" : "NOT closed", seconds[k]);
      } catch (const std::exception& e) {
        report.fail(m.source, m.index, m.name, one_line(m.source, e.what()));
      }
    }
  }
  const Json parameters = Json::object()
                              .set("probe_radius", options.probe_radius)
                              .set("vertex_density", options.vertex_density)
                              .set("surface_hydrogens", hydrogens);
  return finish(report, parameters, mols.size(), args.text("--json"));
}

}  // namespace surfalign::cli
