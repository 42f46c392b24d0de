// The volume and colour terms of the final score: Gaussian atom overlaps (closed form,
// against a numerical integral), their invariance under a rigid motion, the feature
// channels and the rigid ascent that climbs them.
#include "surfalign/alignment.hpp"
#include "synthetic.hpp"
#include "volume.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace {

using Eigen::Matrix4d;
using Eigen::Vector3d;
using surfalign::SurfaceDescriptor;
using surfalign_test::apply;
using surfalign_test::rigid;

constexpr double kSigma = 1.7;  // the documented radius of every heavy atom's Gaussian

// Atoms with the given classes; each shows its class through six points on its sphere
// (the descriptor's nearest-atom classes, as preparation leaves them).
SurfaceDescriptor atoms(const std::vector<Vector3d>& xyz, const std::vector<int32_t>& cls) {
  SurfaceDescriptor d;
  d.atom_xyz = xyz;
  d.ses_atoms = xyz;
  d.ses_radii.assign(xyz.size(), 1.5);
  d.probe_radius = 1.4;
  const Vector3d dirs[6] = {Vector3d::UnitX(), -Vector3d::UnitX(), Vector3d::UnitY(),
                            -Vector3d::UnitY(), Vector3d::UnitZ(), -Vector3d::UnitZ()};
  for (size_t a = 0; a < xyz.size(); ++a)
    for (const Vector3d& u : dirs) {
      const Vector3d p = xyz[a] + 1.5 * u;
      bool nearest_is_a = true;  // a point inside another atom would vote for that one
      for (size_t b = 0; b < xyz.size(); ++b)
        if (b != a && (p - xyz[b]).norm() < 1.5) nearest_is_a = false;
      if (!nearest_is_a) continue;
      d.points.push_back(p);
      d.normals.push_back(u);
      d.point_class.push_back(cls[a]);
    }
  return d;
}

SurfaceDescriptor moved(const SurfaceDescriptor& d, const Matrix4d& m) {
  SurfaceDescriptor out = d;
  for (auto& x : out.atom_xyz) x = apply(m, x);
  for (auto& x : out.ses_atoms) x = apply(m, x);
  for (auto& x : out.points) x = apply(m, x);
  for (auto& n : out.normals) n = m.topLeftCorner<3, 3>() * n;
  return out;
}

// Ten atoms, apolar but for a donor and an acceptor.
SurfaceDescriptor donor_acceptor_chain() {
  const auto xyz = surfalign_test::atom_chain(10, 5);
  std::vector<int32_t> cls(xyz.size(), surfalign::point_apolar);
  cls[1] = surfalign::point_donor;
  cls[6] = surfalign::point_acceptor;
  return atoms(xyz, cls);
}

// ∫ p e^{−κ|r−a|²} p e^{−κ|r−b|²} dr by the midpoint rule on a fine grid.
double numerical_overlap(double d) {
  const double p = 2.0 * std::sqrt(2.0), v = 4.0 / 3.0 * M_PI * std::pow(kSigma, 3);
  const double kappa = M_PI * std::pow(p / v, 2.0 / 3.0);
  const double h = 0.15, lim = 6.0 + d;
  double s = 0.0;
  for (double x = -lim; x < lim; x += h)
    for (double y = -6.0; y < 6.0; y += h)
      for (double z = -6.0; z < 6.0; z += h) {
        const double cx = x + h / 2, cy = y + h / 2, cz = z + h / 2;
        const double ra = cx * cx + cy * cy + cz * cz, rb = (cx - d) * (cx - d) + cy * cy + cz * cz;
        s += p * std::exp(-kappa * ra) * p * std::exp(-kappa * rb);
      }
  return s * h * h * h;
}

TEST(Volume, OneAtomSelfOverlapIsItsSphereVolume) {
  const SurfaceDescriptor a = atoms({Vector3d::Zero()}, {surfalign::point_apolar});
  const auto v = surfalign::volume_overlap(a, a, Matrix4d::Identity());
  // with p = 2√2, ∫ρ² = p²(π/2κ)^{3/2} = p·(π/κ)^{3/2}/2^{3/2} = ∫ρ = (4/3)πσ³
  EXPECT_NEAR(v.reference_volume, 4.0 / 3.0 * M_PI * std::pow(kSigma, 3), 1e-5);
  EXPECT_NEAR(v.volume_similarity, 1.0, 1e-6);
}

