// Matching (Baum & Hege 2006, §2.2): candidate pairs under T from a grid hash of the
// reference, sorted by distance (+ property penalty), accepted greedily or by successive
// shortest paths, every prefix scored; Kabsch refits in between.
#include "matching.hpp"

#include "grid_cell.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>

namespace surfalign {

namespace {

// The rule of classes_compatible and pair_weight, by feature masks: 1 donor-like,
// 2 acceptor-like, 4 apolar-like. Cheap enough for the 16 k entries of ClassTables,
// which every Aligner builds (a one-shot alignment pays for them).
constexpr uint8_t features(int32_t c) {
  return ((c & donor_like) ? 1 : 0) | ((c & acceptor_like) ? 2 : 0) | ((c & apolar_like) ? 4 : 0);
}

constexpr bool charge_clash(int32_t a, int32_t b) {
  return ((a & point_cation) && (b & point_anion)) || ((a & point_anion) && (b & point_cation));
}

template <typename Classes>
double size_of(const Classes& classes, const AlignOptions& o) {
  double w = 0.0;
  for (const auto c : classes) w += pair_weight(c, c, o);
  return w;
}

// The box of x grown by radius on every side: a query within radius of a point falls in it.
std::pair<Eigen::Vector3d, Eigen::Vector3d> padded_bounds(const std::vector<Eigen::Vector3d>& x,
                                                          double radius) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::max());
  Eigen::Vector3d hi = -lo;
  for (const auto& p : x) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  return {lo.array() - radius, hi.array() + radius};
}

}  // namespace

bool classes_compatible(int32_t a, int32_t b) {
  return a == 0 || b == 0 || (!charge_clash(a, b) && (features(a) & features(b)));
}

bool polar_pair(int32_t a, int32_t b) { return (features(a) & features(b) & 3) != 0; }

double pair_weight(int32_t a, int32_t b, const AlignOptions& o) {
  return polar_pair(a, b) ? 1.0 + o.polar_weight : 1.0;
}

double surface_weight(const SurfaceDescriptor& s, const AlignOptions& o) {
  return s.point_class.empty() ? static_cast<double>(s.points.size()) : size_of(s.point_class, o);
}

double matching_score(double k, double rmsd, double n_reference, double n_probe,
                      const AlignOptions& o) {
  if (k <= 0 || n_reference <= 0 || n_probe <= 0) return 0.0;
  const double n = o.mean_size_normalisation ? 0.5 * (n_reference + n_probe)
                                             : std::min(n_reference, n_probe);
  return k / n * std::exp(-o.alpha * rmsd);
}

Eigen::Matrix4d kabsch(const std::vector<Eigen::Vector3d>& target,
                       const std::vector<Eigen::Vector3d>& moving,
                       const std::vector<double>& weights) {
  if (target.size() != moving.size())
    throw std::invalid_argument("kabsch: " + std::to_string(target.size()) + " target points but " +
                                std::to_string(moving.size()) + " moving points");
  if (target.empty()) throw std::invalid_argument("kabsch: no points to fit");
  if (!weights.empty() && weights.size() != target.size())
    throw std::invalid_argument("kabsch: " + std::to_string(weights.size()) + " weights for " +
                                std::to_string(target.size()) + " points");
  detail::KabschSums sums;
  for (size_t i = 0; i < target.size(); ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    if (!(w >= 0.0) || !std::isfinite(w))
      throw std::invalid_argument("kabsch: weights must be finite and >= 0");
    if (!target[i].allFinite() || !moving[i].allFinite())
      throw std::invalid_argument("kabsch: point " + std::to_string(i) + " is not finite");
    sums.add(target[i], moving[i], w);
  }
  if (!(sums.weight() > 0.0)) throw std::invalid_argument("kabsch: the weights sum to 0");
  return sums.solve().matrix();
}

namespace detail {

Eigen::Matrix4d Rigid::matrix() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = R;
  m.topRightCorner<3, 1>() = t;
  return m;
}

Rigid Rigid::from_matrix(const Eigen::Matrix4d& m) {
  Rigid r;
  r.R = m.topLeftCorner<3, 3>();
  r.t = m.topRightCorner<3, 1>();
  return r;
}

