#include "prepare.hpp"

#include "command.hpp"

#include "surfalign/properties.hpp"

#include <algorithm>

namespace surfalign::cli {

std::string chemistry_help() {
  return formatted(
      "Chemistry from the file alone (the rules of surfalign/properties.hpp, the same as\n"
      "the Python `surfalign` applies to PQR and XYZR files): the element from the PQR atom\n"
      "name (leading digits skipped; two letters when the second is lower case, as in Na\n"
      "or Fe1, for CL and BR, and for the whole names NA MG FE ZN MN CU NI LI SE, which are\n"
      "ions; otherwise the first letter, so CA and HG are carbon and hydrogen). C and\n"
      "halogens apolar, N and O polar (donor or acceptor: no bonds tell which), H polar\n"
      "when its nearest heavy atom is N, O or S within %g Angstrom, else apolar; the\n"
      "potential from the PQR charges, the lipophilicity from per-element Crippen values.\n"
      "An XYZR file gives radii only: no classes, potential or lipophilicity.\n",
      kBondedHydrogen);
}

std::vector<std::string> elements_of(const Atoms& atoms) {
  std::vector<std::string> elements(atoms.xyz.size(), "X");
  if (atoms.name.size() == atoms.xyz.size())
    std::transform(atoms.name.begin(), atoms.name.end(), elements.begin(), element_from_atom_name);
  return elements;
}

MoleculeAtoms molecule_atoms(const Atoms& atoms) {
  MoleculeAtoms m;
  m.xyz = atoms.xyz;
  m.radii = atoms.radius;
  m.elements = elements_of(atoms);
  ElementChemistry c = element_chemistry(m.elements, m.xyz);
  m.atom_class = std::move(c.atom_class);
  m.logp = std::move(c.logp);
  m.charges = atoms.charge;
  return m;
}

std::vector<std::string> chemistry_notes(const Atoms& atoms, const MoleculeAtoms& input) {
  std::vector<std::string> notes;
  if (atoms.name.size() != atoms.xyz.size()) {
    notes.push_back("no atom names (XYZR): no elements, so no point classes, potential or "
                    "lipophilicity (classes are not guessed from radii); every atom is a "
                    "start atom of one type");
    return notes;
  }
  const auto unknown = std::count(input.elements.begin(), input.elements.end(), "X");
  if (unknown)
    notes.push_back(std::to_string(unknown) + " atom name(s) name no element: no class, no "
                    "lipophilicity contribution");
  notes.push_back("elements guessed from PQR atom names; no bonds, so N and O are polar "
                  "(donor or acceptor) and no atom is aromatic");
  return notes;
}

}  // namespace surfalign::cli
