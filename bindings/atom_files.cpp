// Bindings of the engine's reading of PQR and XYZR lines (surfalign/atom_files.hpp), so
// that the Python package reads those files by the rule the native executable reads
// them by, and of the rules a record of any format is refused by (surfalign/validate.hpp:
// a coordinate that is not finite, atoms on top of each other, too many atoms). A malformed line raises ValueError saying
// what is wrong; the caller names the file and line.
#include "bindings.hpp"

#include "surfalign/atom_files.hpp"
#include "surfalign/validate.hpp"

#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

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

  m.attr("MIN_ATOM_DISTANCE") = kMinAtomDistance;
  m.attr("DEFAULT_MAX_ATOMS") = kDefaultMaxAtoms;
  nb::class_<AtomsProblem>(m, "AtomsProblem", "What refuses a record's atoms.")
      .def_ro("atom", &AtomsProblem::atom, "0-based index of the atom it names")
      .def_ro("message", &AtomsProblem::message, "the one line that refuses the record");
  m.def(
      "atoms_problem",
      [](const CoordsIn& xyz, const std::vector<std::string>& elements) {
        return atoms_problem(to_points(xyz), elements);
      },
      nb::arg("xyz"), nb::arg("elements") = std::vector<std::string>(),
      "What refuses a record's atoms, as AtomsProblem, or None; both front ends' rule, in\n"
      "its order (surfalign/validate.hpp): a coordinate that is not finite, then two atoms\n"
      "closer than MIN_ATOM_DISTANCE (one atom given twice). elements name the atoms in the\n"
      "message (\"X\": the number alone).");
  m.def("too_many_atoms", &too_many_atoms, nb::arg("n_atoms"), nb::arg("max_atoms"),
        nb::arg("limit"), nb::arg("option"),
        "The message that refuses a record of n_atoms atoms (hydrogens included) when there\n"
        "are more than max_atoms, else \"\"; limit and option: the caller's spelling of the\n"
        "option with the value and alone (\"max_atoms=1000\", \"max_atoms\").");
}

}  // namespace surfalign::bindings
