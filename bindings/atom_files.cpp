// Bindings of the engine's reading of PQR and XYZR lines (surfalign/atom_files.hpp), so
// that the Python package reads those files by the rule the native executable reads
// them by. A malformed line raises ValueError saying what is wrong; the caller names
// the file and line.
#include "bindings.hpp"

#include "surfalign/atom_files.hpp"

#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

namespace surfalign::bindings {

namespace {

nb::tuple xyz_of(const Eigen::Vector3d& p) { return nb::make_tuple(p.x(), p.y(), p.z()); }

}  // namespace

void add_atom_files(nb::module_& m) {
  nb::class_<PqrAtom>(m, "PqrAtom", "One atom record of a PQR file.")
      .def_prop_ro("xyz", [](const PqrAtom& a) { return xyz_of(a.xyz); }, "(x, y, z) in Å.")
      .def_ro("charge", &PqrAtom::charge)
      .def_ro("radius", &PqrAtom::radius)
      .def_ro("name", &PqrAtom::name, "The atom name, as the file spells it.");
  nb::class_<XyzrAtom>(m, "XyzrAtom", "One atom of an XYZR file.")
      .def_prop_ro("xyz", [](const XyzrAtom& a) { return xyz_of(a.xyz); }, "(x, y, z) in Å.")
      .def_ro("radius", &XyzrAtom::radius);
  m.def("pqr_atom", &pqr_atom, nb::arg("line"),
        "The PqrAtom of one line of a PQR file, None for a line that is no ATOM or HETATM\n"
        "record; ValueError saying what is wrong for a record that cannot be read.");
  m.def("xyzr_atom", &xyzr_atom, nb::arg("line"),
        "The XyzrAtom of one line of an XYZR file, None for a blank line or a comment;\n"
        "ValueError saying what is wrong for one that is not four numbers.");
}

}  // namespace surfalign::bindings
