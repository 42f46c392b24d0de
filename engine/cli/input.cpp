#include "input.hpp"

#include "prepare.hpp"
#include "surfalign/atom_files.hpp"
#include "surfalign/validate.hpp"

#include <cctype>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace surfalign::cli {

namespace {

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

// The atom of one line by the engine's rule (`read`: pqr_atom or xyzr_atom), its
// refusal located as "FILE:LINE: ...".
template <class Read>
auto atom_of(Read&& read, const std::string& line, const std::string& path, size_t line_no) {
  try {
    return read(line);
  } catch (const std::invalid_argument& e) {
    throw InputError(where(path, line_no) + e.what(), static_cast<int>(line_no));
  }
}

}  // namespace

Atoms read_pqr(const std::string& path) {
  Atoms atoms;
  bool model = false;
  read_lines(path, [&](const std::string& line, size_t line_no) {
    // Each MODEL is a molecule of its own (the Python `surfalign` reads them so); one
    // molecule per file here, and all models read as one would pile them on each other.
    if (line.rfind("MODEL", 0) == 0) {
      if (model)
        throw InputError(where(path, line_no) + "a second MODEL: surfalign-engine reads one "
                                                "molecule per PQR file (the Python command "
                                                "`surfalign` reads each model)",
                         static_cast<int>(line_no));
      model = true;
    }
    const auto a = atom_of(pqr_atom, line, path, line_no);
    if (!a) return;
    atoms.xyz.push_back(a->xyz);
    atoms.charge.push_back(a->charge);
    atoms.radius.push_back(a->radius);
    atoms.name.push_back(a->name);
    atoms.residue.push_back(a->residue);
    atoms.chain.push_back(a->chain);
    atoms.residue_number.push_back(a->residue_number);
    atoms.line.push_back(static_cast<int>(line_no));
  });
  if (atoms.xyz.empty()) throw InputError(path + ": no ATOM or HETATM records");
  return atoms;
}

Atoms read_xyzr(const std::string& path) {
  Atoms atoms;
  read_lines(path, [&](const std::string& line, size_t line_no) {
    const auto a = atom_of(xyzr_atom, line, path, line_no);
    if (!a) return;
    atoms.xyz.push_back(a->xyz);
    atoms.radius.push_back(a->radius);
    atoms.charge.push_back(0.0);
    atoms.line.push_back(static_cast<int>(line_no));
  });
  if (atoms.xyz.empty()) throw InputError(path + ": no atoms");
  return atoms;
}

Atoms read_atoms(const std::string& path, size_t max_atoms) {
  const auto dot = path.find_last_of('.');
  const std::string ext = dot == std::string::npos ? "" : lower(path.substr(dot));
  Atoms atoms;
  if (ext == ".pqr")
    atoms = read_pqr(path);
  else if (ext == ".xyzr")
    atoms = read_xyzr(path);
  else
    throw InputError(path + ": unknown format (expected .pqr or .xyzr; other formats: "
                            "the Python command `surfalign`)");
  // as the Python reader judges a record (validate.hpp): its atoms, then its size, each
  // refusal at the line of the atom it names
  auto refuse = [&](size_t atom, const std::string& why) {
    const int line = atoms.line[atom];
    throw InputError(where(path, line) + why, line);
  };
  if (const auto problem = atoms_problem(atoms.xyz, elements_of(atoms))) refuse(problem->atom, problem->message);
  const std::string many = too_many_atoms(atoms.xyz.size(), max_atoms,
                                          "--max-atoms " + std::to_string(max_atoms), "--max-atoms");
  if (!many.empty()) refuse(max_atoms, many);
  return atoms;
}

std::string file_stem(const std::string& path) {
  const auto slash = path.find_last_of('/');
  std::string base = slash == std::string::npos ? path : path.substr(slash + 1);
  const auto dot = base.find_last_of('.');
  if (dot != std::string::npos && dot > 0) base.erase(dot);
  return base;
}

}  // namespace surfalign::cli
