#include "prepare.hpp"

#include "surfalign/mesh.hpp"

#include <Eigen/LU>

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
constexpr double kCurvatureRadius = 1.5;    // Å, align.prepare's curvature_radius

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

Eigen::Vector3d unit(const Eigen::Vector3d& v) {
  const double n = v.norm();
  return n > 0 ? Eigen::Vector3d(v / n) : v;
}

// properties.shape_index: the Weingarten map W (dn = W dx in the tangent plane of the
// point's normal) fitted by Gaussian-weighted least squares to the mesh vertices within
// radius, S = (2/pi) atan2(k1 + k2, k1 - k2) of its eigenvalues k1 >= k2 (+1 a cap).
std::vector<double> shape_index(const std::vector<Eigen::Vector3d>& points,
                                const std::vector<Eigen::Vector3d>& normals,
                                const MeshArrays& mesh, double radius) {
  const size_t n_vertices = mesh.vertices.size() / 3;
  const double sigma2 = 0.25 * radius * radius;
  std::vector<double> out(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d n = unit(normals[i]);
    const Eigen::Vector3d helper =
        std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    const Eigen::Vector3d e1 = unit(n.cross(helper));
    const Eigen::Vector3d e2 = n.cross(e1);
    double s11 = 0, s12 = 0, s22 = 0, r1 = 0, r2 = 0, r3 = 0;
    for (size_t v = 0; v < n_vertices; ++v) {
      const Eigen::Vector3d dx = Eigen::Vector3d(mesh.vertices[3 * v], mesh.vertices[3 * v + 1],
                                                 mesh.vertices[3 * v + 2]) - points[i];
      const double d2 = dx.squaredNorm();
      if (d2 >= radius * radius) continue;
      const Eigen::Vector3d dn = unit(Eigen::Vector3d(mesh.normals[3 * v], mesh.normals[3 * v + 1],
                                                      mesh.normals[3 * v + 2])) - n;
      const double w = std::exp(-d2 / (2.0 * sigma2));
      const double x1 = dx.dot(e1), x2 = dx.dot(e2), n1 = dn.dot(e1), n2 = dn.dot(e2);
      s11 += w * x1 * x1, s12 += w * x1 * x2, s22 += w * x2 * x2;
      r1 += w * x1 * n1, r2 += w * (x2 * n1 + x1 * n2), r3 += w * x2 * n2;
    }
    Eigen::Matrix3d m;
    m << s11, s12, 0, s12, s11 + s22, s12, 0, s12, s22;
    m += 1e-9 * Eigen::Matrix3d::Identity();
    const Eigen::Vector3d abc = m.partialPivLu().solve(Eigen::Vector3d(r1, r2, r3));
    const double half_trace = 0.5 * (abc[0] + abc[2]);
    const double diff = std::sqrt(0.25 * (abc[0] - abc[2]) * (abc[0] - abc[2]) + abc[1] * abc[1]);
    const double k1 = half_trace + diff, k2 = half_trace - diff;
    out[i] = 2.0 / M_PI * std::atan2(k1 + k2, k1 - k2);
  }
  return out;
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
  d.shape_index = shape_index(d.points, d.normals, to_arrays(mesh.mesh), kCurvatureRadius);
  d.ses_atoms = atoms.xyz;
  d.ses_radii = atoms.radius;
  d.probe_radius = surface_options.probe_radius;
  d.point_area = sp.cell_area;
  const size_t n_atoms = atoms.xyz.size(), n_points = d.points.size();

  const bool named = atoms.name.size() == n_atoms;
  if (!named) {
    d.atom_xyz = atoms.xyz;
    out.notes.push_back(
        "no atom names (XYZR): no elements, so no point classes, potential or lipophilicity "
        "(classes are not guessed from radii); every atom is a start atom of any type");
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
  return out;
}

}  // namespace surfalign::cli