// Horn's unit-quaternion form of the fit (the "quaternion characteristic polynomial"
// route of Theobald 2005): with H = Σ w (m − m̄)(t − t̄)ᵀ, the best rotation's quaternion
// is the eigenvector of the traceless symmetric 4×4 K(H) for its largest eigenvalue λ,
// and the least residual is G − 2λ, G = Σ w (|t − t̄|² + |m − m̄|²). λ <= G / 2, and
// Newton's method from there descends monotonically onto the largest root of
// det(K − λI) = λ⁴ − 2|H|²λ² − 8 det(H) λ + det K. The eigenvector is the largest
// column of adj(K − λI). No trigonometry and no SVD: a few times cheaper than either,
// which counts for the thousand clique fits of a pair. The SVD remains for the case
// where the largest eigenvalue is (nearly) double, i.e. points (nearly) on a line.
SURFALIGN_WIDE double KabschSums::max_eigenvalue(Eigen::Matrix4d* Kp, double* g) const {
  const Eigen::Vector3d mt = st_ / w_, mm = sm_ / w_;
  const Eigen::Matrix3d H = smt_ - w_ * mm * mt.transpose();
  *g = std::max(0.0, sq_ - w_ * (mt.squaredNorm() + mm.squaredNorm()));
  const double sxx = H(0, 0), sxy = H(0, 1), sxz = H(0, 2), syx = H(1, 0), syy = H(1, 1),
               syz = H(1, 2), szx = H(2, 0), szy = H(2, 1), szz = H(2, 2);
  Eigen::Matrix4d& K = *Kp;
  K << sxx + syy + szz, syz - szy, szx - sxz, sxy - syx,
       syz - szy, sxx - syy - szz, sxy + syx, szx + sxz,
       szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy,
       sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz;
  const double c2 = -2.0 * H.squaredNorm(), c1 = -8.0 * H.determinant(), c0 = K.determinant();
  double l = 0.5 * *g;
  for (int it = 0; it < 50; ++it) {
    const double l2 = l * l;
    const double p = (l2 + c2) * l2 + c1 * l + c0, dp = 4.0 * l2 * l + 2.0 * c2 * l + c1;
    if (!(dp > 0.0)) break;  // at a double root (or beyond): as near as Newton gets
    const double next = l - p / dp;
    if (!(std::abs(next - l) > 1e-13 * std::max(*g, 1e-300))) {
      l = next;
      break;
    }
    l = next;
  }
  return l;
}

SURFALIGN_WIDE Rigid KabschSums::solve(double* residual) const {
  Rigid T;
  if (residual) *residual = 0.0;
  if (!(w_ > 0.0)) return T;
  const Eigen::Vector3d mt = st_ / w_, mm = sm_ / w_;
  Eigen::Matrix4d K;
  double g = 0.0;
  const double l = max_eigenvalue(&K, &g);
  if (residual) *residual = std::max(0.0, g - 2.0 * l);
  if (!(g > 0.0)) {  // all points on their centroids: only the translation is defined
    T.t = mt - mm;
    return T;
  }
  // A = K − λI is symmetric, so adj(A) is too: its column j holds the cofactors of row j.
  // Rows 0 and 1 take their cofactors from the 2×2 minors of rows 2 and 3, rows 2 and 3
  // from those of rows 0 and 1.
  const Eigen::Matrix4d A = K - l * Eigen::Matrix4d::Identity();
  auto minors = [&](int r, int s, double m[4][4]) {
    for (int i = 0; i < 4; ++i)
      for (int k = i + 1; k < 4; ++k) m[i][k] = A(r, i) * A(s, k) - A(r, k) * A(s, i);
  };
  // cofactor of row j, column i: (−1)^(i+j) times the 3×3 minor without both, expanded
  // along the row u of the other pair (first or last of the three, sign + either way)
  // with the 2×2 minors m of the pair without j
  auto column = [&](int j, int u, const double m[4][4]) {
    Eigen::Vector4d c;
    for (int i = 0; i < 4; ++i) {
      int k[3];
      for (int a = 0, n = 0; a < 4; ++a)
        if (a != i) k[n++] = a;
      const double det3 = A(u, k[0]) * m[k[1]][k[2]] - A(u, k[1]) * m[k[0]][k[2]] + A(u, k[2]) * m[k[0]][k[1]];
      c[i] = ((i + j) & 1) ? -det3 : det3;
    }
    return c;
  };
  // |adj column j| = |q_j| (λ1 − λ2)(λ1 − λ3)(λ1 − λ4), q the unit eigenvector: all are
  // tiny when λ1 is nearly double, where no column says much about the direction. (G/2)³
  // bounds the product; column 0 serves unless the rotation is near a half turn (q_0 ~ 0)
  const double scale = 0.125 * g * g * g, enough = 1e-2 * scale * scale;
  double m23[4][4], m01[4][4];
  minors(2, 3, m23);
  Eigen::Vector4d q = column(0, 1, m23);
  double best = q.squaredNorm();
  if (best < enough) {
    minors(0, 1, m01);
    for (int j = 1; j < 4; ++j) {
      const Eigen::Vector4d c = j < 2 ? column(j, 1 - j, m23) : column(j, 5 - j, m01);
      const double n2 = c.squaredNorm();
      if (n2 > best) best = n2, q = c;
    }
  }
  if (best > 1e-12 * scale * scale) {
    q /= std::sqrt(best);
    const double a = q[0], b = q[1], c = q[2], d = q[3];
    T.R << a * a + b * b - c * c - d * d, 2.0 * (b * c - a * d), 2.0 * (b * d + a * c),
           2.0 * (b * c + a * d), a * a - b * b + c * c - d * d, 2.0 * (c * d - a * b),
           2.0 * (b * d - a * c), 2.0 * (c * d + a * b), a * a - b * b - c * c + d * d;
    T.t = mt - T.R * mm;
    return T;
  }
  const Eigen::Matrix3d H = smt_ - w_ * mm * mt.transpose();  // Σ w (m − m̄)(t − t̄)ᵀ
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d& U = svd.matrixU();
  const Eigen::Matrix3d& V = svd.matrixV();
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  // det < 0: the best orthogonal map is a reflection; flipping the axis of the smallest
  // singular value gives the best proper rotation
  if ((V * U.transpose()).determinant() < 0.0) D(2, 2) = -1.0;
  T.R = V * D * U.transpose();
  T.t = mt - T.R * mm;
  // near a double root λ is only good to ~1e-8 G; Σ w t·(R m) = tr(R H) is not limited so
  if (residual) *residual = std::max(0.0, g - 2.0 * (T.R * H).trace());
  return T;
}

