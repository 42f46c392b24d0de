#include "prepare.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <map>

namespace surfalign::cli {

namespace {

// properties.py: COULOMB, DIELECTRIC_SLOPE, CRIPPEN_BY_ELEMENT.
constexpr double kCoulomb = 332.0636;       // kcal Å / (mol e²)
constexpr double kDielectricSlope = 4.0;    // eps(r) = 4 r
constexpr double kBondedH = 1.2;            // Å: an H this close to a heavy atom is on it

double crippen(const std::string& e) {
  static const std::map<std::string, double> table = {
      {"C", 0.1441}, {"H", 0.1230}, {"N", -1.0190}, {"O", -0.2893}, {"S", 0.6482},
      {"P", 0.8612}, {"F", 0.4202}, {"Cl", 0.6895}, {"Br", 0.8456}, {"I", 0.8857}};
  const auto it = table.find(e);
  return it == table.end() ? 0.0 : it->second;
}

bool is_halogen(const std::string& e) { return e == "F" || e == "Cl" || e == "Br" || e == "I"; }

std::vector<int32_t> atom_classes(const Atoms& atoms, const std::vector<std::string>& elements) {
  const size_t n = elements.size();
  std::vector<int32_t> flags(n, 0);
  for (size_t i = 0; i < n; ++i) {
    const std::string& e = elements[i];
    if (e == "C" || is_halogen(e)) flags[i] = point_apolar;
    if (e == "N" || e == "O") flags[i] = point_donor | point_acceptor;
    if (e != "H") continue;
    double best = std::numeric_limits<double>::infinity();
    size_t parent = n;
    for (size_t j = 0; j < n; ++j) {
      if (elements[j] == "H" || elements[j].empty()) continue;
      const double d = (atoms.xyz[j] - atoms.xyz[i]).norm();
      if (d < best) best = d, parent = j;
    }
    if (parent == n || best >= kBondedH) continue;
    if (elements[parent] == "N" || elements[parent] == "O") flags[i] = point_polar_h;
    if (elements[parent] == "C") flags[i] = point_apolar;
  }
  return flags;
}

// align.heavy_atom_types, "pharmacophore": element group, then aromatic (8), donor (16),
// acceptor (32), ion (64) bits of the atom's class.
int32_t atom_type_code(const std::string& e, int32_t f) {
  int32_t code = 5;
  if (e == "C") code = 1;
  if (e == "N" || e == "O") code = 2;
  if (e == "S" || e == "P") code = 3;
  if (is_halogen(e)) code = 4;
  if (f & point_aromatic) code |= 8;
  if (f & point_donor) code |= 16;
  if (f & point_acceptor) code |= 32;
  if (f & (point_cation | point_anion)) code |= 64;
  return code;
}

}  // namespace

std::string guess_element(const std::string& atom_name) {
  size_t i = 0;
  while (i < atom_name.size() && std::isdigit(static_cast<unsigned char>(atom_name[i]))) ++i;
  if (i >= atom_name.size()) return "";
  const char a = static_cast<char>(std::toupper(static_cast<unsigned char>(atom_name[i])));
  const char b = i + 1 < atom_name.size()
                     ? static_cast<char>(std::toupper(static_cast<unsigned char>(atom_name[i + 1])))
                     : '\0';
  if (a == 'C' && b == 'L') return "Cl";
  if (a == 'B' && b == 'R') return "Br";
  static const std::string single = "HCNOSPFI";
  if (single.find(a) != std::string::npos) return std::string(1, a);
  return "";
}

PreparedSurface prepare_surface(const Atoms& atoms, const SurfaceOptions& surface_options,
                                const PointOptions& point_options) {
  PreparedSurface out;
  const auto mesh = ses_mesh(atoms.xyz, atoms.radius, surface_options);
  const auto sp = uniform_points(mesh.mesh, mesh.nearest_atom, point_options);
  out.area = mesh.area;
  SurfaceDescriptor& d = out.descriptor;
  d.points = sp.positions;
  d.normals = sp.normals;
  const size_t n_atoms = atoms.xyz.size(), n_points = d.points.size();

  const bool named = atoms.name.size() == n_atoms;
  if (!named) {
    d.atom_xyz = atoms.xyz;
    out.notes.push_back(
        "no atom names (XYZR): no elements, so no point classes, potential or lipophilicity "
        "(classes are not guessed from radii); every atom is a start atom of any type");
    out.notes.push_back("shape index not computed by surfalign-engine: no shape term");
    return out;
  }

  std::vector<std::string> elements(n_atoms);
  size_t unknown = 0;
  for (size_t i = 0; i < n_atoms; ++i) {
    elements[i] = guess_element(atoms.name[i]);
    unknown += elements[i].empty();
  }
  const auto flags = atom_classes(atoms, elements);

  // Per point: the nearest atom's class (the mesh's nearest atom by vdW sphere; the
  // nearest centre where it is unknown), potential and lipophilicity over all atoms.
  d.point_class.resize(n_points);
  d.potential.assign(n_points, 0.0);
  d.lipophilicity.assign(n_points, 0.0);
  std::vector<double> logp(n_atoms);
  for (size_t j = 0; j < n_atoms; ++j) logp[j] = crippen(elements[j]);
  for (size_t i = 0; i < n_points; ++i) {
    const Eigen::Vector3d& p = d.points[i];
    int32_t nearest = i < sp.nearest_atom.size() ? sp.nearest_atom[i] : -1;
    double nearest_centre = std::numeric_limits<double>::infinity();
    size_t closest = 0;
    double phi = 0.0, mlp = 0.0;
    for (size_t j = 0; j < n_atoms; ++j) {
      const double r = (p - atoms.xyz[j]).norm();
      const double rc = std::max(r, 0.5);  // points lie on the SES, r >= ~1 Å
      phi += atoms.charge[j] / (rc * rc);
      mlp += logp[j] * std::exp(-r);
      if (r < nearest_centre) nearest_centre = r, closest = j;
    }
    if (nearest < 0 || static_cast<size_t>(nearest) >= n_atoms) nearest = static_cast<int32_t>(closest);
    d.point_class[i] = flags[static_cast<size_t>(nearest)];
    d.potential[i] = kCoulomb / kDielectricSlope * phi;
    d.lipophilicity[i] = mlp;
  }

  for (size_t j = 0; j < n_atoms; ++j) {
    if (elements[j] == "H") continue;
    d.atom_xyz.push_back(atoms.xyz[j]);
    d.atom_type.push_back(atom_type_code(elements[j], flags[j]));
  }
  if (d.atom_xyz.empty()) {  // e.g. H2: every atom counts
    d.atom_xyz = atoms.xyz;
    d.atom_type.clear();
  }
  if (unknown)
    out.notes.push_back(std::to_string(unknown) + " atom name(s) name no element H C N O S P F "
                        "Cl Br I: no class, no lipophilicity contribution");
  out.notes.push_back("elements guessed from PQR atom names; no bonds, so N and O are polar "
                      "(donor or acceptor) and no atom is aromatic");
  out.notes.push_back("shape index not computed by surfalign-engine: no shape term");
  return out;
}

}  // namespace surfalign::cli
