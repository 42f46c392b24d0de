// Cubic cells of the spatial grids (private): how far the points of a cell reach from
// its centre, the one bound the SES query cells, the matcher's voxel lists and the
// prescore's nearest-point voxels are all built on.
#pragma once

namespace surfalign::detail {

// √3/2, half the diagonal of a cube of unit edge (the digits are sqrt(3.0)'s, halved).
inline constexpr double kCubeHalfDiagonal = 0.5 * 1.7320508075688772;

// Every point of a cube of this edge lies within the result of its centre.
inline constexpr double cube_half_diagonal(double edge) { return kCubeHalfDiagonal * edge; }

}  // namespace surfalign::detail