PoseDistance::PoseDistance(const std::vector<Eigen::Vector3d>& x) {
  if (x.empty()) return;
  for (const auto& p : x) {
    mean_ += p;
    second_.noalias() += p * p.transpose();
  }
  mean_ /= static_cast<double>(x.size());
  second_ /= static_cast<double>(x.size());
}

double PoseDistance::rms(const Rigid& a, const Rigid& b) const {
  const Eigen::Matrix3d A = a.R - b.R;
  const Eigen::Vector3d d = a.t - b.t;
  const double v = (A * second_ * A.transpose()).trace() + 2.0 * d.dot(A * mean_) + d.squaredNorm();
  return std::sqrt(std::max(v, 0.0));
}

PointSet make_point_set(const SurfaceDescriptor& d) {
  PointSet s;
  s.x = d.points;
  s.n.reserve(d.normals.size());
  for (const auto& v : d.normals) s.n.push_back(v.normalized());
  s.cls.assign(d.points.size(), 0);
  for (size_t i = 0; i < d.point_class.size(); ++i) s.cls[i] = static_cast<uint8_t>(d.point_class[i] & 127);
  s.potential = d.potential;
  s.lipophilicity = d.lipophilicity;
  s.shape_index = d.shape_index;
  auto mean_square = [](const std::vector<double>& v) {
    double m = 0.0;
    for (double a : v) m += a * a;
    return v.empty() ? 0.0 : m / v.size();
  };
  s.potential_ms = mean_square(s.potential);
  s.lipophilicity_ms = mean_square(s.lipophilicity);
  return s;
}

std::vector<int32_t> farthest_point_subset(const std::vector<Eigen::Vector3d>& x, int n) {
  if (n <= 0 || n >= static_cast<int>(x.size())) return {};
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : x) c += p;
  c /= static_cast<double>(x.size());
  std::vector<double> d(x.size());
  for (size_t i = 0; i < x.size(); ++i) d[i] = (x[i] - c).squaredNorm();
  std::vector<int32_t> out;
  out.reserve(n);
  int32_t next = static_cast<int32_t>(std::max_element(d.begin(), d.end()) - d.begin());
  std::fill(d.begin(), d.end(), std::numeric_limits<double>::max());
  while (static_cast<int>(out.size()) < n) {
    out.push_back(next);
    int32_t far = 0;
    for (size_t i = 0; i < x.size(); ++i) {
      d[i] = std::min(d[i], (x[i] - x[next]).squaredNorm());
      if (d[i] > d[far]) far = static_cast<int32_t>(i);
    }
    next = far;
  }
  return out;
}

double weighted_size(const PointSet& s, const AlignOptions& o) { return size_of(s.cls, o); }

