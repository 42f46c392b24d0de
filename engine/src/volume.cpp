// The volume and colour terms of the final score (docs/method.md, "the final score").
// Every heavy atom is a Gaussian ρ(r) = p·exp(−κ|r − c|²) whose integral is the volume
// of a sphere of radius σ (Grant & Pickup 1995: κ = π(3p / 4πσ³)^{2/3}); two of them
// overlap by p²(π/2κ)^{3/2}·exp(−κd²/2) at distance d, so the first-order overlap of two
// molecules is a sum over atom pairs, exact and smooth in the pose. One width for every
// heavy atom (as PubChem's shape similarity uses): the elements' radii differ by less
// than what a first-order overlap resolves, and the descriptor need not carry them.
#include "volume.hpp"

#include "float_origin.hpp"
#include "simd.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

namespace surfalign::detail {

namespace {

// Å: the Gaussian sphere of a heavy atom (PubChem3D's uniform radius, that of carbon).
constexpr double kSigma = 1.7;
// Grant & Pickup's amplitude: with it a lone atom's Gaussian has a sphere's volume and
// the overlaps of bonded atoms come close to the hard spheres'.
constexpr double kAmplitude = 2.828427124746190;  // 2√2
// Pairs farther apart than this contribute below 1e-4 of an atom's self-overlap (κd²/2 > 9.2).
constexpr double kCutExponent = 9.2;
// The polish: first step (Å the atoms move at the molecule's radius), growth after an
// accepted step and the largest step.
constexpr double kFirstStep = 0.25, kGrow = 1.5, kMaxStep = 1.0;
// After a refused step the next one is the peak of the parabola through the objective,
// its slope and the refused value (what halving only guesses at), kept within these
// fractions of the refused step.
constexpr double kLeastCut = 0.1, kMostCut = 0.5;
// Å: the ascent stops when a step would move the atoms by less than this, far below
// every threshold a pose is judged by (0.5 Å and up); its last few halvings only
// confirmed the maximum it had reached.
constexpr double kMinStep = 0.02;

double kappa() {
  const double v = 4.0 / 3.0 * M_PI * kSigma * kSigma * kSigma;
  return M_PI * std::pow(kAmplitude / v, 2.0 / 3.0);
}

const double kKappa = kappa();
const double kPairFactor = kAmplitude * kAmplitude * std::pow(M_PI / (2.0 * kKappa), 1.5);
const double kCut2 = 2.0 * kCutExponent / kKappa;

// e^x for x <= 0 in single precision, cheaper than std::exp:
// 2^(x·log2 e) split into 2^n (the float's exponent bits) and 2^f, |f| <= 1/2, by a
// degree-5 polynomial (relative error ~2e-7, below what the score or the ascent resolve).
// L values at once (GCC/Clang vector extensions, which compile to whatever SIMD the
// target has), each lane the same operations in the same order as one value alone.
// (In place: no vector crosses a call by value, whose ABI would differ with and
// without AVX.)
template <int L>
struct Vec {
  typedef float F __attribute__((vector_size(4 * L)));
  typedef int32_t I __attribute__((vector_size(4 * L)));
};

template <typename F, typename I>
__attribute__((always_inline)) inline void exp_neg_in_place(F& x) {
  const F lo = F{} - 80.0f;
  const I below = x < lo;  // std::max(x, −80) as a select
  x = reinterpret_cast<F>((reinterpret_cast<I>(x) & ~below) | (reinterpret_cast<I>(lo) & below));
  const F t = x * 1.44269504f;
  const F n = (t + 12582912.0f) - 12582912.0f;
  const F f = t - n;
  F p = f * 1.8775767e-3f + 8.9893397e-3f;
  p = p * f + 5.5826318e-2f;
  p = p * f + 2.4015361e-1f;
  p = p * f + 6.9315308e-1f;
  p = p * f + 1.0f;
  const I bits = (__builtin_convertvector(n, I) + 127) << 23;
  x = p * reinterpret_cast<F>(bits);
}

// Σ over pairs of a·b of the pair overlap, b's points x moved by T (null: as they are,
// with no copy made: the ascent calls this a few hundred times a probe); grad (if not
// null) gets d/d(pose) of it, the pose moving b's points about c. Beyond kCut2 a pair counts 0.
// L points of x at a time, each lane summing over a in the same order as one point
// alone would (so the sums are the same to the bit as one point at a time, for any L),
// branch-free (a pair beyond the cut-off adds an exact 0): the lanes vectorise, which
// the reduction over a alone cannot without reordering it.
template <int L>
__attribute__((always_inline)) inline double pair_sum_lanes(const Centres& a, const std::vector<Eigen::Vector3d>& x,
                                                            const Rigid* T, const Eigen::Vector3d& c,
                                                            Eigen::Matrix<double, 6, 1>* grad) {
  typedef typename Vec<L>::F Lanes;
  typedef typename Vec<L>::I LaneInts;
  const float half_kappa = static_cast<float>(0.5 * kKappa), cut2 = static_cast<float>(kCut2);
  const size_t n = a.x.size();
  const float* ax = a.x.data();
  const float* ay = a.y.data();
  const float* az = a.z.data();
  double s = 0.0;
  Eigen::Vector3d y[L];
  for (size_t j0 = 0; j0 < x.size(); j0 += L) {
    const int m = static_cast<int>(std::min<size_t>(L, x.size() - j0));
    // lanes past the end sit far away: every pair beyond the cut-off, and unread
    Lanes yx, yy, yz;
    for (int l = 0; l < L; ++l) {
      if (l < m) {
        const Eigen::Vector3d& yj = y[l] = T ? (*T)(x[j0 + l]) : x[j0 + l];
        yx[l] = static_cast<float>(yj[0] - a.origin[0]), yy[l] = static_cast<float>(yj[1] - a.origin[1]),
        yz[l] = static_cast<float>(yj[2] - a.origin[2]);
      } else {
        yx[l] = yy[l] = yz[l] = 1.0e4f;
      }
    }
    Lanes sv = {}, fx = {}, fy = {}, fz = {};
    for (size_t i = 0; i < n; ++i) {
      const Lanes dx = ax[i] - yx, dy = ay[i] - yy, dz = az[i] - yz;
      const Lanes d2 = dx * dx + dy * dy + dz * dz;
      Lanes e = (-half_kappa) * d2;
      exp_neg_in_place<Lanes, LaneInts>(e);
      const LaneInts inside = d2 < cut2;
      const Lanes v = reinterpret_cast<Lanes>(reinterpret_cast<LaneInts>(e) & inside);
      sv += v;
      fx += v * dx;
      fy += v * dy;
      fz += v * dz;
    }
    for (int l = 0; l < m; ++l) {
      s += sv[l];
      if (grad) {
        const Eigen::Vector3d& yj = y[l];
        const Eigen::Vector3d f = (kKappa * kPairFactor) * Eigen::Vector3d(fx[l], fy[l], fz[l]);  // dO/dy_j
        grad->head<3>() += (yj - c).cross(f);
        grad->tail<3>() += f;
      }
    }
  }
  return kPairFactor * s;
}

double pair_sum_generic(const Centres& a, const std::vector<Eigen::Vector3d>& x, const Rigid* T,
                        const Eigen::Vector3d& c, Eigen::Matrix<double, 6, 1>* grad) {
  return pair_sum_lanes<4>(a, x, T, c, grad);
}

// On x86-64 with AVX2, eight lanes in one register instead of four, chosen by the CPU
// at the first sum (the build stays portable; where simd.hpp builds clones). Only "avx2", not "fma": a fused
// multiply-add would round differently, and the sums must not depend on the machine.
#if SURFALIGN_CLONES
__attribute__((target("avx2"))) double pair_sum_avx2(const Centres& a, const std::vector<Eigen::Vector3d>& x,
                                                     const Rigid* T, const Eigen::Vector3d& c,
                                                     Eigen::Matrix<double, 6, 1>* grad) {
  return pair_sum_lanes<8>(a, x, T, c, grad);
}
bool has_avx2() {
  static const bool yes = (__builtin_cpu_init(), __builtin_cpu_supports("avx2"));
  return yes;
}
#endif

double pair_sum(const Centres& a, const std::vector<Eigen::Vector3d>& x, const Rigid* T, const Eigen::Vector3d& c,
                Eigen::Matrix<double, 6, 1>* grad, SumKernel kernel = SumKernel::best) {
#if SURFALIGN_CLONES
  if (kernel == SumKernel::best && has_avx2()) return pair_sum_avx2(a, x, T, c, grad);
#endif
  return pair_sum_generic(a, x, T, c, grad);
}

// The centroid of x (zero when empty).
Eigen::Vector3d mean(const std::vector<Eigen::Vector3d>& x) {
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  if (x.empty()) return m;
  for (const Eigen::Vector3d& v : x) m += v;
  return m / static_cast<double>(x.size());
}

// x relative to the float origin near its centroid `centre` (mean(x)).
Centres centres(const std::vector<Eigen::Vector3d>& x, const Eigen::Vector3d& centre) {
  Centres c;
  c.origin = float_origin(centre);
  for (const Eigen::Vector3d& v : x) {
    c.x.push_back(static_cast<float>(v[0] - c.origin[0]));
    c.y.push_back(static_cast<float>(v[1] - c.origin[1]));
    c.z.push_back(static_cast<float>(v[2] - c.origin[2]));
  }
  return c;
}

double tanimoto(double o, double a, double b) {
  const double u = a + b - o;
  return u > 0.0 ? std::clamp(o / u, 0.0, 1.0) : 0.0;
}

double tversky(double o, double probe, double ref, double beta) {
  const double u = beta * probe + (1.0 - beta) * ref;
  return u > 0.0 ? std::clamp(o / u, 0.0, 1.0) : 0.0;
}

}  // namespace

GaussianMolecule gaussian_molecule(const SurfaceDescriptor& d, const ExactSurface& surface) {
  GaussianMolecule g;
  g.shape = d.atom_xyz;
  // every class 0 is no chemistry either: a molecule none of whose elements is known
  // (XYZR input) gets that, and its colour would otherwise count 0 against a reference
  // with features, as if it were a molecule of apolar atoms (they have a class bit)
  g.typed = std::any_of(d.point_class.begin(), d.point_class.end(), [](int32_t c) { return c != 0; });
  // features of the atoms the surface shows (an atom no point lies nearest to is buried
  // and shows the partner nothing)
  for (size_t a = 0; a < surface.atom_class.size() && a < d.ses_atoms.size(); ++a) {
    const int c = surface.atom_class[a];
    const bool f[kFeatures] = {(c & donor_like) != 0, (c & acceptor_like) != 0, (c & point_aromatic) != 0};
    for (int k = 0; k < kFeatures; ++k)
      if (f[k]) g.colour[k].push_back(d.ses_atoms[a]);
  }
  const Eigen::Vector3d zero = Eigen::Vector3d::Zero();
  g.centroid = mean(g.shape);
  g.shape_soa = centres(g.shape, g.centroid);
  g.shape_self = pair_sum(g.shape_soa, g.shape, nullptr, zero, nullptr);
  for (int k = 0; k < kFeatures; ++k) {
    g.colour_soa[k] = centres(g.colour[k], mean(g.colour[k]));
    g.colour_self += pair_sum(g.colour_soa[k], g.colour[k], nullptr, zero, nullptr);
  }
  if (!g.shape.empty()) {
    double r2 = 0.0;
    for (const auto& x : g.shape) r2 += (x - g.centroid).squaredNorm();
    g.radius = std::max(1.0, std::sqrt(r2 / g.shape.size()));
  }
  return g;
}

GaussianOverlap gaussian_overlap(const GaussianMolecule& reference, const GaussianMolecule& probe,
                                 const Rigid& T, bool gradient, SumKernel kernel) {
  GaussianOverlap g;
  g.c = T(probe.centroid);
  g.shape = pair_sum(reference.shape_soa, probe.shape, &T, g.c, gradient ? &g.d_shape : nullptr, kernel);
  for (int k = 0; k < kFeatures; ++k)
    if (!reference.colour[k].empty() && !probe.colour[k].empty())
      g.colour += pair_sum(reference.colour_soa[k], probe.colour[k], &T, g.c, gradient ? &g.d_colour : nullptr, kernel);
  return g;
}

VolumeOverlap volume_terms(const GaussianMolecule& reference, const GaussianMolecule& probe,
                           const GaussianOverlap& g, double beta) {
  VolumeOverlap v;
  v.reference_volume = reference.shape_self;
  v.probe_volume = probe.shape_self;
  v.volume_overlap = g.shape;
  v.reference_colour = reference.colour_self;
  v.probe_colour = probe.colour_self;
  v.colour_overlap = g.colour;
  v.volume_similarity = tanimoto(g.shape, reference.shape_self, probe.shape_self);
  v.volume_tversky = tversky(g.shape, probe.shape_self, reference.shape_self, beta);
  v.colour_similarity = tanimoto(g.colour, reference.colour_self, probe.colour_self);
  v.colour_tversky = tversky(g.colour, probe.colour_self, reference.colour_self, beta);
  return v;
}

Rigid polish_volume(const GaussianMolecule& reference, const GaussianMolecule& probe, const Rigid& T0,
                    const AlignOptions& o, int* steps, GaussianOverlap* at) {
  *steps = 0;
  const double ws = o.volume_score_weight, wc = o.colour_score_weight;
  if (o.volume_iterations <= 0 || probe.shape.empty() || reference.shape.empty() || !(ws + wc > 0.0))
    return T0;
  const double us = reference.shape_self + probe.shape_self, uc = reference.colour_self + probe.colour_self;
  // f = ws·O_s/(u_s − O_s) + wc·O_c/(u_c − O_c): both Tanimotos, whose denominators the
  // rigid motion leaves but for the overlap itself
  auto value = [&](const GaussianOverlap& g, Eigen::Matrix<double, 6, 1>* grad) {
    double f = 0.0;
    if (grad) grad->setZero();
    if (us - g.shape > 0.0) {
      f += ws * g.shape / (us - g.shape);
      if (grad) *grad += (ws * us / ((us - g.shape) * (us - g.shape))) * g.d_shape;
    }
    if (wc > 0.0 && uc - g.colour > 0.0) {
      f += wc * g.colour / (uc - g.colour);
      if (grad) *grad += (wc * uc / ((uc - g.colour) * (uc - g.colour))) * g.d_colour;
    }
    return f;
  };
  Rigid T = T0;
  GaussianOverlap g = gaussian_overlap(reference, probe, T, true);
  Eigen::Matrix<double, 6, 1> grad;
  double f = value(g, &grad);
  double h = kFirstStep;
  const double r = probe.radius;
  for (int it = 0; it < o.volume_iterations && h >= kMinStep; ++it) {
    // the steepest direction in the metric where a rotation ω moves the atoms by |ω|·r
    Eigen::Matrix<double, 6, 1> u;
    u.head<3>() = grad.head<3>() / r;
    u.tail<3>() = grad.tail<3>();
    const double norm = u.norm();
    if (!(norm > 0.0)) break;
    u /= norm;
    const Eigen::Vector3d w = u.head<3>() * (h / r), v = u.tail<3>() * h;
    const double angle = w.norm();
    const Eigen::Matrix3d Rw =
        angle > 0.0 ? Eigen::AngleAxisd(angle, w / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
    Rigid trial;
    trial.R = Rw * T.R;
    trial.t = Rw * (T.t - g.c) + g.c + v;
    const GaussianOverlap gt = gaussian_overlap(reference, probe, trial, true);
    Eigen::Matrix<double, 6, 1> gradt;
    const double ft = value(gt, &gradt);
    if (ft > f) {
      ++*steps;  // the steps taken: a refused trial leaves the pose where it was
      T = trial, g = gt, f = ft, grad = gradt;
      h = std::min(kMaxStep, h * kGrow);
    } else {
      // norm is the objective's slope along the step: f + norm·s − a·s² through ft at
      // s = h peaks at s = norm·h² / 2(f + norm·h − ft), below h/2 as ft <= f
      h = std::clamp(norm * h * h / (2.0 * (f + norm * h - ft)), kLeastCut * h, kMostCut * h);
    }
  }
  if (at) *at = g;
  return T;
}

}  // namespace surfalign::detail

namespace surfalign {

double gaussian_pair_overlap(double d2) {
  return d2 < detail::kCut2 ? detail::kPairFactor * std::exp(-0.5 * detail::kKappa * d2) : 0.0;
}

}  // namespace surfalign
