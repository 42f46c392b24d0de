// Stage 3, properties: what the nearest atoms say about each surface point (README, "How
// it works"). Per point: the class of its nearest atom, the electrostatic potential of
// the partial charges with the distance-dependent dielectric eps(r) = 4 r, Fauchère's
// molecular lipophilicity potential (1988) of the Crippen contributions, and the shape
// index (Koenderink & van Doorn 1992) of a Weingarten map fitted to the mesh's normals.
// Also the chemistry rules for atoms that come with elements only (PQR, XYZR), written
// here once for both front ends, and the heavy-atom typing of the starts.
#pragma once

#include "surfalign/alignment.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

namespace surfalign {

// The element a PQR/PDB atom name spells, "X" when none. Leading digits are skipped
// ("1HB" -> H). Two letters are read as one element when the second is lower case
// ("Na", "Fe1", "Cl2"), when they are CL or BR (organic halogens) or when the whole name
// is one of the ions NA, MG, FE, ZN, MN, CU, NI, LI, K, SE (so "NA" is sodium and "FE"
// iron, not nitrogen and fluorine). Otherwise the first letter: upper-case protein names
// such as CA, HG, NE, CD are carbon, hydrogen, nitrogen, carbon.
std::string element_from_atom_name(const std::string& atom_name);

// Atomic number of an element symbol ("Cl" -> 17), 0 for "X" or an unknown symbol.
int atomic_number(const std::string& element);

// Element groups the atom classes are told by, here once for element_chemistry and the
// Python package's RDKit perception (through the bindings): the halogens (F Cl Br I,
// apolar like carbon) and the heavy atoms whose hydrogens are polar H (N O S).
const std::vector<std::string>& halogens();
const std::vector<std::string>& polar_hydrogen_parents();

// An H this close (Å) to a heavy atom is bonded to it, for molecules without bonds.
// Above the longest X-H bond of a drug-like element (S-H 1.34, P-H 1.42, Se-H 1.46,
// Si-H 1.48), so a thiol's H is bonded; the nearest heavy atom is the one taken, so a
// longer non-bonded contact (an H-bond acceptor) never wins over the H's own atom.
constexpr double kBondedHydrogen = 1.6;

// Per atom, the heavy atom an H is bonded to by that rule (its nearest heavy atom, when
// within kBondedHydrogen; the first of equally near ones), -1 for a heavy atom and for
// an H bonded to none (H2, a stray H). The one bonded-H rule: element_chemistry's polar
// H and prepare()'s heavy-atom surface both ask it.
std::vector<int32_t> bonded_heavy_atoms(const std::vector<std::string>& elements,
                                        const std::vector<Eigen::Vector3d>& xyz);

// What elements and distances alone say (no bonds, no toolkit). Per atom:
//   class: C and halogens apolar; N and O donor | acceptor (no bonds tell which, so they
//     match any polar point and no apolar one); H polar H when its nearest heavy atom is
//     an N, O or S within kBondedHydrogen, apolar otherwise; others no class (match any);
//   logp: the Crippen-Wildman (1999) value of the element's commonest type (C1 aliphatic
//     C, H1 hydrocarbon H, N1 primary amine, O2 alcohol, S1 aliphatic S, P, halogens),
//     0 for other elements.
struct ElementChemistry {
  std::vector<int32_t> atom_class;  // PointClass bits
  std::vector<double> logp;
};
ElementChemistry element_chemistry(const std::vector<std::string>& elements,
                                   const std::vector<Eigen::Vector3d>& xyz);

// How heavy atoms are typed for the starts' correspondence graph (atoms correspond when
// their codes are equal). "pharmacophore": element group (C; N/O; S/P; halogen; other)
// + aromatic (8), donor (16), acceptor (32) and ion (64) bits, so an amide N may stand
// for an amide O but an aromatic C never for an sp3 C; it placed more PKA ligands than
// plain elements or than adding ring membership or hybridisation, and it leaves fewer,
// better cliques than "any". "element": the atomic number. "any": every atom matches.
const std::vector<std::string>& atom_typings();
// Heavy atoms (element not "H"; every atom when there are none, e.g. H2) and their codes.
// Throws std::invalid_argument for an unknown typing.
void heavy_atom_types(const std::vector<std::string>& elements,
                      const std::vector<int32_t>& atom_class, const std::string& typing,
                      std::vector<int32_t>* heavy, std::vector<int32_t>* types);

// Coulomb constant, kcal Å / (mol e²), and the slope of eps(r) = slope · r.
constexpr double kCoulomb = 332.0636;
constexpr double kDielectricSlope = 4.0;

// phi(p) = kCoulomb / kDielectricSlope · Σ q_i / max(r_i, 0.5)², kcal/(mol e): points lie
// on the SES, r >= ~1 Å, the clamp only guards points given by hand.
std::vector<double> electrostatic_potential(const std::vector<Eigen::Vector3d>& points,
                                            const std::vector<Eigen::Vector3d>& xyz,
                                            const std::vector<double>& charges);
// MLP(p) = Σ f_i exp(-r_i) (Fauchère et al. 1988), f_i the atoms' logP contributions.
std::vector<double> lipophilicity_potential(const std::vector<Eigen::Vector3d>& points,
                                            const std::vector<Eigen::Vector3d>& xyz,
                                            const std::vector<double>& logp);

// Shape index S = (2/pi) atan2(k1 + k2, k1 - k2) at each point, with the sign that makes
// a convex cap +1 (a saddle 0, a concave cup -1). k1 >= k2 are the eigenvalues of the
// Weingarten map W (dn = W dx in the tangent plane of the point's normal), fitted by
// least squares to the normal differences of the samples (mesh vertices) within radius
// of the point, weighted by a Gaussian of width radius / 2. The samples are found
// through a uniform grid of cell size radius, so the cost is that of the neighbours.
std::vector<double> shape_index(const std::vector<Eigen::Vector3d>& points,
                                const std::vector<Eigen::Vector3d>& normals,
                                const std::vector<Eigen::Vector3d>& sample_xyz,
                                const std::vector<Eigen::Vector3d>& sample_normals,
                                double radius);

}  // namespace surfalign
