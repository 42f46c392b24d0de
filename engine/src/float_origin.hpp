// The origin single-precision coordinates are taken from (private): a float resolves a
// coordinate to ~6e-8 of its magnitude, so a molecule far from the frame's origin (a
// ligand in a receptor's frame 5e4 Å away) loses its shape in floats of its absolute
// coordinates. Both float stages (Embree's scene, the Gaussian pair sums) hold theirs
// relative to a point near the data instead.
#pragma once

#include <Eigen/Core>

namespace surfalign::detail {

// Å: the origin is a multiple of this, so data near the frame's origin keeps its own
// coordinates (and every answer they gave, to the bit); within it a float is good to
// ~15 µÅ.
constexpr double kFloatOriginStep = 256.0;

// The origin for data centred near `centre`.
inline Eigen::Vector3d float_origin(const Eigen::Vector3d& centre) {
  return (centre / kFloatOriginStep).array().round().matrix() * kFloatOriginStep;
}

}  // namespace surfalign::detail
