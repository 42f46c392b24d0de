// What the native executable knows of a molecule's chemistry without a toolkit: a PQR
// file gives atom names, charges and radii, an XYZR file radii only. From these, the
// per-atom input of the engine's prepare() by the engine's rules for element-only
// molecules (surfalign/properties.hpp), the same ones the Python package applies to the
// PQR and XYZR files it reads, so both front ends prepare such a file alike.
#pragma once

#include "input.hpp"

#include "surfalign/prepare.hpp"

#include <string>
#include <vector>

namespace surfalign::cli {

// The elements of the atoms from their PQR names ("X" for a name that spells none, and
// for every atom of an XYZR file).
std::vector<std::string> elements_of(const Atoms& atoms);
// Per atom: the element its PQR name spells (elements_of), the classes and logP
// contributions of element_chemistry, the file's charges (0 for XYZR).
MoleculeAtoms molecule_atoms(const Atoms& atoms);

// What could not be known from the file, one line each (for the JSON notes).
std::vector<std::string> chemistry_notes(const Atoms& atoms, const MoleculeAtoms& input);

// The text of --help that states these rules (kBondedHydrogen's distance its own).
std::string chemistry_help();

}  // namespace surfalign::cli