void PointGrid::build(const PointSet& set, double radius, double h, size_t max_voxels) {
  const std::vector<Eigen::Vector3d>& x = set.x;
  slots_.resize(x.size());
  for (size_t i = 0; i < x.size(); ++i) {
    Slot& s = slots_[i];
    s.x = x[i].cast<float>();
    s.index = static_cast<int32_t>(i);
    s.n = set.n.empty() ? Eigen::Vector3f::Zero() : Eigen::Vector3f(set.n[i].cast<float>());
    s.cls = set.cls[i];
  }
  radius_ = radius;
  const auto [lo, hi] = padded_bounds(x, radius);
  const Eigen::Vector3d size = hi - lo;
  h = std::max(h, std::cbrt(size.prod() / static_cast<double>(max_voxels)));
  nx_ = static_cast<int>(size[0] / h) + 1;
  ny_ = static_cast<int>(size[1] / h) + 1;
  nz_ = static_cast<int>(size[2] / h) + 1;
  origin_ = lo.cast<float>();
  inv_h_ = static_cast<float>(1.0 / h);
  // a point within radius of anywhere in a voxel is within this of its centre; the
  // slack covers the single-precision voxel index near a face
  const double reach = radius + cube_half_diagonal(h) + 1e-3;
  const double r2 = reach * reach;
  const size_t voxels = static_cast<size_t>(nx_) * ny_ * nz_;
  start_.assign(voxels + 1, 0);
  // per point, the voxel rows (z, y) within reach and on each the run of x whose centres
  // are: the run's ends from the chord, so no voxel outside is visited
  auto visit = [&](auto&& f) {
    for (size_t i = 0; i < x.size(); ++i) {
      const Eigen::Vector3d p = x[i] - lo;
      const int z0 = std::max(0, static_cast<int>(std::ceil((p[2] - reach) / h - 0.5)));
      const int z1 = std::min(nz_ - 1, static_cast<int>(std::floor((p[2] + reach) / h - 0.5)));
      for (int iz = z0; iz <= z1; ++iz) {
        const double dz = (iz + 0.5) * h - p[2], rz = r2 - dz * dz;
        if (rz < 0.0) continue;
        const double cy = std::sqrt(rz);
        const int y0 = std::max(0, static_cast<int>(std::ceil((p[1] - cy) / h - 0.5)));
        const int y1 = std::min(ny_ - 1, static_cast<int>(std::floor((p[1] + cy) / h - 0.5)));
        for (int iy = y0; iy <= y1; ++iy) {
          const double dy = (iy + 0.5) * h - p[1], ry = rz - dy * dy;
          if (ry < 0.0) continue;
          const double cx = std::sqrt(ry);
          const int x0 = std::max(0, static_cast<int>(std::ceil((p[0] - cx) / h - 0.5)));
          const int x1 = std::min(nx_ - 1, static_cast<int>(std::floor((p[0] + cx) / h - 0.5)));
          const size_t row = (static_cast<size_t>(iz) * ny_ + iy) * nx_;
          for (int ix = x0; ix <= x1; ++ix) f(row + ix, static_cast<int32_t>(i));
        }
      }
    }
  };
  visit([&](size_t v, int32_t) { ++start_[v + 1]; });
  for (size_t v = 0; v < voxels; ++v) start_[v + 1] += start_[v];
  list_.resize(start_[voxels]);
  std::vector<int32_t> fill(start_.begin(), start_.end() - 1);
  visit([&](size_t v, int32_t i) { list_[fill[v]++] = i; });
  list_x_.resize(list_.size());
  list_y_.resize(list_.size());
  list_z_.resize(list_.size());
  for (size_t k = 0; k < list_.size(); ++k) {
    const Eigen::Vector3f& p = slots_[list_[k]].x;
    list_x_[k] = p[0], list_y_[k] = p[1], list_z_[k] = p[2];
  }
  longest_ = 0;
  for (size_t v = 0; v < voxels; ++v) longest_ = std::max(longest_, start_[v + 1] - start_[v]);
}

void NearestVoxels::build(const std::vector<Eigen::Vector3d>& x, double radius, double h) {
  const auto [lo, hi] = padded_bounds(x, radius);
  // a large molecule gets coarser voxels rather than an unbounded grid
  constexpr double kMaxVoxels = 4.0e6;
  const Eigen::Vector3d ext = hi - lo;
  h = std::max(h, std::cbrt(ext.prod() / kMaxVoxels));
  origin_ = lo;
  inv_h_ = 1.0 / h;
  origin_f_ = lo.cast<float>();
  inv_h_f_ = static_cast<float>(inv_h_);
  nx_ = static_cast<int>(ext[0] * inv_h_) + 1;
  ny_ = static_cast<int>(ext[1] * inv_h_) + 1;
  nz_ = static_cast<int>(ext[2] * inv_h_) + 1;
  const size_t n = static_cast<size_t>(nx_) * ny_ * nz_;
  nearest_.assign(n, -1);
  std::vector<float> best(n, std::numeric_limits<float>::max());
  const double r2 = radius * radius;
  for (size_t i = 0; i < x.size(); ++i) {
    const Eigen::Vector3d c = (x[i] - origin_) * inv_h_;
    const double r = radius * inv_h_;
    const int x0 = std::max(0, static_cast<int>(c[0] - r - 0.5)), x1 = std::min(nx_ - 1, static_cast<int>(c[0] + r));
    const int y0 = std::max(0, static_cast<int>(c[1] - r - 0.5)), y1 = std::min(ny_ - 1, static_cast<int>(c[1] + r));
    const int z0 = std::max(0, static_cast<int>(c[2] - r - 0.5)), z1 = std::min(nz_ - 1, static_cast<int>(c[2] + r));
    for (int iz = z0; iz <= z1; ++iz)
      for (int iy = y0; iy <= y1; ++iy)
        for (int ix = x0; ix <= x1; ++ix) {
          const Eigen::Vector3d centre = origin_ + h * Eigen::Vector3d(ix + 0.5, iy + 0.5, iz + 0.5);
          const double d2 = (centre - x[i]).squaredNorm();
          const size_t v = (static_cast<size_t>(iz) * ny_ + iy) * nx_ + ix;
          if (d2 <= r2 && d2 < best[v]) {
            best[v] = static_cast<float>(d2);
            nearest_[v] = static_cast<int32_t>(i);
          }
        }
  }
}

