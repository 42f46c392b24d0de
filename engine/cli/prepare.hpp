// What the native executable knows of a molecule's surface chemistry without a chemistry
// toolkit: a PQR file gives atom names (elements are guessed from their first letters),
// charges and radii; an XYZR file only radii. From these, a SurfaceDescriptor for the
// alignment stage, computed as bindings/surfalign/properties.py does for molecules that
// come without bonds (its formulas, mirrored here; see the notes for what differs).
#pragma once

#include "input.hpp"

#include "surfalign/alignment.hpp"
#include "surfalign/points.hpp"
#include "surfalign/surface.hpp"

#include <string>
#include <vector>

namespace surfalign::cli {

// The element of a PQR atom name, or "" when the name does not say: leading digits are
// skipped ("1HB" -> H), "CL"/"Cl" and "BR"/"Br" are chlorine and bromine, otherwise the
// first letter when it is one of H C N O S P F I ("CA" is a carbon, as in a ligand; a
// calcium ion would be read as carbon too).
std::string guess_element(const std::string& atom_name);

struct PreparedSurface {
  SurfaceDescriptor descriptor;
  double area = 0.0;          // of the SES mesh, Å²
  std::vector<std::string> notes;  // what could not be known from the file, one line each
};

// Mesh, points and properties of one molecule (the atoms as read from a PQR or XYZR file).
// With atom names (PQR), per atom:
//   class: C and halogens apolar; N and O polar (donor | acceptor: they match any polar
//     point and no apolar one, as no bonds say which they are); H polar H when its
//     nearest heavy atom is an N or O closer than 1.2 Å (bonded), apolar when it is a C
//     that close; others (S, P, unknown) no class, so they match any point;
//   potential: phi(p) = 332.0636 / 4 * sum_i q_i / max(r_i, 0.5)^2, kcal/(mol e), the
//     file's charges (properties.electrostatic_potential);
//   lipophilicity: sum_i f_i exp(-r_i), f_i the per-element Crippen values of
//     properties.CRIPPEN_BY_ELEMENT;
//   atom_xyz, atom_type: the heavy atoms, typed as align.heavy_atom_types'
//     "pharmacophore" typing (element group + aromatic/donor/acceptor/ion bits).
//   shape index: from the mesh vertices' normals within 1.5 Å of each point
//     (properties.shape_index, curvature_radius 1.5 as in align.prepare).
// Without names (XYZR) classes are not guessed from radii: no class, potential or
// lipophilicity term, every atom a start atom of any type; the notes say so. The shape
// index is computed for both. Throws what the engine throws.
PreparedSurface prepare_surface(const Atoms& atoms, const SurfaceOptions& surface_options,
                                const PointOptions& point_options);

}  // namespace surfalign::cli
