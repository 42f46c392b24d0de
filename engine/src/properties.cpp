#include "surfalign/properties.hpp"

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>
#include <unordered_map>

namespace surfalign {

namespace {

bool one_of(const std::vector<std::string>& group, const std::string& e) {
  return std::find(group.begin(), group.end(), e) != group.end();
}

bool is_halogen(const std::string& e) { return one_of(halogens(), e); }

// Element symbols by atomic number, 1-86 (what a ligand or its ions may hold).
constexpr std::array<const char*, 86> kSymbols = {
    "H",  "He", "Li", "Be", "B",  "C",  "N",  "O",  "F",  "Ne", "Na", "Mg", "Al", "Si", "P",
    "S",  "Cl", "Ar", "K",  "Ca", "Sc", "Ti", "V",  "Cr", "Mn", "Fe", "Co", "Ni", "Cu", "Zn",
    "Ga", "Ge", "As", "Se", "Br", "Kr", "Rb", "Sr", "Y",  "Zr", "Nb", "Mo", "Tc", "Ru", "Rh",
    "Pd", "Ag", "Cd", "In", "Sn", "Sb", "Te", "I",  "Xe", "Cs", "Ba", "La", "Ce", "Pr", "Nd",
    "Pm", "Sm", "Eu", "Gd", "Tb", "Dy", "Ho", "Er", "Tm", "Yb", "Lu", "Hf", "Ta", "W",  "Re",
    "Os", "Ir", "Pt", "Au", "Hg", "Tl", "Pb", "Bi", "Po", "At", "Rn"};

Eigen::Vector3d unit(const Eigen::Vector3d& v) {
  const double n = v.norm();
  return n > 0 ? Eigen::Vector3d(v / n) : v;
}

}  // namespace

const std::vector<std::string>& halogens() {
  static const std::vector<std::string> group = {"F", "Cl", "Br", "I"};
  return group;
}

const std::vector<std::string>& polar_hydrogen_parents() {
  static const std::vector<std::string> group = {"N", "O", "S"};
  return group;
}

int atomic_number(const std::string& element) {
  for (size_t z = 0; z < kSymbols.size(); ++z)
    if (element == kSymbols[z]) return static_cast<int>(z) + 1;
  return 0;
}

std::string element_from_atom_name(const std::string& atom_name) {
  std::string letters;
  for (char c : atom_name)
    if (std::isalpha(static_cast<unsigned char>(c))) letters += c;
  if (letters.empty()) return "X";
  auto upper = [](char c) { return static_cast<char>(std::toupper(static_cast<unsigned char>(c))); };
  auto lower = [](char c) { return static_cast<char>(std::tolower(static_cast<unsigned char>(c))); };
  std::string all_upper;
  for (char c : letters) all_upper += upper(c);
  static const char* const kIons[] = {"NA", "MG", "FE", "ZN", "MN", "CU", "NI", "LI", "SE"};
  const bool ion = std::any_of(std::begin(kIons), std::end(kIons),
                               [&](const char* s) { return all_upper == s; });
  if (letters.size() > 1) {
    const std::string two = std::string(1, upper(letters[0])) + lower(letters[1]);
    const bool spelt = std::islower(static_cast<unsigned char>(letters[1])) != 0;
    const std::string first_two = all_upper.substr(0, 2);
    if ((spelt || ion || first_two == "CL" || first_two == "BR") && atomic_number(two))
      return two;
  }
  const std::string one(1, upper(letters[0]));
  return atomic_number(one) ? one : "X";
}

std::vector<int32_t> bonded_heavy_atoms(const std::vector<std::string>& elements,
                                        const std::vector<Eigen::Vector3d>& xyz) {
  if (elements.size() != xyz.size())
    throw std::invalid_argument("bonded_heavy_atoms: " + std::to_string(elements.size()) +
                                " elements for " + std::to_string(xyz.size()) + " atoms");
  const size_t n = elements.size();
  std::vector<size_t> heavy;
  for (size_t i = 0; i < n; ++i)
    if (elements[i] != "H") heavy.push_back(i);
  std::vector<int32_t> parent(n, -1);
  for (size_t i = 0; i < n; ++i) {
    if (elements[i] != "H") continue;
    double best = std::numeric_limits<double>::infinity();
    size_t nearest = n;
    for (size_t j : heavy) {
      const double d = (xyz[j] - xyz[i]).norm();
      if (d < best) best = d, nearest = j;
    }
    if (nearest < n && best < kBondedHydrogen) parent[i] = static_cast<int32_t>(nearest);
  }
  return parent;
}

ElementChemistry element_chemistry(const std::vector<std::string>& elements,
                                   const std::vector<Eigen::Vector3d>& xyz) {
  if (elements.size() != xyz.size())
    throw std::invalid_argument("element_chemistry: " + std::to_string(elements.size()) +
                                " elements for " + std::to_string(xyz.size()) + " atoms");
  static const std::map<std::string, double> kCrippen = {
      {"C", 0.1441}, {"H", 0.1230}, {"N", -1.0190}, {"O", -0.2893}, {"S", 0.6482},
      {"P", 0.8612}, {"F", 0.4202}, {"Cl", 0.6895}, {"Br", 0.8456}, {"I", 0.8857}};
  const size_t n = elements.size();
  const std::vector<int32_t> parent = bonded_heavy_atoms(elements, xyz);
  ElementChemistry out;
  out.atom_class.assign(n, 0);
  out.logp.assign(n, 0.0);
  for (size_t i = 0; i < n; ++i) {
    const std::string& e = elements[i];
    const auto c = kCrippen.find(e);
    if (c != kCrippen.end()) out.logp[i] = c->second;
    if (e == "C" || is_halogen(e)) out.atom_class[i] = point_apolar;
    if (e == "N" || e == "O") out.atom_class[i] = point_donor | point_acceptor;
    if (e != "H") continue;
    out.atom_class[i] = point_apolar;
    if (parent[i] < 0) continue;
    const std::string& p = elements[static_cast<size_t>(parent[i])];
    if (one_of(polar_hydrogen_parents(), p)) out.atom_class[i] = point_polar_h;
  }
  return out;
}

const std::vector<std::string>& atom_typings() {
  static const std::vector<std::string> names = {"pharmacophore", "element", "any"};
  return names;
}

void heavy_atom_types(const std::vector<std::string>& elements,
                      const std::vector<int32_t>& atom_class, const std::string& typing,
                      std::vector<int32_t>* heavy, std::vector<int32_t>* types) {
  const auto& names = atom_typings();
  if (std::find(names.begin(), names.end(), typing) == names.end())
    throw std::invalid_argument("atom_typing must be one of pharmacophore, element, any, not '" +
                                typing + "'");
  if (!atom_class.empty() && atom_class.size() != elements.size())
    throw std::invalid_argument("heavy_atom_types: one class per atom is needed");
  heavy->clear();
  types->clear();
  for (size_t i = 0; i < elements.size(); ++i)
    if (elements[i] != "H") heavy->push_back(static_cast<int32_t>(i));
  if (heavy->empty())  // e.g. H2: every atom counts
    for (size_t i = 0; i < elements.size(); ++i) heavy->push_back(static_cast<int32_t>(i));
  for (int32_t i : *heavy) {
    const std::string& e = elements[static_cast<size_t>(i)];
    const int32_t f = atom_class.empty() ? 0 : atom_class[static_cast<size_t>(i)];
    int32_t code = 0;
    if (typing == "element") code = atomic_number(e);
    if (typing == "pharmacophore") {
      code = 5;
      if (e == "C") code = 1;
      if (e == "N" || e == "O") code = 2;
      if (e == "S" || e == "P") code = 3;
      if (is_halogen(e)) code = 4;
      if (f & point_aromatic) code |= 8;
      if (f & point_donor) code |= 16;
      if (f & point_acceptor) code |= 32;
      if (f & (point_cation | point_anion)) code |= 64;
    }
    types->push_back(code);
  }
}

std::vector<double> electrostatic_potential(const std::vector<Eigen::Vector3d>& points,
                                            const std::vector<Eigen::Vector3d>& xyz,
                                            const std::vector<double>& charges) {
  if (charges.size() != xyz.size())
    throw std::invalid_argument("electrostatic_potential: one charge per atom is needed");
  std::vector<double> out(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    double phi = 0.0;
    for (size_t j = 0; j < xyz.size(); ++j) {
      const double r = std::max((points[i] - xyz[j]).norm(), 0.5);
      phi += charges[j] / (r * r);
    }
    out[i] = kCoulomb / kDielectricSlope * phi;
  }
  return out;
}

std::vector<double> lipophilicity_potential(const std::vector<Eigen::Vector3d>& points,
                                            const std::vector<Eigen::Vector3d>& xyz,
                                            const std::vector<double>& logp) {
  if (logp.size() != xyz.size())
    throw std::invalid_argument("lipophilicity_potential: one logP contribution per atom is needed");
  std::vector<double> out(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    double mlp = 0.0;
    for (size_t j = 0; j < xyz.size(); ++j) mlp += logp[j] * std::exp(-(points[i] - xyz[j]).norm());
    out[i] = mlp;
  }
  return out;
}

std::vector<double> shape_index(const std::vector<Eigen::Vector3d>& points,
                                const std::vector<Eigen::Vector3d>& normals,
                                const std::vector<Eigen::Vector3d>& sample_xyz,
                                const std::vector<Eigen::Vector3d>& sample_normals,
                                double radius) {
  if (normals.size() != points.size() || sample_normals.size() != sample_xyz.size())
    throw std::invalid_argument("shape_index: one normal per point and per sample is needed");
  if (!(radius > 0)) throw std::invalid_argument("curvature_radius must be > 0");
  std::vector<double> out(points.size(), 0.0);
  if (points.empty()) return out;
  // Uniform grid of cell size radius: a point's neighbours are in the 27 cells around it.
  // Samples are kept in index order within a cell, cells visited in a fixed order.
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  for (const auto& s : sample_xyz) lo = lo.cwiseMin(s);
  auto cell_of = [&](const Eigen::Vector3d& x) {
    return Eigen::Vector3i(static_cast<int>(std::floor((x[0] - lo[0]) / radius)),
                           static_cast<int>(std::floor((x[1] - lo[1]) / radius)),
                           static_cast<int>(std::floor((x[2] - lo[2]) / radius)));
  };
  auto key = [](int i, int j, int k) {
    return (static_cast<int64_t>(i) * 1000003 + j) * 1000033 + k;
  };
  std::unordered_map<int64_t, std::vector<int32_t>> grid;
  std::vector<Eigen::Vector3d> unit_normals(sample_normals.size());
  for (size_t v = 0; v < sample_xyz.size(); ++v) {
    const Eigen::Vector3i c = cell_of(sample_xyz[v]);
    grid[key(c[0], c[1], c[2])].push_back(static_cast<int32_t>(v));
    unit_normals[v] = unit(sample_normals[v]);
  }
  const double r2 = radius * radius, sigma2 = 0.25 * r2;
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d& p = points[i];
    const Eigen::Vector3d n = unit(normals[i]);
    const Eigen::Vector3d helper =
        std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    const Eigen::Vector3d e1 = unit(n.cross(helper));
    const Eigen::Vector3d e2 = n.cross(e1);
    double s11 = 0, s12 = 0, s22 = 0, q1 = 0, q2 = 0, q3 = 0;
    const Eigen::Vector3i c = cell_of(p);
    for (int a = -1; a <= 1; ++a)
      for (int b = -1; b <= 1; ++b)
        for (int d = -1; d <= 1; ++d) {
          const auto it = grid.find(key(c[0] + a, c[1] + b, c[2] + d));
          if (it == grid.end()) continue;
          for (int32_t v : it->second) {
            const Eigen::Vector3d dx = sample_xyz[static_cast<size_t>(v)] - p;
            const double dd = dx.squaredNorm();
            if (dd >= r2) continue;
            const Eigen::Vector3d dn = unit_normals[static_cast<size_t>(v)] - n;
            const double w = std::exp(-dd / (2.0 * sigma2));
            const double x1 = dx.dot(e1), x2 = dx.dot(e2), n1 = dn.dot(e1), n2 = dn.dot(e2);
            s11 += w * x1 * x1, s12 += w * x1 * x2, s22 += w * x2 * x2;
            q1 += w * x1 * n1, q2 += w * (x2 * n1 + x1 * n2), q3 += w * x2 * n2;
          }
        }
    // Normal equations of dn = W dx for W = [[a, b], [b, c]]; the small ridge keeps a
    // point without neighbours (a tiny component) at W = 0, S = 0.
    Eigen::Matrix3d m;
    m << s11, s12, 0, s12, s11 + s22, s12, 0, s12, s22;
    m += 1e-9 * Eigen::Matrix3d::Identity();
    const Eigen::Vector3d abc = m.partialPivLu().solve(Eigen::Vector3d(q1, q2, q3));
    const double half_trace = 0.5 * (abc[0] + abc[2]);
    const double diff = std::sqrt(0.25 * (abc[0] - abc[2]) * (abc[0] - abc[2]) + abc[1] * abc[1]);
    const double k1 = half_trace + diff, k2 = half_trace - diff;
    out[i] = 2.0 / M_PI * std::atan2(k1 + k2, k1 - k2);
  }
  return out;
}

}  // namespace surfalign
