// Atom input of the native executable: PQR and XYZR files, their lines read by the
// engine's rule (surfalign/atom_files.hpp, which the Python package reads them by too),
// one molecule per file (a PQR's second MODEL is refused). Radii come from the file, so
// no chemistry is needed here; the engine validates the numbers (finite, radii > 0).
#pragma once

#include <Eigen/Core>

#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

namespace surfalign::cli {

struct Atoms {
  std::vector<Eigen::Vector3d> xyz;
  std::vector<double> radius;
  std::vector<double> charge;  // 0 where the format has none (XYZR)
  std::vector<std::string> name;  // PQR atom names ("C1", "HN2"); empty for XYZR
  // PQR residue name, chain and number of each atom (PqrAtom's); empty for XYZR
  std::vector<std::string> residue, chain, residue_number;
  std::vector<int> line;          // the line of each atom's record
};

// A file that cannot be read; what() is one line, "FILE:LINE: what is wrong", or
// "FILE: what is wrong" when the file as a whole fails (line() == 0: cannot open, no
// atoms, unknown format), as opposed to its record.
class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& message, int line = 0)
      : std::runtime_error(message), line_(line) {}
  int line() const { return line_; }

 private:
  int line_;
};

Atoms read_pqr(const std::string& path);
Atoms read_xyzr(const std::string& path);
// By extension (.pqr, .xyzr, case-insensitive); throws InputError for any other, and
// refuses the file's molecule as the Python package refuses a record (the engine's rules,
// surfalign/validate.hpp): a coordinate that is not finite, two atoms on top of each
// other (the line of the second), more than max_atoms atoms (of the first atom past
// the limit), "FILE:LINE:" first.
Atoms read_atoms(const std::string& path, size_t max_atoms);

// "dir/aspirin.pqr" -> "aspirin": the record's name.
std::string file_stem(const std::string& path);

}  // namespace surfalign::cli
