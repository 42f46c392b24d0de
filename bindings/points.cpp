// Bindings of the points stage: uniform surface points, the farthest-point baseline and
// the nearest-neighbour statistics both are judged by.
#include "bindings.hpp"

#include "surfalign/points.hpp"

#include <nanobind/stl/string.h>

namespace surfalign::bindings {

namespace {

using FacesIn = nb::ndarray<const int32_t, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using IndexIn = nb::ndarray<const int32_t, nb::shape<-1>, nb::c_contig, nb::device::cpu>;

TriMesh mesh_of(const CoordsIn& vertices, const FacesIn& faces) {
  if (vertices.shape(0) == 0 || faces.shape(0) == 0)
    throw std::invalid_argument("the surface mesh is empty");
  std::vector<double> v(vertices.data(), vertices.data() + 3 * vertices.shape(0));
  for (double x : v)
    if (!std::isfinite(x))
      throw std::invalid_argument("the surface mesh has a vertex with non-finite coordinates");
  std::vector<int32_t> f(faces.data(), faces.data() + 3 * faces.shape(0));
  return from_arrays(v, f);  // checks the indices and that the faces form a 2-manifold
}

std::vector<double> flat(const std::vector<Eigen::Vector3d>& x) {
  std::vector<double> out(3 * x.size());
  for (size_t i = 0; i < x.size(); ++i)
    for (int k = 0; k < 3; ++k) out[3 * i + k] = x[i][k];
  return out;
}

PointInit init_of(const std::string& name) {
  if (name == "metis") return PointInit::metis;
  if (name == "farthest_point") return PointInit::farthest_point;
  throw std::invalid_argument("init must be 'metis' or 'farthest_point', not '" + name + "'");
}

std::string init_name(PointInit init) {
  return init == PointInit::metis ? "metis" : "farthest_point";
}

// uniform_points' keyword options with their defaults, PointOptions' (points.hpp, the one
// place they are set): what the binding's signature takes and what points_defaults()
// gives Python to check a caller's options against.
nb::dict points_defaults(const PointOptions& d) {
  nb::dict out;
  out["spacing"] = d.spacing;
  out["point_density"] = d.point_density;
  out["max_iterations"] = d.max_iterations;
  out["seed"] = d.seed;
  out["tolerance"] = d.tolerance;
  out["over_relaxation"] = d.over_relaxation;
  out["init"] = init_name(d.init);
  return out;
}

nb::dict points_to_dict(SurfacePoints&& p) {
  const size_t n = p.positions.size(), nf = p.patch.size();
  nb::dict d;
  d["positions"] = to_numpy(flat(p.positions), {n, 3});
  d["normals"] = to_numpy(flat(p.normals), {n, 3});
  d["cell_area"] = to_numpy(std::move(p.cell_area), {n});
  d["triangle"] = to_numpy(std::move(p.triangle), {n});
  d["nearest_atom"] = to_numpy(std::move(p.nearest_atom), {n});
  d["patch"] = to_numpy(std::move(p.patch), {nf});
  d["cell"] = to_numpy(std::move(p.cell), {nf});
  d["n_points"] = n;
  d["area"] = p.area;
  d["iterations"] = p.iterations;
  d["converged"] = p.converged;
  d["last_step_rms"] = p.last_step_rms;
  d["nn_distance_mean_initial"] = p.nn_distance_mean_initial;
  d["nn_distance_cv_initial"] = p.nn_distance_cv_initial;
  d["nn_distance_mean"] = p.nn_distance_mean;
  d["nn_distance_cv"] = p.nn_distance_cv;
  nb::dict s;
  s["setup"] = p.seconds.setup;
  s["partition"] = p.seconds.partition;
  s["projection"] = p.seconds.projection;
  s["relaxation"] = p.seconds.relaxation;
  d["seconds"] = s;
  return d;
}

}  // namespace

void add_points(nb::module_& m) {
  const PointOptions defaults;
  m.def(
      "uniform_points",
      [](const CoordsIn& vertices, const FacesIn& faces, const IndexIn& nearest_atom,
         double spacing, double point_density, int max_iterations, int seed, double tolerance,
         double over_relaxation, const std::string& init) {
        if (nearest_atom.shape(0) != 0 && nearest_atom.shape(0) != vertices.shape(0))
          throw std::invalid_argument("nearest_atom needs one entry per vertex (or none)");
        PointOptions o;
        o.spacing = spacing;
        o.point_density = point_density;
        o.max_iterations = max_iterations;
        o.seed = seed;
        o.tolerance = tolerance;
        o.over_relaxation = over_relaxation;
        o.init = init_of(init);
        std::vector<int32_t> atoms(nearest_atom.data(), nearest_atom.data() + nearest_atom.shape(0));
        SurfacePoints p;
        {
          nb::gil_scoped_release release;
          p = uniform_points(mesh_of(vertices, faces), atoms, o);
        }
        return points_to_dict(std::move(p));
      },
      nb::arg("vertices"), nb::arg("faces"), nb::arg("nearest_atom"),
      nb::arg("spacing") = defaults.spacing, nb::arg("point_density") = defaults.point_density,
      nb::arg("max_iterations") = defaults.max_iterations, nb::arg("seed") = defaults.seed,
      nb::arg("tolerance") = defaults.tolerance,
      nb::arg("over_relaxation") = defaults.over_relaxation,
      nb::arg("init") = init_name(defaults.init),
      "N = round(area * density) points spread uniformly over a closed triangle mesh\n"
      "(Baum & Hege 2006): METIS patches, projected barycentres, Lloyd relaxation with\n"
      "geodesic Voronoi cells. nearest_atom: per vertex, or empty. Returns a dict of\n"
      "arrays (positions, normals, cell_area, triangle, nearest_atom; patch and cell per\n"
      "face) and figures (iterations, converged, nn_distance_mean/cv before (_initial)\n"
      "and after relaxation, seconds per step).");

  m.def("points_defaults", [defaults] { return points_defaults(defaults); },
        "uniform_points' keyword options and their defaults (PointOptions, points.hpp).");

  m.def(
      "farthest_point_sample",
      [](const CoordsIn& vertices, const FacesIn& faces, int n, bool geodesic) {
        std::vector<int32_t> idx;
        {
          nb::gil_scoped_release release;
          idx = farthest_point_sample(mesh_of(vertices, faces), n, geodesic);
        }
        std::vector<Eigen::Vector3d> x(idx.size());
        for (size_t i = 0; i < idx.size(); ++i)
          for (int k = 0; k < 3; ++k) x[i][k] = vertices.data()[3 * static_cast<size_t>(idx[i]) + k];
        const NnDistanceStats s = nn_distance_stats(x);
        nb::dict d;
        const size_t k = idx.size();
        d["vertex"] = to_numpy(std::move(idx), {k});
        d["positions"] = to_numpy(flat(x), {k, 3});
        d["nn_distance_mean"] = s.mean;
        d["nn_distance_cv"] = s.cv;
        return d;
      },
      nb::arg("vertices"), nb::arg("faces"), nb::arg("n"), nb::arg("geodesic") = true,
      "Farthest-point sample of n mesh vertices, the baseline for uniform_points: from\n"
      "the vertex farthest from the area centroid, each next vertex the farthest from\n"
      "those taken, by shortest paths along mesh edges (geodesic) or straight lines.\n"
      "Returns a dict: vertex (indices), positions, nn_distance_mean, nn_distance_cv.");

  m.def(
      "nn_distance_stats",
      [](const CoordsIn& points) {
        const NnDistanceStats s = nn_distance_stats(to_points(points));
        nb::dict d;
        d["mean"] = s.mean;
        d["cv"] = s.cv;
        return d;
      },
      nb::arg("points"),
      "Euclidean nearest-neighbour distance of each point to the others: mean (Å) and\n"
      "coefficient of variation (population std / mean).");
}

}  // namespace surfalign::bindings
