// Bindings of the surface stage: the exact SES distance and the SES mesh.
#include "bindings.hpp"

#include "surfalign/ses.hpp"
#include "surfalign/surface.hpp"
#include "surfalign/validate.hpp"

#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

namespace surfalign::bindings {

namespace {

// The exact SES of atoms given as arrays, built from them in canonical_atom_order, as
// prepare() builds its own: what these functions answer is then prepare()'s to the
// bit, whatever order the atoms come in (they answer no atom indices to map back).
SesDistance ses_of(const CoordsIn& xyz, const VectorIn& radii, double probe_radius) {
  if (xyz.shape(0) != radii.shape(0)) throw std::invalid_argument("coordinates and radii differ in length");
  const std::vector<Eigen::Vector3d> c = to_points(xyz);
  const std::vector<double> r = to_vector(radii);
  validate_atoms(c, r, probe_radius);  // named in the order given, before any sort
  std::vector<Eigen::Vector3d> cs;
  std::vector<double> rs;
  for (int32_t i : canonical_atom_order(c, r)) {
    cs.push_back(c[static_cast<size_t>(i)]);
    rs.push_back(r[static_cast<size_t>(i)]);
  }
  return SesDistance(cs, rs, probe_radius);
}

nb::dict mesh_to_dict(SurfaceMesh&& s) {
  MeshArrays a = to_arrays(s.mesh);
  const size_t nv = a.vertices.size() / 3, nf = a.faces.size() / 3;
  nb::dict d;
  d["vertices"] = to_numpy(std::move(a.vertices), {nv, 3});
  d["normals"] = to_numpy(std::move(a.normals), {nv, 3});
  d["faces"] = to_numpy(std::move(a.faces), {nf, 3});
  const size_t na = s.nearest_atom.size();
  d["nearest_atom"] = to_numpy(std::move(s.nearest_atom), {na});
  const size_t nm = s.min_angles.size();
  d["min_angles"] = to_numpy(std::move(s.min_angles), {nm});
  d["area"] = s.area;
  d["volume"] = s.volume;
  d["components"] = s.components;
  d["cavities"] = s.cavities;
  d["cavity_volume"] = s.cavity_volume;
  d["closed_manifold"] = s.closed_manifold;
  d["grid_spacing"] = s.grid_spacing;
  d["max_abs_distance"] = s.max_abs_distance;
  nb::dict t;  // wall seconds per step, as points' "seconds"
  t["grid"] = s.seconds_grid;
  t["polygonise"] = s.seconds_polygonise;
  t["remesh"] = s.seconds_remesh;
  t["finish"] = s.seconds_finish;
  d["seconds"] = t;
  return d;
}

}  // namespace

void add_surface(nb::module_& m) {
  const SurfaceOptions defaults;  // the engine's, documented in surface.hpp
  m.def(
      "ses_mesh",
      [](const CoordsIn& xyz, const VectorIn& radii, double probe_radius, double vertex_density,
         int remesh_iterations, bool unbias, double max_offset, int threads,
         const std::vector<int32_t>& input_index) {
        if (xyz.shape(0) != radii.shape(0))
          throw std::invalid_argument("coordinates and radii differ in length");
        SurfaceOptions o;
        o.probe_radius = probe_radius;
        o.vertex_density = vertex_density;
        o.remesh_iterations = remesh_iterations;
        o.unbias = unbias;
        o.max_offset = max_offset;
        o.threads = threads;
        auto pts = to_points(xyz);
        auto r = to_vector(radii);
        SurfaceMesh s;
        {
          nb::gil_scoped_release release;
          s = ses_mesh(pts, r, o, input_index);
        }
        return mesh_to_dict(std::move(s));
      },
      nb::arg("xyz"), nb::arg("radii"), nb::arg("probe_radius") = defaults.probe_radius,
      nb::arg("vertex_density") = defaults.vertex_density,
      nb::arg("remesh_iterations") = defaults.remesh_iterations, nb::arg("unbias") = defaults.unbias,
      nb::arg("max_offset") = defaults.max_offset, nb::arg("threads") = defaults.threads,
      nb::arg("input_index") = std::vector<int32_t>{},
      "Closed 2-manifold mesh of the exact solvent-excluded surface; returns a dict of\n"
      "arrays (vertices, normals, faces, nearest_atom, min_angles) and figures.\n"
      "threads: 0 = one per core; the mesh does not depend on it. input_index: each\n"
      "atom's index in the caller's molecule when these are some of its atoms or in\n"
      "another order (surfalign/surface.hpp): an atom refused is named by it.");

  m.def("surface_defaults", [defaults]() {
    nb::dict d;
    d["probe_radius"] = defaults.probe_radius;
    d["vertex_density"] = defaults.vertex_density;
    d["remesh_iterations"] = defaults.remesh_iterations;
    d["unbias"] = defaults.unbias;
    d["max_offset"] = defaults.max_offset;
    d["threads"] = defaults.threads;
    return d;
  }, "ses_mesh's keyword options and their defaults (SurfaceOptions, surface.hpp).");

  m.def(
      "ses_signed_distance",
      [](const CoordsIn& xyz, const VectorIn& radii, double probe_radius, const CoordsIn& points) {
        const SesDistance f = ses_of(xyz, radii, probe_radius);
        std::vector<double> out(points.shape(0));
        const double* p = points.data();
        for (size_t i = 0; i < out.size(); ++i)
          out[i] = f.signed_distance({p[3 * i], p[3 * i + 1], p[3 * i + 2]});
        return to_numpy(std::move(out), {out.size()});
      },
      nb::arg("xyz"), nb::arg("radii"), nb::arg("probe_radius"), nb::arg("points"),
      "Exact SES signed distance at each point (> 0 solvent side, < 0 inside).");

  m.def(
      "ses_project",
      [](const CoordsIn& xyz, const VectorIn& radii, double probe_radius, const CoordsIn& points) {
        const SesDistance f = ses_of(xyz, radii, probe_radius);
        const size_t n = points.shape(0);
        std::vector<double> pos(3 * n), nrm(3 * n);
        std::vector<uint8_t> ok(n);
        const double* p = points.data();
        for (size_t i = 0; i < n; ++i) {
          Eigen::Vector3d x(p[3 * i], p[3 * i + 1], p[3 * i + 2]), on = x, nn(0, 0, 0);
          ok[i] = f.project(x, &on, &nn);
          for (int k = 0; k < 3; ++k) {
            pos[3 * i + k] = ok[i] ? on[k] : x[k];
            nrm[3 * i + k] = nn[k];
          }
        }
        nb::dict d;
        d["positions"] = to_numpy(std::move(pos), {n, 3});
        d["normals"] = to_numpy(std::move(nrm), {n, 3});
        d["projected"] = to_numpy(std::move(ok), {n});
        return d;
      },
      nb::arg("xyz"), nb::arg("radii"), nb::arg("probe_radius"), nb::arg("points"),
      "Nearest point of the exact SES to each point and the outward normal there;\n"
      "'projected' is false where it is not unique (a cusp): the point is kept.");

  m.def(
      "write_ply",
      [](const std::string& path, const CoordsIn& vertices, const CoordsIn& normals,
         nb::ndarray<const int32_t, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu> faces,
         nb::ndarray<const uint8_t, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu> colors) {
        MeshArrays a;
        a.vertices.assign(vertices.data(), vertices.data() + 3 * vertices.shape(0));
        a.normals.assign(normals.data(), normals.data() + 3 * normals.shape(0));
        a.faces.assign(faces.data(), faces.data() + 3 * faces.shape(0));
        std::vector<uint8_t> c(colors.data(), colors.data() + 3 * colors.shape(0));
        write_ply(path, a, c);
      },
      nb::arg("path"), nb::arg("vertices"), nb::arg("normals"), nb::arg("faces"),
      nb::arg("colors"),
      "Binary PLY: vertex x y z nx ny nz [red green blue], face vertex_indices.");
}

}  // namespace surfalign::bindings
