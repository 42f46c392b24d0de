// The lines of the two atom formats that carry their own radii: PQR (ATOM/HETATM records
// whose last five fields are x y z charge radius) and XYZR (x y z r per line). The
// Python package and the native executable read both through these, so a record means
// the same to either front end; each keeps what only it knows (files and line ends,
// MODELs, the elements the atom names spell).
#pragma once

#include <Eigen/Core>

#include <optional>
#include <string>

namespace surfalign {

struct PqrAtom {
  Eigen::Vector3d xyz;
  double charge = 0.0;
  double radius = 0.0;
  std::string name;  // the atom name ("C1", "HN2"): what its element is told from
  // the residue it is of, as the record gives it (empty where the record leaves one
  // out): what a pose written back as PQR keeps
  std::string residue, chain, residue_number;
};

// The atom of one line of a PQR file: nothing for a line that is no ATOM or HETATM
// record (REMARK, TER, MODEL, ...); std::invalid_argument with one line saying what is
// wrong (without file or line, which the caller knows) for a record that cannot be read.
std::optional<PqrAtom> pqr_atom(const std::string& line);

struct XyzrAtom {
  Eigen::Vector3d xyz;
  double radius = 0.0;
};

// The atom of one line of an XYZR file: nothing for a blank line or a comment ("#" to
// the end of the line); std::invalid_argument as pqr_atom for one that is not four
// numbers.
std::optional<XyzrAtom> xyzr_atom(const std::string& line);

}  // namespace surfalign
