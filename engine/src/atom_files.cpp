#include "surfalign/atom_files.hpp"

#include "surfalign/validate.hpp"

#include <array>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <stdexcept>
#include <vector>

namespace surfalign {

namespace {

std::vector<std::string> split_ws(const std::string& line) {
  std::vector<std::string> fields;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    const size_t start = i;
    while (i < line.size() && !std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    if (i > start) fields.push_back(line.substr(start, i - start));
  }
  return fields;
}

// Text of the file as a message quotes it: bytes other than printable ASCII as \xNN,
// so that a control character or a line end of another convention (a NEL, U+2028) in
// a field does not break the one line of the message.
std::string printable(const std::string& s) {
  static const char kHex[] = "0123456789abcdef";
  std::string out;
  for (const char c : s) {
    const auto b = static_cast<unsigned char>(c);
    if (b >= 0x20 && b < 0x7f) {
      out += c;
    } else {
      out += "\\x";
      out += kHex[b >> 4];
      out += kHex[b & 15];
    }
  }
  return out;
}

// The whole field as a decimal number, or nothing ("1.5x", "" and the hexadecimal
// "0x1p3" that strtod would take are not numbers; "nan" and "inf" pass, for the
// engine to name).
std::optional<double> to_number(const std::string& s) {
  if (s.empty() || s.find_first_of("xX") != std::string::npos) return std::nullopt;
  errno = 0;
  char* end = nullptr;
  const double d = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size() || errno == ERANGE) return std::nullopt;
  return d;
}

// fields[first, first + n) as numbers into out; false when one of them is not a number
// or there are fewer fields.
bool numbers(const std::vector<std::string>& fields, size_t first, size_t n, double* out) {
  if (fields.size() < first + n) return false;
  for (size_t k = 0; k < n; ++k) {
    const auto d = to_number(fields[first + k]);
    if (!d) return false;
    out[k] = *d;
  }
  return true;
}

// x y z in the PDB columns 31-54, when the line is laid out as PDB lays it out: columns
// 28-30 blank and each 8-column field one number, right-justified (%8.3f). A
// whitespace-separated record can have one number in each of those fields by chance
// ("ATOM 7994 C1 LIG A 200 -3.331 -14.446 -34.805 -0.1345 1.7000" holds y, z and the
// charge there), and its fields must not be checked against them.
std::optional<std::array<double, 3>> pdb_columns_xyz(const std::string& line) {
  if (line.size() < 54) return std::nullopt;
  for (size_t i = 27; i < 30; ++i)
    if (!std::isspace(static_cast<unsigned char>(line[i]))) return std::nullopt;
  std::array<double, 3> xyz;
  for (int k = 0; k < 3; ++k) {
    if (std::isspace(static_cast<unsigned char>(line[37 + 8 * k]))) return std::nullopt;
    const auto f = split_ws(line.substr(30 + 8 * k, 8));
    if (f.size() != 1) return std::nullopt;
    auto d = to_number(f[0]);
    if (!d) return std::nullopt;
    xyz[k] = *d;
  }
  return xyz;
}

std::string triple(const double* v) {
  return format_number(v[0]) + " " + format_number(v[1]) + " " + format_number(v[2]);
}

// x y z charge radius of a PQR record, or a message saying what is wrong. Whitespace
// form: "record serial name residue [chain] number x y z charge radius", ten fields, or
// eleven with the chain (told by a field that is not a number after the residue): the
// last five, unless the PDB columns 31-54 hold other coordinates (then a number is
// missing and the residue number would be read as x, as with a chain ID that is a
// digit and no charge). Otherwise, as when a wide coordinate has fused with its
// neighbour ("-100.123-200.456"), the columns give x y z and the two fields after them
// charge and radius.
// The whitespace form's layout of a record's fields (the one rule of pqr_numbers and
// pqr_atom): where the atom name is, whether a chain field follows the residue, and
// how many fields the form has.
struct PqrLayout {
  size_t name;      // 2 ("ATOM 1 C1 ..."), or 1 when a serial of 5+ digits has fused with "HETATM"
  bool chain;       // a field that is no number after the residue
  size_t expected;  // ten fields, eleven with the chain, one less fused
};

PqrLayout pqr_layout(const std::vector<std::string>& fields) {
  const size_t fused = fields[0] != "ATOM" && fields[0] != "HETATM" ? 1 : 0;
  const bool chain = fields.size() > 4 - fused && !to_number(fields[4 - fused]);
  return {2 - fused, chain, (chain ? 11u : 10u) - fused};
}

std::array<double, 5> pqr_numbers(const std::vector<std::string>& fields,
                                  const std::string& line) {
  std::array<double, 5> v;
  const auto columns = pdb_columns_xyz(line);
  const PqrLayout form = pqr_layout(fields);
  const bool chain = form.chain;
  const size_t expected = form.expected;
  bool disagree = false;
  if (fields.size() == expected && numbers(fields, fields.size() - 5, 5, v.data())) {
    for (int k = 0; k < 3 && columns; ++k) disagree |= std::abs(v[k] - (*columns)[k]) >= 1e-3;
    if (!disagree) return v;
  }
  if (columns) {
    const auto rest = split_ws(line.substr(54));
    if (rest.size() == 2 && numbers(rest, 0, 2, v.data() + 3)) {
      for (int k = 0; k < 3; ++k) v[k] = (*columns)[k];
      return v;
    }
  }
  std::string message =
      "expected x y z charge radius at the end of the " + printable(fields[0]) + " record";
  if (disagree)
    message += " (its fields give x y z = " + triple(v.data()) + " but the PDB columns 31-54 hold " +
               triple(columns->data()) + ": a number is missing)";
  else if (fields.size() == expected) {  // the count is right: one of them is no number
    for (size_t i = fields.size() - 5; i < fields.size(); ++i)
      if (!to_number(fields[i])) {
        static const char* const kWhat[5] = {"x", "y", "z", "charge", "radius"};
        message += " (" + std::string(kWhat[i - (fields.size() - 5)]) + " is '" + printable(fields[i]) +
                   "', not a number)";
        break;
      }
  } else {
    message += " (" + std::to_string(expected) + " fields with" + (chain ? "" : "out") +
               " a chain ID, found " + std::to_string(fields.size()) + ")";
  }
  throw std::invalid_argument(message);
}

// ATOM or HETATM, alone or fused with a long serial ("HETATM12345"); not "ATOMXX".
bool atom_record(const std::string& line) {
  for (const std::string name : {"ATOM", "HETATM"}) {
    if (line.rfind(name, 0) != 0) continue;
    if (line.size() == name.size()) return true;
    const unsigned char next = static_cast<unsigned char>(line[name.size()]);
    if (std::isspace(next) || std::isdigit(next)) return true;
  }
  return false;
}

}  // namespace

