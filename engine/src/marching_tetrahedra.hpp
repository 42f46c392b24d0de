// Marching tetrahedra on a regular grid split into Freudenthal (Kuhn) tetrahedra:
// six per cube around the main diagonal, consistent across neighbouring cubes, so the
// zero set of the piecewise-linear interpolant is always a closed 2-manifold (values
// of exactly zero count as positive). Triangles face the positive side.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <vector>

namespace surfalign::detail {

struct Polygonised {
  std::vector<Eigen::Vector3d> vertices;       // linear interpolation along grid edges
  std::vector<std::array<int, 3>> triangles;
};

Polygonised marching_tetrahedra(const std::vector<double>& values, int nx, int ny, int nz,
                                const Eigen::Vector3d& origin, double h);

}  // namespace surfalign::detail