TEST(Volume, TwoAtomsOverlapAsTheClosedFormAndTheIntegralSay) {
  const SurfaceDescriptor a = atoms({Vector3d::Zero()}, {surfalign::point_apolar});
  for (double d : {0.0, 1.0, 2.5}) {
    const auto v = surfalign::volume_overlap(a, a, rigid(Vector3d::UnitZ(), 0.0, Vector3d(d, 0, 0)));
    EXPECT_NEAR(v.volume_overlap, numerical_overlap(d), 1e-3 * v.reference_volume) << d;
    // the sums run in single precision
    EXPECT_NEAR(v.volume_overlap, surfalign::gaussian_pair_overlap(d * d), 1e-6 * v.reference_volume) << d;
    // Tanimoto of two equal spheres: O / (2V − O)
    EXPECT_NEAR(v.volume_similarity, v.volume_overlap / (2 * v.reference_volume - v.volume_overlap), 1e-6);
  }
}

// The sums take the probe's atoms a few at a time: every count, the last group partly
// filled, must give the pair-by-pair closed form (the cut-off included).
TEST(Volume, OverlapOfEveryAtomCountIsTheSumOfItsPairs) {
  const auto ref_xyz = surfalign_test::atom_chain(9, 3);
  const SurfaceDescriptor ref = atoms(ref_xyz, std::vector<int32_t>(ref_xyz.size(), surfalign::point_apolar));
  const Matrix4d m = rigid(Vector3d(1, 2, 3).normalized(), 0.7, Vector3d(0.8, -0.5, 1.1));
  for (int n = 1; n <= 10; ++n) {
    const auto xyz = surfalign_test::atom_chain(n, 5);
    const SurfaceDescriptor probe = atoms(xyz, std::vector<int32_t>(xyz.size(), surfalign::point_apolar));
    double expected = 0.0;
    for (const Vector3d& a : ref_xyz)
      for (const Vector3d& b : xyz) expected += surfalign::gaussian_pair_overlap((a - apply(m, b)).squaredNorm());
    const auto v = surfalign::volume_overlap(ref, probe, m);
    // single precision and the polynomial exponential leave ~2e-5; an atom left out or
    // counted twice moves the sum by a few per cent
    EXPECT_NEAR(v.volume_overlap, expected, 1e-4 * expected) << n;
  }
}

TEST(Volume, IdenticalMoleculesOverlapByTheirSelfOverlap) {
  const auto xyz = surfalign_test::atom_chain(12, 3);
  std::vector<int32_t> cls(xyz.size(), surfalign::point_apolar);
  cls[2] = surfalign::point_donor;
  cls[7] = surfalign::point_acceptor;
  cls[9] = surfalign::point_aromatic;
  const SurfaceDescriptor a = atoms(xyz, cls);
  const auto v = surfalign::volume_overlap(a, a, Matrix4d::Identity());
  EXPECT_NEAR(v.volume_overlap, v.reference_volume, 1e-6 * v.reference_volume);
  EXPECT_NEAR(v.probe_volume, v.reference_volume, 1e-6 * v.reference_volume);
  EXPECT_GT(v.reference_colour, 0.0);
  EXPECT_NEAR(v.colour_overlap, v.reference_colour, 1e-6 * v.reference_colour);
  EXPECT_NEAR(v.volume_similarity, 1.0, 1e-6);
  EXPECT_NEAR(v.colour_similarity, 1.0, 1e-6);
  EXPECT_NEAR(v.volume_tversky, 1.0, 1e-6);
}

// The sums run in single precision: on absolute coordinates a molecule 5e4 Å from the
// origin had its atoms rounded to 4 mÅ, and an exact self-alignment there scored a
// volume similarity of 0.9998 (surfalign-engine align of paracetamol onto a copy moved
// by (5e4, -5e4, 5e4)).
TEST(Volume, IdenticalMoleculesFarFromTheOriginOverlapByTheirSelfOverlap) {
  const SurfaceDescriptor near = donor_acceptor_chain();
  const auto v0 = surfalign::volume_overlap(near, near, Matrix4d::Identity());
  const Matrix4d far = rigid(Vector3d(1, 2, 3).normalized(), 0.7, Vector3d(5e4, -5e4, 5e4));
  const SurfaceDescriptor a = moved(near, far);
  // the same molecule far away, and a probe at the origin placed onto it
  for (const auto& v : {surfalign::volume_overlap(a, a, Matrix4d::Identity()),
                        surfalign::volume_overlap(a, near, far)}) {
    EXPECT_NEAR(v.volume_overlap, v0.volume_overlap, 1e-6 * v0.volume_overlap);
    EXPECT_NEAR(v.colour_overlap, v0.colour_overlap, 1e-6 * v0.colour_overlap);
    EXPECT_NEAR(v.volume_similarity, 1.0, 1e-6);
    EXPECT_NEAR(v.colour_similarity, 1.0, 1e-6);
  }
}

