// The volume and colour terms of the final score (private; docs/method.md, "the final
// score"): each molecule's heavy atoms as Gaussian spheres (Grant & Pickup 1995), its
// surface atoms' features as Gaussians of the same width at their centres, the overlap of
// two such densities in closed form, its gradient in the probe's pose and a rigid
// polish that climbs it.
#pragma once

#include "matching.hpp"
#include "refine.hpp"
#include "surfalign/alignment.hpp"

#include <Eigen/Core>

#include <array>
#include <vector>

namespace surfalign::detail {

// Colour feature channels: donor-like, acceptor-like (the features classes_compatible
// matches by, so an ion is one feature with the donor or acceptor it offers a partner,
// not a second one beside it) and aromatic. A feature overlaps only the same feature of
// the other molecule.
constexpr int kFeatures = 3;

// Centres as separate single-precision arrays, for the pair loop, relative to an origin
// near them (float_origin.hpp: 0 for a molecule near the origin), so that single
// precision resolves the molecule, not its distance from the origin.
struct Centres {
  std::vector<float> x, y, z;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
};

struct GaussianMolecule {
  std::vector<Eigen::Vector3d> shape;                            // heavy-atom centres, Å
  std::array<std::vector<Eigen::Vector3d>, kFeatures> colour;     // feature centres, Å
  Centres shape_soa;                                             // the same, for the loop
  std::array<Centres, kFeatures> colour_soa;
  double shape_self = 0.0, colour_self = 0.0;                     // self-overlaps, Å³
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();             // of shape
  double radius = 1.0;                                            // RMS distance to it, Å (>= 1)
  bool typed = false;  // the descriptor carries point classes, not all 0 (else its features are unknown)
};
// From the descriptor's heavy atoms and the classes its surface atoms carry (surface
// must be exact_surface(d, ...) of the same descriptor).
GaussianMolecule gaussian_molecule(const SurfaceDescriptor& d, const ExactSurface& surface);

struct GaussianOverlap {
  double shape = 0.0, colour = 0.0;   // Å³
  // d/d(pose) of shape and colour: rotation (about the moved probe's centroid c) and
  // translation components, filled when asked for
  Eigen::Matrix<double, 6, 1> d_shape = Eigen::Matrix<double, 6, 1>::Zero();
  Eigen::Matrix<double, 6, 1> d_colour = Eigen::Matrix<double, 6, 1>::Zero();
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
};
// The kernel of the sums: the widest vectors the CPU runs (eight lanes with AVX2) or the
// portable four lanes; both give the same bits, which the tests check.
enum class SumKernel { best, portable };
GaussianOverlap gaussian_overlap(const GaussianMolecule& reference, const GaussianMolecule& probe,
                                 const Rigid& T, bool gradient, SumKernel kernel = SumKernel::best);

// The four similarities of an overlap (VolumeOverlap's formula).
VolumeOverlap volume_terms(const GaussianMolecule& reference, const GaussianMolecule& probe,
                           const GaussianOverlap& g, double tversky_probe_weight);

// Rigid ascent of volume_score_weight·S_volume + colour_score_weight·S_colour
// (Tanimotos) from T0, at most `iterations` accepted or refused steps; returns the pose
// and the number of steps taken (accepted: 0 when the pose is T0's, at a maximum of
// the terms); at (may be null): the overlap at that pose, its sums
// the same as gaussian_overlap(reference, probe, pose, false) gives (the gradient is
// summed apart), so scoring the pose need not repeat them.
Rigid polish_volume(const GaussianMolecule& reference, const GaussianMolecule& probe, const Rigid& T0,
                    const AlignOptions& o, int* steps, GaussianOverlap* at = nullptr);

}  // namespace surfalign::detail
