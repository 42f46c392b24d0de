// Cubic cells of the spatial grids (private): how far the points of a cell reach from
// its centre, the one bound the SES query cells, the matcher's voxel lists and the
// prescore's nearest-point voxels are all built on.
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstddef>

namespace surfalign::detail {

// √3/2, half the diagonal of a cube of unit edge (the digits are sqrt(3.0)'s, halved).
inline constexpr double kCubeHalfDiagonal = 0.5 * 1.7320508075688772;

// Every point of a cube of this edge lies within the result of its centre.
inline constexpr double cube_half_diagonal(double edge) { return kCubeHalfDiagonal * edge; }

// The edge of a grid's cells over a box of `span` holding n items: `edge`, unless its
// cells would pass 8 per item + 4096 (items far apart make most cells empty, and a
// dense grid grows with the box's volume): then they grow, which only lengthens their
// lists. count(edge): the cells of the box at that edge, by the grid's own rounding.
template <class Count>
double capped_cell_edge(double edge, const Eigen::Vector3d& span, std::size_t n, Count count) {
  const double max_cells = 8.0 * static_cast<double>(n) + 4096.0;
  if (count(edge) > max_cells) edge = std::max(edge, std::cbrt(span.prod() / max_cells));
  while (count(edge) > max_cells) edge *= 2;  // flat or thin
  return edge;
}

}  // namespace surfalign::detail