std::optional<PqrAtom> pqr_atom(const std::string& line) {
  if (line.rfind("ATOM", 0) != 0 && line.rfind("HETATM", 0) != 0) return std::nullopt;
  const auto fields = split_ws(line);
  if (!atom_record(line))
    throw std::invalid_argument("record '" + printable(fields[0]) + "' is neither ATOM nor HETATM");
  const auto v = pqr_numbers(fields, line);
  PqrAtom atom;
  atom.xyz = {v[0], v[1], v[2]};
  atom.charge = v[3];
  atom.radius = v[4];
  const PqrLayout form = pqr_layout(fields);
  const size_t k = form.name;
  if (k < fields.size()) atom.name = fields[k];
  // then "residue [chain] number" in the whitespace form; a record that has another
  // count of fields (read by the PDB columns) has them in its columns (18-20, 22, 23-26),
  // where a chain fused with a long residue number stays apart
  if (fields.size() == form.expected) {
    atom.residue = fields[k + 1];
    if (form.chain) atom.chain = fields[k + 2];
    atom.residue_number = fields[k + 2 + form.chain];
  } else if (line.size() >= 26) {
    auto column = [&line](size_t from, size_t n) {
      const std::vector<std::string> f = split_ws(line.substr(from, n));
      return f.empty() ? std::string() : f[0];
    };
    atom.residue = column(17, 3);
    atom.chain = column(21, 1);
    atom.residue_number = column(22, 4);
  }
  return atom;
}

std::optional<XyzrAtom> xyzr_atom(const std::string& line) {
  const std::string data = line.substr(0, line.find('#'));
  const auto fields = split_ws(data);
  if (fields.empty()) return std::nullopt;
  double v[4];
  if (fields.size() != 4 || !numbers(fields, 0, 4, v))
    throw std::invalid_argument(
        "expected 4 numbers (x y z radius), found " +
        (fields.size() == 4 ? "'" + printable(data.substr(0, 60)) + "'" : std::to_string(fields.size()) + " fields"));
  return XyzrAtom{{v[0], v[1], v[2]}, v[3]};
}

}  // namespace surfalign