TEST(Volume, InvariantUnderARigidMotion) {
  const SurfaceDescriptor a = donor_acceptor_chain();
  const Matrix4d off = rigid(Vector3d(1, 2, 0.5), 0.3, Vector3d(0.4, -0.2, 0.7));  // a pose
  const Matrix4d m = rigid(Vector3d(-1, 0.3, 2), 2.1, Vector3d(5, -3, 8));       // both moved
  const auto v0 = surfalign::volume_overlap(a, a, off);
  // the probe moved by m and put back by m⁻¹ before the pose: the same overlap
  const auto v1 = surfalign::volume_overlap(a, moved(a, m), off * m.inverse());
  // both molecules moved by m: the same overlap again
  const auto v2 = surfalign::volume_overlap(moved(a, m), moved(a, m), m * off * m.inverse());
  for (const auto& v : {v1, v2}) {  // single precision sums: 1e-6 of the self-overlap
    EXPECT_NEAR(v.volume_overlap, v0.volume_overlap, 1e-6 * v0.reference_volume);
    EXPECT_NEAR(v.colour_overlap, v0.colour_overlap, 1e-6 * v0.reference_colour);
  }
  EXPECT_LT(v0.volume_similarity, 1.0);
}

TEST(Volume, FeaturesOverlapOnlyTheirOwnKind) {
  const SurfaceDescriptor donor = atoms({Vector3d::Zero()}, {surfalign::point_donor});
  const SurfaceDescriptor acceptor = atoms({Vector3d::Zero()}, {surfalign::point_acceptor});
  const SurfaceDescriptor both = atoms({Vector3d::Zero()}, {surfalign::point_donor | surfalign::point_acceptor});
  const SurfaceDescriptor polar_h = atoms({Vector3d::Zero()}, {surfalign::point_polar_h});
  EXPECT_EQ(surfalign::volume_overlap(donor, acceptor, Matrix4d::Identity()).colour_overlap, 0.0);
  EXPECT_GT(surfalign::volume_overlap(donor, both, Matrix4d::Identity()).colour_overlap, 0.0);
  EXPECT_NEAR(surfalign::volume_overlap(donor, polar_h, Matrix4d::Identity()).colour_similarity, 1.0, 1e-6);
  // a molecule without features has no colour to share: 0, not a division by zero
  const SurfaceDescriptor apolar = atoms({Vector3d::Zero()}, {surfalign::point_apolar});
  EXPECT_EQ(surfalign::volume_overlap(apolar, apolar, Matrix4d::Identity()).colour_similarity, 0.0);
}

// The colour's features are classes_compatible's: a charged amine offers a partner a
// donor, a carboxylate an acceptor, so an ion overlaps the donor or acceptor it offers
// (and counts once), never the opposite charge.
TEST(Volume, AnIonIsTheDonorOrAcceptorItOffers) {
  using surfalign::volume_overlap;
  const Matrix4d I = Matrix4d::Identity();
  const SurfaceDescriptor donor = atoms({Vector3d::Zero()}, {surfalign::point_donor});
  const SurfaceDescriptor acceptor = atoms({Vector3d::Zero()}, {surfalign::point_acceptor});
  const SurfaceDescriptor cation = atoms({Vector3d::Zero()}, {surfalign::point_cation});
  const SurfaceDescriptor charged_donor = atoms({Vector3d::Zero()}, {surfalign::point_donor | surfalign::point_cation});
  const SurfaceDescriptor anion = atoms({Vector3d::Zero()}, {surfalign::point_anion});
  EXPECT_NEAR(volume_overlap(cation, donor, I).colour_similarity, 1.0, 1e-6);
  EXPECT_NEAR(volume_overlap(charged_donor, donor, I).colour_similarity, 1.0, 1e-6);
  EXPECT_NEAR(volume_overlap(anion, acceptor, I).colour_similarity, 1.0, 1e-6);
  EXPECT_EQ(volume_overlap(cation, anion, I).colour_overlap, 0.0);
}