SURFALIGN_WIDE void NearestVoxels::nearest(const float* x, const float* y, const float* z, int n, int32_t* out) const {
  const float ox = origin_f_[0], oy = origin_f_[1], oz = origin_f_[2], ih = inv_h_f_;
  const float fx = static_cast<float>(nx_), fy = static_cast<float>(ny_), fz = static_cast<float>(nz_);
  const int32_t nx = nx_, ny = ny_;
  for (int i = 0; i < n; ++i) {
    const float cx = (x[i] - ox) * ih, cy = (y[i] - oy) * ih, cz = (z[i] - oz) * ih;
    // no branches, so the loop vectorises: every index is clamped onto the grid (NaN to
    // 0) before the conversion, and the test picks -1 afterwards
    const bool in = (cx >= 0.0f) & (cy >= 0.0f) & (cz >= 0.0f) & (cx < fx) & (cy < fy) & (cz < fz);
    auto clamp = [](float c, float hi) {
      c = c > 0.0f ? c : 0.0f;
      return c < hi ? c : hi;
    };
    const int32_t ix = static_cast<int32_t>(clamp(cx, fx - 1.0f)), iy = static_cast<int32_t>(clamp(cy, fy - 1.0f)),
                  iz = static_cast<int32_t>(clamp(cz, fz - 1.0f));
    const int32_t v = (iz * ny + iy) * nx + ix;
    out[i] = in ? v : -1;
  }
  for (int i = 0; i < n; ++i)
    if (out[i] >= 0) out[i] = nearest_[out[i]];
}

PropertyTerms property_terms(const PointSet& ref, const PointSet& probe, const AlignOptions& o) {
  PropertyTerms t;
  bool any = false;
  std::vector<Eigen::Vector3f> a(ref.x.size(), Eigen::Vector3f::Zero()),
      b(probe.x.size(), Eigen::Vector3f::Zero());
  // tanh(v / s) / 2 · w, s the RMS over both molecules: unit-free, saturating, so the
  // sign and the rough size of a potential count, not its far tail
  auto scaled = [&](const std::vector<double>& va, const std::vector<double>& vb, double msa,
                    double msb, double w, int axis) {
    if (!(w > 0.0) || va.empty() || vb.empty()) return;
    const double s = std::sqrt(0.5 * (msa + msb));
    if (!(s > 0.0)) return;
    for (size_t i = 0; i < va.size(); ++i) a[i][axis] = static_cast<float>(0.5 * w * std::tanh(va[i] / s));
    for (size_t i = 0; i < vb.size(); ++i) b[i][axis] = static_cast<float>(0.5 * w * std::tanh(vb[i] / s));
    any = true;
  };
  scaled(ref.potential, probe.potential, ref.potential_ms, probe.potential_ms, o.potential_weight, 0);
  scaled(ref.lipophilicity, probe.lipophilicity, ref.lipophilicity_ms, probe.lipophilicity_ms,
         o.lipophilicity_weight, 1);
  if (o.shape_weight > 0.0 && !ref.shape_index.empty() && !probe.shape_index.empty()) {
    for (size_t i = 0; i < ref.shape_index.size(); ++i) a[i][2] = static_cast<float>(0.5 * o.shape_weight * ref.shape_index[i]);
    for (size_t i = 0; i < probe.shape_index.size(); ++i) b[i][2] = static_cast<float>(0.5 * o.shape_weight * probe.shape_index[i]);
    any = true;
  }
  if (any) {
    t.ref = std::move(a);
    t.probe = std::move(b);
  }
  return t;
}

// classes_compatible and pair_weight, once per pair of classes.
ClassTables::ClassTables(const AlignOptions& o) {
  for (int a = 0; a < 128; ++a)
    for (int b = 0; b < 128; ++b) {
      compatible[a][b] = !o.match_classes || classes_compatible(a, b);
      weight[a][b] = static_cast<float>(pair_weight(a, b, o));
    }
}

Matcher::Matcher(const PointSet& ref, const PointGrid& grid, const PointSet& probe,
                 const PropertyTerms& terms, const ClassTables& tables, const AlignOptions& options)
    : ref_(ref), grid_(grid), probe_(probe), terms_(terms), tables_(tables), o_(options) {
  d2_max_ = o_.d_max * o_.d_max;
  key_max_ = static_cast<float>(o_.d_max + o_.potential_weight + o_.lipophilicity_weight + o_.shape_weight);
  exact_ = o_.exact_matching;
  use_normals_ = !ref_.n.empty() && !probe_.n.empty() && o_.max_normal_angle < 180.0;
  cos_max_ = std::cos(o_.max_normal_angle * M_PI / 180.0);
  y_.assign(probe_.x.size(), Eigen::Vector3d::Zero());
  ref_used_.assign(ref_.x.size(), 0);
  probe_used_.assign(probe_.x.size(), 0);
  const size_t kmax = std::min(ref_.x.size(), probe_.x.size());
  cand_.reserve(probe_.x.size() * static_cast<size_t>(grid_.longest_list()));  // collect()'s bound
  accepted_.reserve(kmax);
  voxel_d2_.resize(grid_.longest_list());
  voxel_near_.resize(grid_.longest_list());
  // whole sums up to 4 per pair (1 + polar_weight at the defaults); a larger or
  // fractional sum is not kept and takes std::log, the same value
  log_table_.assign(4 * kmax + 1, std::numeric_limits<double>::quiet_NaN());
}

