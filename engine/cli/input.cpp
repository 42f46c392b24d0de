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

// The whole field as a number, or nothing ("1.5x" and "" are not numbers).
std::optional<double> to_number(const std::string& s) {
  if (s.empty()) return std::nullopt;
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

// Calls each_line(line, line_no) for every line of the file (line_no from 1, a trailing
// '\r' removed); InputError when it cannot be opened or read.
template <class EachLine>
void read_lines(const std::string& path, EachLine&& each_line) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw InputError(path + ": is a directory");
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open (" + std::strerror(errno) + ")");
  std::string line;
  size_t line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    each_line(line, line_no);
  }
  if (in.bad()) throw InputError(path + ": read error");
}

std::string where(const std::string& path, size_t line_no) {
  return path + ":" + std::to_string(line_no) + ": ";
}

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// x y z in the PDB columns 31-54, when each 8-column field holds one number.
std::optional<std::array<double, 3>> pdb_columns_xyz(const std::string& line) {
  if (line.size() < 54) return std::nullopt;
  std::array<double, 3> xyz;
  for (int k = 0; k < 3; ++k) {
    const auto f = split_ws(line.substr(30 + 8 * k, 8));
    if (f.size() != 1) return std::nullopt;
    auto d = to_number(f[0]);
    if (!d) return std::nullopt;
    xyz[k] = *d;
  }
  return xyz;
}

// x y z charge radius of a PQR record: the last five whitespace fields of a record that
// has all ten (record, serial, atom, residue, residue number, five numbers; the chain is
// optional), unless the PDB columns 31-54 hold other coordinates (then a number is
// missing and the residue number would be read as x). Otherwise, as when a wide
// coordinate has fused with its neighbour ("-100.123-200.456"), the columns give x y z
// and the two fields after them charge and radius.
std::optional<std::array<double, 5>> pqr_numbers(const std::string& line) {
  std::array<double, 5> v;
  const auto fields = split_ws(line);
  const auto columns = pdb_columns_xyz(line);
  if (fields.size() >= 10) {
    bool ok = numbers(fields, fields.size() - 5, 5, v.data());
    for (int k = 0; k < 3 && ok && columns; ++k) ok = std::abs(v[k] - (*columns)[k]) < 1e-3;
    if (ok) return v;
  }
  if (!columns || !numbers(split_ws(line.substr(54)), 0, 2, v.data() + 3)) return std::nullopt;
  for (int k = 0; k < 3; ++k) v[k] = (*columns)[k];
  return v;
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
    const auto v = pqr_numbers(line);
    if (!v)
      throw InputError(
          where(path, line_no) + "expected x y z charge radius at the end of the ATOM/HETATM record",
          static_cast<int>(line_no));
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
    if (!numbers(fields, 0, 4, v))
      throw InputError(where(path, line_no) + "expected 4 numbers (x y z radius)",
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
