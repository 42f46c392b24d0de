#include "input.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>

namespace surfalign::cli {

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

// Calls each_line(line, line_no) for every line of the file (line_no from 1); a line
// ends at "\n", "\r\n" or a lone "\r" (old Mac files: read as one line, they lost
// all atoms but the first). InputError when it cannot be opened or read.
template <class EachLine>
void read_lines(const std::string& path, EachLine&& each_line) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw InputError(path + ": is a directory");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open (" + std::strerror(errno) + ")");
  std::string line;
  size_t line_no = 0;
  for (int c; (c = in.get()) != std::char_traits<char>::eof();) {
    if (c != '\n' && c != '\r') {
      line.push_back(static_cast<char>(c));
      continue;
    }
    if (c == '\r' && in.peek() == '\n') in.get();
    each_line(line, ++line_no);
    line.clear();
  }
  if (in.bad()) throw InputError(path + ": read error");
  if (!line.empty()) each_line(line, ++line_no);
}

std::string where(const std::string& path, size_t line_no) {
  return path + ":" + std::to_string(line_no) + ": ";
}

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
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

// x y z charge radius of a PQR record, or a message saying what is wrong. Whitespace
// form: "record serial name residue [chain] number x y z charge radius", ten fields, or
// eleven with the chain (told by a field that is not a number after the residue): the
// last five, unless the PDB columns 31-54 hold other coordinates (then a number is
// missing and the residue number would be read as x). Otherwise, as when a wide
// coordinate has fused with its neighbour ("-100.123-200.456"), the columns give x y z
// and the two fields after them charge and radius.
std::optional<std::array<double, 5>> pqr_numbers(const std::string& line, std::string* error) {
  std::array<double, 5> v;
  const auto fields = split_ws(line);
  const auto columns = pdb_columns_xyz(line);
  // A serial of 5+ digits fused with "HETATM" makes one field less.
  const size_t fused = fields[0] != "ATOM" && fields[0] != "HETATM" ? 1 : 0;
  const bool chain = fields.size() > 4 - fused && !to_number(fields[4 - fused]);
  const size_t expected = (chain ? 11 : 10) - fused;
  if (fields.size() == expected) {
    bool ok = numbers(fields, fields.size() - 5, 5, v.data());
    for (int k = 0; k < 3 && ok && columns; ++k) ok = std::abs(v[k] - (*columns)[k]) < 1e-3;
    if (ok) return v;
  }
  if (columns) {
    const auto rest = split_ws(line.substr(54));
    if (rest.size() == 2 && numbers(rest, 0, 2, v.data() + 3)) {
      for (int k = 0; k < 3; ++k) v[k] = (*columns)[k];
      return v;
    }
  }
  *error = "expected x y z charge radius at the end of the " + fields[0] + " record (" +
           std::to_string(expected) + " fields with" + (chain ? "" : "out") + " a chain ID, found " +
           std::to_string(fields.size()) + ")";
  return std::nullopt;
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

// The atom name: the third whitespace field ("ATOM 1 C1 LIG ..."), or the second when
// a serial of 5+ digits has fused with "HETATM".
std::string pqr_atom_name(const std::string& line) {
  const auto fields = split_ws(line);
  const bool fused = fields.size() > 0 && fields[0] != "ATOM" && fields[0] != "HETATM";
  const size_t k = fused ? 1 : 2;
  return k < fields.size() ? fields[k] : std::string();
}

}  // namespace

Atoms read_pqr(const std::string& path) {
  Atoms atoms;
  read_lines(path, [&](const std::string& line, size_t line_no) {
    if (line.rfind("ATOM", 0) != 0 && line.rfind("HETATM", 0) != 0) return;
    if (!atom_record(line))
      throw InputError(where(path, line_no) + "record '" + split_ws(line)[0] +
                           "' is neither ATOM nor HETATM",
                       static_cast<int>(line_no));
    std::string error;
    const auto v = pqr_numbers(line, &error);
    if (!v) throw InputError(where(path, line_no) + error, static_cast<int>(line_no));
    atoms.xyz.emplace_back((*v)[0], (*v)[1], (*v)[2]);
    atoms.charge.push_back((*v)[3]);
    atoms.radius.push_back((*v)[4]);
    atoms.name.push_back(pqr_atom_name(line));
  });
  if (atoms.xyz.empty()) throw InputError(path + ": no ATOM or HETATM records");
  return atoms;
}

Atoms read_xyzr(const std::string& path) {
  Atoms atoms;
  read_lines(path, [&](std::string line, size_t line_no) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    const auto fields = split_ws(line);
    if (fields.empty()) return;
    double v[4];
    if (fields.size() != 4 || !numbers(fields, 0, 4, v))
      throw InputError(where(path, line_no) + "expected 4 numbers (x y z radius), found " +
                           (fields.size() == 4 ? std::string("'") + line.substr(0, 60) + "'"
                                               : std::to_string(fields.size()) + " fields"),
                       static_cast<int>(line_no));
    atoms.xyz.emplace_back(v[0], v[1], v[2]);
    atoms.radius.push_back(v[3]);
    atoms.charge.push_back(0.0);
  });
  if (atoms.xyz.empty()) throw InputError(path + ": no atoms");
  return atoms;
}

Atoms read_atoms(const std::string& path) {
  const auto dot = path.find_last_of('.');
  const std::string ext = dot == std::string::npos ? "" : lower(path.substr(dot));
  if (ext == ".pqr") return read_pqr(path);
  if (ext == ".xyzr") return read_xyzr(path);
  throw InputError(path + ": unknown format (expected .pqr or .xyzr; other formats: "
                          "the Python command `surfalign`)");
}

std::string file_stem(const std::string& path) {
  const auto slash = path.find_last_of('/');
  std::string base = slash == std::string::npos ? path : path.substr(slash + 1);
  const auto dot = base.find_last_of('.');
  if (dot != std::string::npos && dot > 0) base.erase(dot);
  return base;
}

}  // namespace surfalign::cli