TEST(Volume, TverskyOfAPartInsideTheWholeIsNearOne) {
  const auto xyz = surfalign_test::atom_chain(14, 11);
  const std::vector<Vector3d> part(xyz.begin(), xyz.begin() + 5);
  const std::vector<int32_t> cls(xyz.size(), surfalign::point_apolar);
  const SurfaceDescriptor whole = atoms(xyz, cls), piece = atoms(part, {cls.begin(), cls.begin() + 5});
  surfalign::AlignOptions o;
  o.tversky_probe_weight = 1.0;
  const auto v = surfalign::volume_overlap(whole, piece, Matrix4d::Identity(), o);
  // the probe's own overlap is all inside the reference, plus what the neighbours add
  EXPECT_GE(v.volume_tversky, 1.0 - 1e-6);
  EXPECT_LT(v.volume_similarity, 0.6);
}

TEST(Volume, GradientMatchesFiniteDifferences) {
  const auto xyz = surfalign_test::atom_chain(9, 2);
  const std::vector<int32_t> cls(xyz.size(), surfalign::point_apolar);
  const SurfaceDescriptor a = atoms(xyz, cls);
  const surfalign::AlignOptions o;
  const auto ea = surfalign::detail::exact_surface(a, o, false);
  const auto g = surfalign::detail::gaussian_molecule(a, ea);
  const auto T = surfalign::detail::Rigid::from_matrix(rigid(Vector3d(0, 1, 1), 0.4, Vector3d(0.8, 0.1, -0.5)));
  const auto o0 = surfalign::detail::gaussian_overlap(g, g, T, true);
  // central differences over a step the single-precision sums resolve
  const double h = 1e-3;
  auto at = [&](int k, double step) {
    Vector3d w = Vector3d::Zero(), v = Vector3d::Zero();
    (k < 3 ? w : v)[k % 3] = step;
    surfalign::detail::Rigid Tk;
    const Eigen::Matrix3d Rw = Eigen::AngleAxisd(w.norm(), w.norm() > 0 ? w.normalized() : Vector3d::UnitX())
                                   .toRotationMatrix();
    Tk.R = Rw * T.R;
    Tk.t = Rw * (T.t - o0.c) + o0.c + v;
    return surfalign::detail::gaussian_overlap(g, g, Tk, false).shape;
  };
  double scale = 0.0;
  for (int k = 0; k < 6; ++k) scale = std::max(scale, std::abs(o0.d_shape[k]));
  ASSERT_GT(scale, 1.0);
  for (int k = 0; k < 6; ++k) {
    const double numeric = (at(k, h) - at(k, -h)) / (2 * h);
    EXPECT_NEAR(o0.d_shape[k], numeric, 2e-3 * scale) << k;
  }
}

// The sums take eight probe atoms at a time where the CPU has AVX2 and four otherwise;
// every lane sums in the same order, so value and gradient must agree to the bit (the
// ascent, and so every pose, would otherwise depend on the machine). Atom counts that
// fill neither width, and colour channels of one and two atoms, included.
TEST(Volume, WideAndPortableSumsAgreeToTheBit) {
  for (int n : {1, 3, 4, 7, 9, 13, 17}) {
    const auto ref_xyz = surfalign_test::atom_chain(11, 3);
    const auto xyz = surfalign_test::atom_chain(n, 5);
    std::vector<int32_t> ref_cls(ref_xyz.size(), surfalign::point_apolar), cls(xyz.size(), surfalign::point_apolar);
    ref_cls[1] = ref_cls[6] = surfalign::point_donor;
    ref_cls[4] = surfalign::point_aromatic;
    cls[0] = surfalign::point_donor;
    if (n > 2) cls[2] = surfalign::point_aromatic;
    const SurfaceDescriptor r = atoms(ref_xyz, ref_cls), p = atoms(xyz, cls);
    const surfalign::AlignOptions o;
    const auto gr = surfalign::detail::gaussian_molecule(r, surfalign::detail::exact_surface(r, o, false));
    const auto gp = surfalign::detail::gaussian_molecule(p, surfalign::detail::exact_surface(p, o, false));
    const auto T = surfalign::detail::Rigid::from_matrix(rigid(Vector3d(1, -1, 2), 0.3, Vector3d(0.4, 0.2, -0.3)));
    using surfalign::detail::SumKernel;
    const auto wide = surfalign::detail::gaussian_overlap(gr, gp, T, true, SumKernel::best);
    const auto portable = surfalign::detail::gaussian_overlap(gr, gp, T, true, SumKernel::portable);
    ASSERT_GT(wide.shape, 0.0) << n;
    EXPECT_EQ(wide.shape, portable.shape) << n;
    EXPECT_EQ(wide.colour, portable.colour) << n;
    for (int k = 0; k < 6; ++k) {
      EXPECT_EQ(wide.d_shape[k], portable.d_shape[k]) << n << " " << k;
      EXPECT_EQ(wide.d_colour[k], portable.d_colour[k]) << n << " " << k;
    }
  }
}

