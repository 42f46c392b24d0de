// Bindings of the preparation (stages 1-3 in one call) and the properties stage's
// rules. SurfaceDescriptor and PreparedSurface are bound as classes whose arrays are
// read-only NumPy views onto the C++ vectors (no copy; the view keeps its owner alive);
// a PreparedSurface pickles as the bytes of its fields.
#include "bindings.hpp"

#include "surfalign/prepare.hpp"
#include "surfalign/properties.hpp"
#include "surfalign/validate.hpp"

#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cstring>

namespace surfalign::bindings {

namespace {

using IntsIn = nb::ndarray<const int32_t, nb::shape<-1>, nb::c_contig, nb::device::cpu>;

template <typename T>
using View = nb::ndarray<nb::numpy, const T>;

View<double> view(const std::vector<Eigen::Vector3d>& v, nb::handle owner) {
  static_assert(sizeof(Eigen::Vector3d) == 3 * sizeof(double), "Vector3d is 3 packed doubles");
  return View<double>(v.empty() ? nullptr : v.data()->data(), {v.size(), 3}, owner);
}
template <typename T>
View<T> view(const std::vector<T>& v, nb::handle owner) {
  return View<T>(v.data(), {v.size()}, owner);
}
template <typename T>
View<T> view3(const std::vector<T>& v, nb::handle owner) {  // flat x y z ... as (n, 3)
  return View<T>(v.data(), {v.size() / 3, 3}, owner);
}

// Reads keyword options through the engine's option table.
PrepareOptions options_of(const nb::kwargs& kw) {
  return options_from_kwargs<PrepareOptions>(kw, prepare_option_fields(), "preparation");
}

nb::dict options_to_dict(const PrepareOptions& o) { return options_as_dict(o, prepare_option_fields()); }

nb::dict stage_dict(const PrepareTimings& t) {
  nb::dict d;
  d["surface"] = t.surface;
  d["points"] = t.points;
  d["properties"] = t.properties;
  return d;
}

MoleculeAtoms atoms_of(const CoordsIn& xyz, const VectorIn& radii,
                       const std::vector<std::string>& elements, const IntsIn& atom_class,
                       const VectorIn& charges, const VectorIn& logp) {
  MoleculeAtoms a;
  a.xyz = to_points(xyz);
  a.radii = to_vector(radii);
  a.elements = elements;
  a.atom_class.assign(atom_class.data(), atom_class.data() + atom_class.shape(0));
  a.charges = to_vector(charges);
  a.logp = to_vector(logp);
  return a;
}

// Pickling: every field of a PreparedSurface once, in one order, for writing and reading.
struct Writer {
  std::string out;
  template <typename T>
  void raw(const T* p, size_t n) { out.append(reinterpret_cast<const char*>(p), n * sizeof(T)); }
  template <typename T>
  void operator()(T& x) { raw(&x, 1); }
  template <typename T>
  void operator()(std::vector<T>& v) {
    uint64_t n = v.size();
    raw(&n, 1);
    raw(v.data(), v.size());
  }
  void operator()(std::string& s) {
    uint64_t n = s.size();
    raw(&n, 1);
    raw(s.data(), s.size());
  }
};
struct Reader {
  const char* p;
  const char* end;
  void take(void* dst, size_t bytes) {
    if (static_cast<size_t>(end - p) < bytes) throw std::invalid_argument("truncated PreparedSurface state");
    std::memcpy(dst, p, bytes);
    p += bytes;
  }
  template <typename T>
  void operator()(T& x) { take(&x, sizeof(T)); }
  template <typename T>
  void operator()(std::vector<T>& v) {
    uint64_t n = 0;
    take(&n, sizeof n);
    if (n > static_cast<uint64_t>(end - p) / sizeof(T)) throw std::invalid_argument("truncated PreparedSurface state");
    v.resize(n);
    take(v.data(), n * sizeof(T));
  }
  void operator()(std::string& s) {
    std::vector<char> c;
    (*this)(c);
    s.assign(c.begin(), c.end());
  }
};
// 2: cpu_seconds; 3: surface_atoms; 4: the surface built from the atoms in canonical
// order (the layout is 3's, but every molecule's points changed: a state of 3, or a
// library of them, mixed with this build's preparations would compare two samplings)
constexpr uint32_t kStateVersion = 4;

template <typename F>
void visit(PreparedSurface& s, F& f) {
  SurfaceDescriptor& d = s.descriptor;
  f(d.points), f(d.normals), f(d.point_class), f(d.potential), f(d.lipophilicity);
  f(d.shape_index), f(d.atom_xyz), f(d.atom_type), f(d.ses_atoms), f(d.ses_radii);
  f(d.probe_radius), f(d.point_area), f(d.fingerprint);
  f(s.nearest_atom), f(s.triangle), f(s.heavy_atoms), f(s.surface_atoms), f(s.atom_class);
  f(s.mesh.vertices), f(s.mesh.normals), f(s.mesh.faces), f(s.mesh_nearest_atom), f(s.min_angles);
  f(s.area), f(s.volume), f(s.cavity_volume), f(s.grid_spacing), f(s.max_abs_distance);
  f(s.components), f(s.cavities), f(s.closed_manifold);
  f(s.iterations), f(s.converged), f(s.nn_distance_mean), f(s.nn_distance_cv), f(s.nn_distance_cv_initial);
  f(s.seconds.surface), f(s.seconds.points), f(s.seconds.properties);
  f(s.cpu_seconds.surface), f(s.cpu_seconds.points), f(s.cpu_seconds.properties);
}

}  // namespace

void add_prepare(nb::module_& m) {
  nb::class_<SurfaceDescriptor>(
      m, "SurfaceDescriptor",
      "What the matcher compares of one molecule (surfalign/alignment.hpp); read-only views.")
      .def_prop_ro("points", [](nb::handle self) { return view(nb::cast<const SurfaceDescriptor&>(self).points, self); })
      .def_prop_ro("normals", [](nb::handle self) { return view(nb::cast<const SurfaceDescriptor&>(self).normals, self); })
      .def_prop_ro("point_class", [](nb::handle self) { return view(nb::cast<const SurfaceDescriptor&>(self).point_class, self); })
      .def_prop_ro("potential", [](nb::handle self) { return view(nb::cast<const SurfaceDescriptor&>(self).potential, self); })
      .def_prop_ro("lipophilicity", [](nb::handle self) { return view(nb::cast<const SurfaceDescriptor&>(self).lipophilicity, self); })
      .def_prop_ro("shape_index", [](nb::handle self) { return view(nb::cast<const SurfaceDescriptor&>(self).shape_index, self); })
      .def_prop_ro("atom_xyz", [](nb::handle self) { return view(nb::cast<const SurfaceDescriptor&>(self).atom_xyz, self); })
      .def_prop_ro("atom_type", [](nb::handle self) { return view(nb::cast<const SurfaceDescriptor&>(self).atom_type, self); })
      .def_prop_ro("ses_atoms", [](nb::handle self) { return view(nb::cast<const SurfaceDescriptor&>(self).ses_atoms, self); })
      .def_prop_ro("ses_radii", [](nb::handle self) { return view(nb::cast<const SurfaceDescriptor&>(self).ses_radii, self); })
      .def_prop_ro("point_area", [](nb::handle self) { return view(nb::cast<const SurfaceDescriptor&>(self).point_area, self); })
      .def_ro("probe_radius", &SurfaceDescriptor::probe_radius)
      .def_ro("fingerprint", &SurfaceDescriptor::fingerprint);

  auto self_of = [](nb::handle self) -> const PreparedSurface& { return nb::cast<const PreparedSurface&>(self); };
  nb::class_<PreparedSurface>(
      m, "PreparedSurface",
      "A molecule's SES mesh, uniform points and their properties (surfalign/prepare.hpp);\n"
      "arrays are read-only views; it pickles.")
      .def_prop_ro("descriptor", [](nb::handle self) -> const SurfaceDescriptor& {
        return nb::cast<const PreparedSurface&>(self).descriptor; }, nb::rv_policy::reference_internal)
      .def_prop_ro("nearest_atom", [self_of](nb::handle self) { return view(self_of(self).nearest_atom, self); })
      .def_prop_ro("triangle", [self_of](nb::handle self) { return view(self_of(self).triangle, self); })
      .def_prop_ro("heavy_atoms", [self_of](nb::handle self) { return view(self_of(self).heavy_atoms, self); })
      .def_prop_ro("surface_atoms", [self_of](nb::handle self) { return view(self_of(self).surface_atoms, self); },
                   "Per descriptor.ses_atoms, its index in the atoms.")
      .def_prop_ro("atom_class", [self_of](nb::handle self) { return view(self_of(self).atom_class, self); })
      .def_prop_ro("vertices", [self_of](nb::handle self) { return view3(self_of(self).mesh.vertices, self); })
      .def_prop_ro("vertex_normals", [self_of](nb::handle self) { return view3(self_of(self).mesh.normals, self); })
      .def_prop_ro("faces", [self_of](nb::handle self) { return view3(self_of(self).mesh.faces, self); })
      .def_prop_ro("mesh_nearest_atom", [self_of](nb::handle self) { return view(self_of(self).mesh_nearest_atom, self); })
      .def_prop_ro("min_angles", [self_of](nb::handle self) { return view(self_of(self).min_angles, self); })
      .def_ro("area", &PreparedSurface::area)
      .def_ro("volume", &PreparedSurface::volume)
      .def_ro("cavity_volume", &PreparedSurface::cavity_volume)
      .def_ro("grid_spacing", &PreparedSurface::grid_spacing)
      .def_ro("max_abs_distance", &PreparedSurface::max_abs_distance)
      .def_ro("components", &PreparedSurface::components)
      .def_ro("cavities", &PreparedSurface::cavities)
      .def_ro("closed_manifold", &PreparedSurface::closed_manifold)
      .def_ro("iterations", &PreparedSurface::iterations)
      .def_ro("converged", &PreparedSurface::converged)
      .def_ro("nn_distance_mean", &PreparedSurface::nn_distance_mean)
      .def_ro("nn_distance_cv", &PreparedSurface::nn_distance_cv)
      .def_ro("nn_distance_cv_initial", &PreparedSurface::nn_distance_cv_initial)
      .def_prop_ro("seconds", [](const PreparedSurface& s) { return stage_dict(s.seconds); },
                   "Wall seconds per stage: surface, points, properties.")
      .def_prop_ro("cpu_seconds", [](const PreparedSurface& s) { return stage_dict(s.cpu_seconds); },
                   "CPU seconds per stage of the thread that prepared it (all of the work with "
                   "threads=1, as prepare_many gives each molecule when it runs several at once).")
      .def("__getstate__", [](const PreparedSurface& s) {
        Writer w;
        uint32_t version = kStateVersion;
        w(version);
        visit(const_cast<PreparedSurface&>(s), w);  // the writer only reads
        return nb::bytes(w.out.data(), w.out.size());
      })
      .def("__setstate__", [](PreparedSurface& s, const nb::bytes& state) {
        new (&s) PreparedSurface();
        Reader r{static_cast<const char*>(state.data()), static_cast<const char*>(state.data()) + state.size()};
        uint32_t version = 0;
        r(version);
        // The layout or the sampling changes within a release (3 added surface_atoms, 4
        // the canonical atom order), so the version number alone would not say why a
        // pickle of the same surfalign is refused.
        if (version != kStateVersion)
          throw std::invalid_argument(
              "a PreparedSurface pickled with state version " + std::to_string(version) +
              ", this surfalign (" SURFALIGN_VERSION ") reads version " +
              std::to_string(kStateVersion) + ": prepare the molecule again");
        visit(s, r);
      });

  m.def(
      "prepare",
      [](const CoordsIn& xyz, const VectorIn& radii, const std::vector<std::string>& elements,
         const IntsIn& atom_class, const VectorIn& charges, const VectorIn& logp,
         const nb::kwargs& kw) {
        const PrepareOptions o = options_of(kw);
        MoleculeAtoms a = atoms_of(xyz, radii, elements, atom_class, charges, logp);
        nb::gil_scoped_release release;
        return prepare(a, o);
      },
      nb::arg("xyz"), nb::arg("radii"), nb::arg("elements"), nb::arg("atom_class"),
      nb::arg("charges"), nb::arg("logp"), nb::arg("options"),
      "Mesh, points and properties of one molecule (a PreparedSurface). Per atom: xyz (n, 3),\n"
      "radii (n,), elements (list of n symbols, 'X' unknown, or []), atom_class (n,) int32\n"
      "PointClass bits, charges (n,), logp (n,) (each may be empty: 0). Options: keywords\n"
      "named as in prepare_defaults().");

  m.def(
      "prepare_many",
      [](const nb::list& molecules, const nb::kwargs& kw) {
        const PrepareOptions o = options_of(kw);
        std::vector<MoleculeAtoms> all;
        all.reserve(nb::len(molecules));
        for (nb::handle h : molecules) {
          nb::tuple t = nb::cast<nb::tuple>(h);
          if (nb::len(t) != 6)
            throw std::invalid_argument("prepare_many takes (xyz, radii, elements, atom_class, charges, logp) tuples");
          all.push_back(atoms_of(nb::cast<CoordsIn>(t[0]), nb::cast<VectorIn>(t[1]),
                                 nb::cast<std::vector<std::string>>(t[2]), nb::cast<IntsIn>(t[3]),
                                 nb::cast<VectorIn>(t[4]), nb::cast<VectorIn>(t[5])));
        }
        std::vector<PrepareResult> results;
        {
          nb::gil_scoped_release release;
          results = prepare_many(all, o);
        }
        nb::list out;
        for (PrepareResult& r : results) {
          if (r.error.empty()) {
            out.append(nb::cast(std::move(r.surface)));
          } else {
            nb::handle type = r.invalid_input ? PyExc_ValueError : PyExc_RuntimeError;
            out.append(type(r.error.c_str()));
          }
        }
        return out;
      },
      nb::arg("molecules"), nb::arg("options"),
      "prepare() of many molecules, `threads` at once with the GIL released; each item is\n"
      "a tuple of prepare()'s six per-atom arguments. Returns one PreparedSurface per\n"
      "molecule, or the ValueError/RuntimeError instance of one that failed. The result\n"
      "does not depend on the thread count.");

  m.def("prepare_defaults", [] { return options_to_dict(PrepareOptions{}); },
        "The preparation options and their defaults, by name.");
  m.def("prepare_option_help", [] {
    nb::dict d;
    for (const PrepareOptionField& f : prepare_option_fields()) d[f.name] = f.help;
    return d;
  }, "One line of help per preparation option.");
  m.def("fingerprint", [](const nb::kwargs& kw) { return fingerprint(options_of(kw)); },
        "The fingerprint a surface prepared with these options carries.");
  m.def("thread_count", nb::overload_cast<long long>(&thread_count), nb::arg("threads"),
        "The threads a `threads` option means: itself when > 0, else one per core.");
  m.def("prepare_batch", &prepare_batch, nb::arg("threads"),
        "Molecules a front end hands to prepare_many at once: the rule of surfalign/prepare.hpp.");
  m.def("atom_typings", &atom_typings, "The heavy-atom typings of the starts.");
  m.def("halogens", &halogens,
        "The halogens (apolar like carbon): the rule of surfalign/properties.hpp.");
  m.def("polar_hydrogen_parents", &polar_hydrogen_parents,
        "The heavy atoms whose hydrogens are polar H: the rule of surfalign/properties.hpp.");
  m.def("element_from_atom_name", &element_from_atom_name, nb::arg("atom_name"),
        "The element a PQR/PDB atom name spells ('X' if none): the rule of surfalign/properties.hpp.");
  m.def(
      "surface_atom_indices",
      [](const std::vector<std::string>& elements, const CoordsIn& xyz, bool surface_hydrogens) {
        std::vector<int32_t> index = surface_atom_indices(elements, to_points(xyz), surface_hydrogens);
        const size_t n = index.size();
        return to_numpy(std::move(index), {n});
      },
      nb::arg("elements"), nb::arg("xyz"), nb::arg("surface_hydrogens"),
      "(m,) int32: the atoms prepare() builds the SES from (all, or with\n"
      "surface_hydrogens=False all but the H bonded to a heavy atom), by input index.");
  m.def(
      "bonded_heavy_atoms",
      [](const std::vector<std::string>& elements, const CoordsIn& xyz) {
        std::vector<int32_t> parent = bonded_heavy_atoms(elements, to_points(xyz));
        const size_t n = parent.size();
        return to_numpy(std::move(parent), {n});
      },
      nb::arg("elements"), nb::arg("xyz"),
      "Per atom, the heavy atom an H is bonded to (-1: a heavy atom, or an H bonded to none),\n"
      "by distance alone: the bonded-H rule of surfalign/properties.hpp (kBondedHydrogen).");
  m.def(
      "element_chemistry",
      [](const std::vector<std::string>& elements, const CoordsIn& xyz) {
        ElementChemistry c = element_chemistry(elements, to_points(xyz));
        const size_t n = c.logp.size();
        return nb::make_tuple(to_numpy(std::move(c.atom_class), {n}), to_numpy(std::move(c.logp), {n}));
      },
      nb::arg("elements"), nb::arg("xyz"),
      "(atom_class, logp) of atoms known by element and position only (PQR, XYZR).");
  m.def(
      "heavy_atom_types",
      [](const std::vector<std::string>& elements, const IntsIn& atom_class, const std::string& typing) {
        std::vector<int32_t> heavy, types;
        heavy_atom_types(elements, std::vector<int32_t>(atom_class.data(), atom_class.data() + atom_class.shape(0)),
                         typing, &heavy, &types);
        const size_t n = heavy.size();
        return nb::make_tuple(to_numpy(std::move(heavy), {n}), to_numpy(std::move(types), {n}));
      },
      nb::arg("elements"), nb::arg("atom_class"), nb::arg("typing") = PrepareOptions{}.atom_typing,
      "(indices of the heavy atoms, their int32 codes) under one of atom_typings().");
  m.def(
      "shape_index",
      [](const CoordsIn& points, const CoordsIn& normals, const CoordsIn& sample_xyz,
         const CoordsIn& sample_normals, double radius) {
        std::vector<double> s = shape_index(to_points(points), to_points(normals), to_points(sample_xyz),
                                            to_points(sample_normals), radius);
        const size_t n = s.size();
        return to_numpy(std::move(s), {n});
      },
      nb::arg("points"), nb::arg("normals"), nb::arg("sample_xyz"), nb::arg("sample_normals"),
      nb::arg("radius") = PrepareOptions{}.curvature_radius,
      "Shape index at each point (+1 cap, 0 saddle, -1 cup) from the samples' normals within radius.");
}

}  // namespace surfalign::bindings