// Single precision is plenty to pick candidates; accepted pairs are measured in double.
// The squared distances to a voxel's points come first, in vector lanes over the
// grid's coordinate arrays (each the same operations as one alone). The tests that
// follow decide how far the next write moves, not whether to write: whether a point is
// within d_max, and whether it then passes the class and normal tests, follow no order
// a branch predicts, and a misprediction costs more than the tests. The near points'
// positions are gathered first (a point beyond d_max has no slot to read).
SURFALIGN_WIDE void Matcher::collect(const Rigid& T, const std::vector<int32_t>* subset) {
  const float d2_max = static_cast<float>(d2_max_), cos_max = static_cast<float>(cos_max_);
  const bool props = !terms_.ref.empty(), use_normals = use_normals_;
  // read once: the candidates stored could alias them for the compiler
  const Eigen::Vector3f* ref_terms = terms_.ref.data();
  const PointGrid::Slot* slots = grid_.slots();
  float* d2 = voxel_d2_.data();
  int32_t* near = voxel_near_.data();
  const int n = subset ? static_cast<int>(subset->size()) : probe_.size();
  cand_.resize(static_cast<size_t>(n) * grid_.longest_list());  // at most every point's whole list
  Candidate* out = cand_.data();
  size_t kept = 0;
  for (int i = 0; i < n; ++i) {
    const int32_t q = subset ? (*subset)[i] : i;
    const Eigen::Vector3d y = T(probe_.x[q]);
    y_[q] = y;
    const Eigen::Vector3f yf = y.cast<float>();
    int32_t first, last;
    if (!grid_.voxel(yf, &first, &last)) continue;
    const Eigen::Vector3f nq = use_normals ? Eigen::Vector3f((T.R * probe_.n[q]).cast<float>()) : Eigen::Vector3f::Zero();
    const int m = last - first;
    const float* gx = grid_.xs() + first;
    const float* gy = grid_.ys() + first;
    const float* gz = grid_.zs() + first;
    const int32_t* listed = grid_.lists() + first;
    const float y0 = yf[0], y1 = yf[1], y2 = yf[2];
    for (int k = 0; k < m; ++k) {
      const float dx = gx[k] - y0, dy = gy[k] - y1, dz = gz[k] - y2;
      d2[k] = dx * dx + dy * dy + dz * dz;
    }
    const uint8_t* row = tables_.compatible[probe_.cls[q]];
    const Eigen::Vector3f pq = props ? terms_.probe[q] : Eigen::Vector3f::Zero();
    int n_near = 0;
    for (int k = 0; k < m; ++k) {
      near[n_near] = k;
      n_near += d2[k] < d2_max;
    }
    for (int j = 0; j < n_near; ++j) {
      const int k = near[j];
      const PointGrid::Slot& s = slots[listed[k]];
      const bool pass = (row[s.cls] != 0) & (!use_normals | !(s.n.dot(nq) < cos_max));
      float key = std::sqrt(d2[k]);
      if (props) key += (ref_terms[s.index] - pq).cwiseAbs().sum();
      out[kept] = Candidate(key, s.index, q);
      kept += pass;
    }
  }
  cand_.resize(kept);
}

double Matcher::match(const Rigid& T, const std::vector<int32_t>* subset, double normaliser,
                      Match* out) {
  collect(T, subset);
  out->T = T;
  out->pairs.clear();
  out->score = 0.0;
  out->rmsd = 0.0;
  return exact_ ? exact(normaliser, out) : greedy(normaliser, out);
}