// The ascent tests' molecule: a chain of apolar atoms with one donor.
SurfaceDescriptor chain_with_a_donor(const std::vector<Vector3d>& xyz) {
  std::vector<int32_t> cls(xyz.size(), surfalign::point_apolar);
  cls[3] = surfalign::point_donor;
  return atoms(xyz, cls);
}

TEST(Volume, AscentBringsAShiftedCopyBack) {
  const auto xyz = surfalign_test::atom_chain(12, 8);
  const SurfaceDescriptor a = chain_with_a_donor(xyz);
  surfalign::AlignOptions o;
  o.volume_iterations = 200;
  const auto g = surfalign::detail::gaussian_molecule(a, surfalign::detail::exact_surface(a, o, false));
  const Matrix4d off = rigid(Vector3d(1, -1, 2), 0.25, Vector3d(0.6, -0.5, 0.4));
  int steps = 0;
  const auto T = surfalign::detail::polish_volume(g, g, surfalign::detail::Rigid::from_matrix(off), o, &steps);
  EXPECT_GT(steps, 0);
  double rms = 0.0;
  for (const Vector3d& x : xyz) rms += (T(x) - x).squaredNorm();
  rms = std::sqrt(rms / xyz.size());
  EXPECT_LT(rms, 0.05);
  o.volume_iterations = 0;
  EXPECT_EQ(surfalign::detail::polish_volume(g, g, surfalign::detail::Rigid::from_matrix(off), o, &steps).t,
            surfalign::detail::Rigid::from_matrix(off).t);
  EXPECT_EQ(steps, 0);
}

// The bug: refused trial steps were counted as steps, so an ascent from a maximum (a
// self-overlay) said it had climbed, and the aligner scored the same pose again.
TEST(Volume, AscentFromAMaximumCountedItsRefusedSteps) {
  const auto xyz = surfalign_test::atom_chain(12, 8);
  const SurfaceDescriptor a = chain_with_a_donor(xyz);
  const surfalign::AlignOptions o;
  const auto g = surfalign::detail::gaussian_molecule(a, surfalign::detail::exact_surface(a, o, false));
  const auto I = surfalign::detail::Rigid::from_matrix(Matrix4d::Identity());
  int steps = -1;
  const auto T = surfalign::detail::polish_volume(g, g, I, o, &steps);
  EXPECT_EQ(steps, 0);
  EXPECT_EQ(T.t, I.t);
  EXPECT_EQ(T.R, I.R);
}

// After a refused step the ascent steps to the parabola's peak instead of halving, and
// stops once its step moves the atoms by hundredths of an Å: a shifted copy comes back
// within the default 30 steps, stopped by its step length and not by the cap.
TEST(Volume, AscentStopsByItsStepLengthWithinTheDefaultSteps) {
  const auto xyz = surfalign_test::atom_chain(12, 8);
  const SurfaceDescriptor a = chain_with_a_donor(xyz);
  const surfalign::AlignOptions o;
  const auto g = surfalign::detail::gaussian_molecule(a, surfalign::detail::exact_surface(a, o, false));
  const Matrix4d off = rigid(Vector3d(1, -1, 2), 0.25, Vector3d(0.6, -0.5, 0.4));
  int steps = 0;
  const auto T = surfalign::detail::polish_volume(g, g, surfalign::detail::Rigid::from_matrix(off), o, &steps);
  EXPECT_GT(steps, 0);
  EXPECT_LT(steps, o.volume_iterations);
  double rms = 0.0;
  for (const Vector3d& x : xyz) rms += (T(x) - x).squaredNorm();
  EXPECT_LT(std::sqrt(rms / xyz.size()), 0.05);
}

}  // namespace
