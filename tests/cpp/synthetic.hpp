// What the C++ alignment tests share: rigid motions and synthetic "molecules" (atom chains).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <random>
#include <vector>

namespace surfalign_test {

inline Eigen::Matrix4d rigid(const Eigen::Vector3d& axis, double angle, const Eigen::Vector3d& t) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  m.topRightCorner<3, 1>() = t;
  return m;
}

inline Eigen::Vector3d apply(const Eigen::Matrix4d& m, const Eigen::Vector3d& x) {
  return m.topLeftCorner<3, 3>() * x + m.topRightCorner<3, 1>();
}

// A self-avoiding chain of n atoms 1.5 Å apart, branching now and then; the same seed
// gives the same chain.
inline std::vector<Eigen::Vector3d> atom_chain(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<Eigen::Vector3d> atoms{Eigen::Vector3d::Zero()};
  while (static_cast<int>(atoms.size()) < n) {
    const Eigen::Vector3d dir = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    const int from = atoms.size() > 3 && g(rng) > 1.0 ? static_cast<int>(atoms.size()) - 3
                                                      : static_cast<int>(atoms.size()) - 1;
    const Eigen::Vector3d c = atoms[from] + 1.5 * dir;
    bool ok = true;
    for (size_t j = 0; j < atoms.size(); ++j)
      if (static_cast<int>(j) != from && (atoms[j] - c).norm() < 2.4) ok = false;
    if (ok) atoms.push_back(c);
  }
  return atoms;
}

}  // namespace surfalign_test