// By (key, p, q): a counting sort on the key's range, then insertion sort, which has
// only the few inversions within a bucket left to undo. Linear, where std::sort was a
// tenth of an alignment's time.
SURFALIGN_WIDE void Matcher::sort_candidates() {
  auto less = [](const Candidate& a, const Candidate& b) {
    if (a.key != b.key) return a.key < b.key;
    return a.p != b.p ? a.p < b.p : a.q < b.q;
  };
  const size_t n = cand_.size();
  if (n < 32) {
    std::sort(cand_.begin(), cand_.end(), less);
    return;
  }
  // about two candidates a bucket: the coarse stage's hundred or so would spend more
  // on clearing and summing 256 counts than on the sort
  constexpr int kMaxBuckets = 256;
  const int buckets = static_cast<int>(std::min<size_t>(kMaxBuckets, n / 2));
  int count[kMaxBuckets + 1];
  std::fill(count, count + buckets + 1, 0);
  const float scale = buckets / key_max_;
  auto bucket = [&](float key) { return std::min(buckets - 1, static_cast<int>(key * scale)); };
  for (const Candidate& c : cand_) ++count[bucket(c.key) + 1];
  for (int b = 0; b < buckets; ++b) count[b + 1] += count[b];
  sorted_.resize(n);
  for (const Candidate& c : cand_) sorted_[count[bucket(c.key)]++] = c;
  cand_.swap(sorted_);
  for (size_t i = 1; i < n; ++i) {
    const Candidate c = cand_[i];
    size_t j = i;
    for (; j > 0 && less(c, cand_[j - 1]); --j) cand_[j] = cand_[j - 1];
    cand_[j] = c;
  }
}

SURFALIGN_WIDE double Matcher::greedy(double normaliser, Match* out) {
  sort_candidates();
  accepted_.clear();
  const size_t kmax = std::min(ref_.x.size(), probe_.x.size());
  const double log_n = std::log(normaliser);
  double s2 = 0.0, sw = 0.0, best = -std::numeric_limits<double>::infinity(), best_rmsd = 0.0,
         best_w = 0.0;
  size_t best_k = 0;
  for (const Candidate& c : cand_) {
    if (ref_used_[c.p] || probe_used_[c.q]) continue;
    ref_used_[c.p] = probe_used_[c.q] = 1;
    accepted_.emplace_back(c.p, c.q);
    s2 += (ref_.x[c.p] - y_[c.q]).squaredNorm();
    sw += tables_.weight[ref_.cls[c.p]][probe_.cls[c.q]];
    const size_t k = accepted_.size();
    if (k >= 3) {
      const double rmsd = std::sqrt(s2 / k);
      const double log_score = log_weight(sw) - log_n - o_.alpha * rmsd;  // log of eq. (2)
      if (log_score > best) {
        best = log_score;
        best_k = k;
        best_rmsd = rmsd;
        best_w = sw;
      }
    }
    if (k == kmax) break;
  }
  for (const auto& [p, q] : accepted_) ref_used_[p] = probe_used_[q] = 0;
  if (best_k < 3) return 0.0;
  out->pairs.assign(accepted_.begin(), accepted_.begin() + best_k);
  out->rmsd = best_rmsd;
  out->weight = best_w;
  out->score = std::exp(best);
  return out->score;
}

// Min-cost matchings of every size k = 1, 2, ... by successive shortest augmenting paths
// (Dijkstra with potentials; costs key² >= 0), each the cheapest matching of its size
// among the candidates; the best-scoring size is kept. Each Dijkstra stops when it
// reaches the sink; nodes not settled by then take the sink's distance in the potential
// update, which keeps every reduced cost >= 0.
double Matcher::exact(double normaliser, Match* out) {
  ExactBuffers& b = exact_buffers_;
  const int n_probe = probe_.size(), n_ref = ref_.size();
  b.node_of_probe.assign(n_probe, -1);
  b.node_of_ref.assign(n_ref, -1);
  // nodes: 0 source, probes, references, sink
  int n_nodes = 1;
  for (const Candidate& c : cand_)
    if (b.node_of_probe[c.q] < 0) b.node_of_probe[c.q] = n_nodes++;
  const int first_ref = n_nodes;
  for (const Candidate& c : cand_)
    if (b.node_of_ref[c.p] < 0) b.node_of_ref[c.p] = n_nodes++;
  const int sink = n_nodes++;
  // edges in pairs (e, e ^ 1 its reverse), adjacency as CSR
  const int n_edges = 2 * ((first_ref - 1) + (sink - first_ref) + static_cast<int>(cand_.size()));
  b.to.resize(n_edges);
  b.cap.resize(n_edges);
  b.cost.resize(n_edges);
  b.cand.resize(n_edges);
  b.start.assign(n_nodes + 1, 0);
  int e = 0;
  auto add = [&](int u, int v, double cost, int cand) {
    b.to[e] = v, b.cap[e] = 1, b.cost[e] = cost, b.cand[e] = cand, ++b.start[u + 1], ++e;
    b.to[e] = u, b.cap[e] = 0, b.cost[e] = -cost, b.cand[e] = cand, ++b.start[v + 1], ++e;
  };
  for (int v = 1; v < first_ref; ++v) add(0, v, 0.0, -1);
  for (int v = first_ref; v < sink; ++v) add(v, sink, 0.0, -1);
  b.d2.resize(cand_.size());
  for (size_t i = 0; i < cand_.size(); ++i) {
    const Candidate& c = cand_[i];
    b.d2[i] = (ref_.x[c.p] - y_[c.q]).squaredNorm();
    add(b.node_of_probe[c.q], b.node_of_ref[c.p], static_cast<double>(c.key) * c.key, static_cast<int>(i));
  }
  for (int v = 0; v < n_nodes; ++v) b.start[v + 1] += b.start[v];
  b.adj.resize(n_edges);
  b.fill.assign(b.start.begin(), b.start.end() - 1);
  for (int k = 0; k < n_edges; ++k) b.adj[b.fill[b.to[k ^ 1]]++] = k;  // edge k leaves to[k ^ 1]

  const double inf = std::numeric_limits<double>::infinity();
  b.pot.assign(n_nodes, 0.0);
  b.dist.resize(n_nodes);
  b.prev.resize(n_nodes);
  b.done.resize(n_nodes);
  using Item = std::pair<double, int>;
  std::vector<Item>& heap = b.heap;
  const size_t kmax = std::min(ref_.x.size(), probe_.x.size());
  const double log_n = std::log(normaliser);
  double s2 = 0.0, sw = 0.0, best = -inf, best_rmsd = 0.0, best_w = 0.0;
  for (size_t k = 1; k <= kmax; ++k) {
    std::fill(b.dist.begin(), b.dist.end(), inf);
    std::fill(b.done.begin(), b.done.end(), 0);
    b.dist[0] = 0.0;
    heap.clear();
    heap.push_back({0.0, 0});
    while (!heap.empty()) {
      std::pop_heap(heap.begin(), heap.end(), std::greater<Item>());
      const auto [du, u] = heap.back();
      heap.pop_back();
      if (b.done[u]) continue;
      b.done[u] = 1;
      if (u == sink) break;
      for (int i = b.start[u]; i < b.start[u + 1]; ++i) {
        const int ed = b.adj[i];
        if (b.cap[ed] <= 0) continue;
        const int v = b.to[ed];
        const double nd = du + b.cost[ed] + b.pot[u] - b.pot[v];
        if (nd < b.dist[v] - 1e-12) {
          b.dist[v] = nd;
          b.prev[v] = ed;
          heap.push_back({nd, v});
          std::push_heap(heap.begin(), heap.end(), std::greater<Item>());
        }
      }
    }
    if (!b.done[sink]) break;
    const double ds = b.dist[sink];
    for (int v = 0; v < n_nodes; ++v) b.pot[v] += std::min(b.dist[v], ds);
    for (int v = sink; v != 0; v = b.to[b.prev[v] ^ 1]) {
      const int ed = b.prev[v];
      b.cap[ed] -= 1;
      b.cap[ed ^ 1] += 1;
      // probe→reference adds a pair, reference→probe takes one back
      if (b.cand[ed] >= 0) {
        const double sign = (ed & 1) ? -1.0 : 1.0;
        const Candidate& c = cand_[b.cand[ed]];
        s2 += sign * b.d2[b.cand[ed]];
        sw += sign * tables_.weight[ref_.cls[c.p]][probe_.cls[c.q]];
      }
    }
    if (k < 3) continue;
    const double rmsd = std::sqrt(std::max(s2, 0.0) / k);
    const double log_score = std::log(std::max(sw, 1e-300)) - log_n - o_.alpha * rmsd;
    if (log_score > best) {
      best = log_score;
      best_rmsd = rmsd;
      best_w = sw;
      out->pairs.clear();
      for (size_t i = 0; i < cand_.size(); ++i)  // forward candidate edges carrying flow
        if (b.cap[2 * ((first_ref - 1) + (sink - first_ref) + i)] == 0)
          out->pairs.emplace_back(cand_[i].p, cand_[i].q);
    }
  }
  if (out->pairs.size() < 3) {
    out->pairs.clear();
    return 0.0;
  }
  std::sort(out->pairs.begin(), out->pairs.end(), [&](const auto& x, const auto& y) {
    return (ref_.x[x.first] - y_[x.second]).squaredNorm() < (ref_.x[y.first] - y_[y.second]).squaredNorm();
  });
  out->rmsd = best_rmsd;
  out->weight = best_w;
  out->score = std::exp(best);
  return out->score;
}

Rigid Matcher::refit(const Match& m) const {
  KabschSums sums;
  for (const auto& [p, q] : m.pairs) sums.add(ref_.x[p], probe_.x[q], tables_.weight[ref_.cls[p]][probe_.cls[q]]);
  return sums.solve();
}

Match Matcher::iterate(const Rigid& T0, const std::vector<int32_t>* subset, double normaliser,
                       int max_iterations, double give_up_below) {
  Match* best = &scratch_[0];
  Match* trial = &scratch_[1];
  match(T0, subset, normaliser, best);
  int it = 1;
  while (it < max_iterations && best->pairs.size() >= 3) {
    if (it >= 2 && best->score < give_up_below) break;
    const Rigid T = refit(*best);
    match(T, subset, normaliser, trial);
    ++it;
    const bool better = trial->score > best->score;
    const bool enough = trial->score > best->score + o_.epsilon;
    if (better) std::swap(best, trial);
    if (!enough) break;
  }
  best->iterations = it;
  return *best;
}

}  // namespace detail
}  // namespace surfalign
