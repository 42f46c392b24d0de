// The last refinement and the final score (docs: "refinement and the final score").
// Matching two samplings leaves the pose as precise as their spacing allows; fitting the
// probe's matched points onto the reference's exact SES (Chen & Medioni 1992: point to
// the tangent plane at its closest point, linearised, solved as one 6×6 system a round)
// removes that, since the SES does not depend on how either surface was sampled. The
// score reads the same exact surfaces, so it too is free of the sampling.
#include "refine.hpp"

#include "grid_cell.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace surfalign::detail {

namespace {

// Å beyond the farthest distance the refinement or the score asks about, so every query
// they make is resolved exactly (SesDistance clamps beyond its band).
constexpr double kBandMargin = 0.5;
// A round moves the points by less than this (Å, at the region's radius): converged.
// Small against every threshold a pose is judged by (0.5 Å for a copy or a conformer,
// 1 Å for a fragment), and the rounds after such a step move the points by less still:
// what they would add is below what the score and the ascent that follows resolve.
constexpr double kConverged = 0.05;
// Tikhonov weight, relative to the mean diagonal of the normal equations: the motions a
// patch leaves free (sliding along a cylinder, turning about a sphere's centre) stay
// where the matching put them instead of drifting on rounding.
constexpr double kDamping = 1e-6;
// The fewest points that can fix the six degrees of freedom.
constexpr int kMinFitPoints = 6;
// The fit reads at most this many of the matched points, spread evenly over them (a
// farthest-point subset): the exact surface, not their number, sets the precision, and
// each costs a distance query a round.
constexpr int kMaxFitPoints = 24;
// Å: beyond() decides "deeper than the cut" with this to spare, so rounding never drops
// a point the exact query would keep.
constexpr double kBoundSlack = 1e-9;
// Å: the edge of beyond()'s cells (a point's cell then lists about a quarter of a
// ligand's atoms), and how near a SAS sphere must come to a cell to be listed in it.
constexpr double kCellEdge = 1.5;
constexpr double kCellSlack = 1e-6;

double sqr(double x) { return x * x; }

// Whether y is surely farther than `cut` from the SES, or outside the SAS, from the atoms
// alone: outside every SAS sphere the query finds no probe position (the sphere test is
// the one SesDistance makes), and a point deeper than d in a van der Waals sphere is at
// least d inside the SES (no probe centre comes nearer than r_i + r_p to atom i). Those
// points count neither in the fit nor in the score, and a query costs far more.
// The atoms whose SAS sphere can hold y, in order: [*first, *last) of its cell; false
// when y lies outside the grid (and so outside every SAS sphere); first = null without a
// grid (every atom can).
bool cell_of(const ExactSurface& surface, const Eigen::Vector3d& y, const int32_t** first, const int32_t** last) {
  *first = *last = nullptr;
  if (surface.cell_start.empty()) return true;
  const Eigen::Vector3d u = (y - surface.lo) / surface.cell_edge;
  if (!(u.minCoeff() >= 0.0 && u[0] < surface.nx && u[1] < surface.ny && u[2] < surface.nz)) return false;
  const size_t c = (static_cast<size_t>(u[2]) * surface.ny + static_cast<size_t>(u[1])) * surface.nx +
                   static_cast<size_t>(u[0]);
  *first = surface.cell_atoms.data() + surface.cell_start[c];
  *last = surface.cell_atoms.data() + surface.cell_start[c + 1];
  return true;
}

// Every atom of the cell is tested, with no branch: whether a point lies in an atom's SAS
// sphere, and deep enough in it, is in no order a branch predicts, and the lists are
// short (the answer is the same as stopping at the first atom deep enough).
SURFALIGN_WIDE bool beyond(const ExactSurface& surface, const Eigen::Vector3d& y, double cut) {
  bool in_sas = false, deep_in = false;
  const int32_t* first;
  const int32_t* last;
  if (!cell_of(surface, y, &first, &last)) return true;
  const size_t n = first ? static_cast<size_t>(last - first) : surface.atoms.size();
  for (size_t k = 0; k < n; ++k) {
    const ExactSurface::Atom& a = surface.atoms[first ? first[k] : k];
    const double d2 = (y - a.c).squaredNorm();
    const double deep = a.r - cut - kBoundSlack;
    const bool inside = d2 < a.R2;
    in_sas |= inside;
    deep_in |= inside & (deep > 0.0) & (d2 < deep * deep);
  }
  return deep_in || !in_sas;
}

// The atom whose SAS sphere holds x deepest, as SesDistance::nearest_atom_cached finds
// it (same order, same arithmetic), without the cell of the query cache it would set up
// for x, a closest point that few other queries come near.
int nearest_atom(const ExactSurface& surface, const Eigen::Vector3d& x) {
  // the deepest sphere is one of those x's cell lists, met in the same order
  const int32_t* first;
  const int32_t* last;
  if (cell_of(surface, x, &first, &last) && first) {
    double deepest = 0.0;
    int atom = -1;
    for (const int32_t* k = first; k != last; ++k) {
      const ExactSurface::Atom& at = surface.atoms[*k];
      const double d2 = (x - at.c).squaredNorm(), len = std::sqrt(d2);
      if (d2 >= at.R2) continue;
      if (at.R - len > deepest) deepest = at.R - len, atom = *k;
    }
    if (atom >= 0) return atom;
  }
  double deepest = 0.0, nearest = std::numeric_limits<double>::infinity();
  int atom = -1, outside = -1;
  for (size_t a = 0; a < surface.atoms.size(); ++a) {
    const ExactSurface::Atom& at = surface.atoms[a];
    const double d2 = (x - at.c).squaredNorm(), len = std::sqrt(d2);
    if (len - at.R < nearest) nearest = len - at.R, outside = static_cast<int>(a);  // nearest_atom()
    if (d2 >= at.R2) continue;
    if (at.R - len > deepest) deepest = at.R - len, atom = static_cast<int>(a);
  }
  return atom >= 0 ? atom : outside;
}

// The closest point s of the surface to y and the outward normal m there, from the
// nearest probe position; false where y is beyond the band or outside the SAS. Unlike
// SesDistance::project() it does not test that the closest point is unique (a second
// query): next to a crease either side's normal serves the fit and the score alike.
// The points of another molecule come a few to a cell of the query cache, so they take
// the sparse query.
bool closest(const SesDistance& surface, const Eigen::Vector3d& y, int slot, Eigen::Vector3d* s,
             Eigen::Vector3d* m) {
  const SesQuery q = surface.query_sparse(y, slot);
  if (!q.has_probe) return false;
  const Eigen::Vector3d to_probe = q.probe - y;
  const double len = to_probe.norm();
  if (!(len > 0.0)) return false;
  *m = to_probe / len;
  *s = y - q.value * *m;
  return true;
}

// The cells of beyond(): each lists every atom whose SAS sphere comes within
// kCellSlack of it (so rounding in the cell a point falls in never hides a sphere that
// holds it), in the atoms' order. A few hundred cells of a ligand, built with the
// reference once; at most 8 per atom + 4096 for any.
void atom_cells(ExactSurface* s) {
  if (s->atoms.empty()) return;
  Eigen::Vector3d lo = s->atoms[0].c, hi = lo;
  for (const ExactSurface::Atom& a : s->atoms) {
    lo = lo.cwiseMin(a.c - Eigen::Vector3d::Constant(a.R));
    hi = hi.cwiseMax(a.c + Eigen::Vector3d::Constant(a.R));
  }
  lo -= Eigen::Vector3d::Constant(kCellSlack);
  hi += Eigen::Vector3d::Constant(kCellSlack);
  // atoms far apart (fragments of one record): the cells grow, as SesDistance's do
  const Eigen::Vector3d span = hi - lo;
  const double h = detail::capped_cell_edge(kCellEdge, span, s->atoms.size(), [&span](double edge) {
    return std::ceil(span[0] / edge) * std::ceil(span[1] / edge) * std::ceil(span[2] / edge);
  });
  s->lo = lo;
  s->cell_edge = h;
  s->nx = static_cast<int>(std::ceil((hi[0] - lo[0]) / h));
  s->ny = static_cast<int>(std::ceil((hi[1] - lo[1]) / h));
  s->nz = static_cast<int>(std::ceil((hi[2] - lo[2]) / h));
  const size_t cells = static_cast<size_t>(s->nx) * s->ny * s->nz;
  std::vector<std::vector<int32_t>> lists(cells);
  for (size_t k = 0; k < s->atoms.size(); ++k) {
    const ExactSurface::Atom& a = s->atoms[k];
    const double reach = a.R + kCellSlack;
    int from[3], to[3];
    const int n[3] = {s->nx, s->ny, s->nz};
    for (int d = 0; d < 3; ++d) {
      from[d] = std::max(0, static_cast<int>(std::floor((a.c[d] - reach - lo[d]) / h)));
      to[d] = std::min(n[d] - 1, static_cast<int>(std::floor((a.c[d] + reach - lo[d]) / h)));
    }
    for (int z = from[2]; z <= to[2]; ++z)
      for (int y = from[1]; y <= to[1]; ++y)
        for (int x = from[0]; x <= to[0]; ++x) {
          // the squared distance from the centre to the cell's box
          const int i[3] = {x, y, z};
          double d2 = 0.0;
          for (int d = 0; d < 3; ++d) {
            const double b0 = lo[d] + i[d] * h, b1 = b0 + h;
            const double e = a.c[d] < b0 ? b0 - a.c[d] : (a.c[d] > b1 ? a.c[d] - b1 : 0.0);
            d2 += e * e;
          }
          if (d2 < reach * reach) lists[(static_cast<size_t>(z) * s->ny + y) * s->nx + x].push_back(static_cast<int32_t>(k));
        }
  }
  s->cell_start.assign(1, 0);
  s->cell_start.reserve(cells + 1);
  for (const auto& l : lists) {
    s->cell_atoms.insert(s->cell_atoms.end(), l.begin(), l.end());
    s->cell_start.push_back(static_cast<int32_t>(s->cell_atoms.size()));
  }
}

}  // namespace

ExactSurface exact_surface(const SurfaceDescriptor& d, const AlignOptions& o, bool with_ses) {
  ExactSurface s;
  if (!d.point_area.empty())
    s.area = d.point_area;
  else
    s.area.assign(d.points.size(), 1.0);
  for (double a : s.area) s.total_area += a;
  if (d.ses_atoms.empty() || !(d.probe_radius > 0.0)) return s;
  for (size_t a = 0; a < d.ses_atoms.size(); ++a) {
    const double R = d.ses_radii[a] + d.probe_radius;
    s.atoms.push_back({d.ses_atoms[a], d.ses_radii[a], R, R * R});
  }
  if (with_ses) {
    s.ses = std::make_unique<SesDistance>(d.ses_atoms, d.ses_radii, d.probe_radius,
                                          std::max(o.surface_cut, o.contact_tolerance) + kBandMargin);
    atom_cells(&s);
  }
  s.atom_class.assign(d.ses_atoms.size(), 0);
  if (d.point_class.empty()) return s;
  // the nearest van der Waals sphere, as SesDistance::nearest_atom finds it: the few
  // hundred points of a ligand against its atoms cost less than building the function
  std::vector<int32_t> atom(d.points.size());
  std::vector<std::array<int, 128>> votes(d.ses_atoms.size());
  for (auto& v : votes) v.fill(0);
  for (size_t i = 0; i < d.points.size(); ++i) {
    double best = std::numeric_limits<double>::max();
    for (size_t a = 0; a < d.ses_atoms.size(); ++a) {
      const double e = (d.points[i] - d.ses_atoms[a]).norm() - d.ses_radii[a];
      if (e < best) best = e, atom[i] = static_cast<int32_t>(a);
    }
    ++votes[atom[i]][d.point_class[i] & 127];
  }
  for (size_t a = 0; a < votes.size(); ++a)
    s.atom_class[a] = static_cast<uint8_t>(std::max_element(votes[a].begin(), votes[a].end()) - votes[a].begin());
  s.point_class.resize(d.points.size());
  for (size_t i = 0; i < d.points.size(); ++i) s.point_class[i] = s.atom_class[atom[i]];
  return s;
}

void cache_surface(ExactSurface* s) {
  if (!s->ses || s->cell_start.empty()) return;
  s->ses->cache_region(s->lo, s->lo + s->cell_edge * Eigen::Vector3d(s->nx, s->ny, s->nz));
}

SlotPool::Lease::Lease(SlotPool& pool) : pool_(pool), slot_(-1) {
  std::unique_lock<std::mutex> lock(pool_.mutex_);
  pool_.freed_.wait(lock, [&] {
    for (int i = 0; i < SesDistance::kCacheSlots; ++i)
      if (!pool_.busy_[i]) {
        slot_ = i;
        return true;
      }
    return false;
  });
  pool_.busy_[slot_] = true;
}

SlotPool::Lease::~Lease() {
  {
    std::lock_guard<std::mutex> lock(pool_.mutex_);
    pool_.busy_[slot_] = false;
  }
  pool_.freed_.notify_one();
}

SURFALIGN_WIDE SurfaceFit fit_to_surface(const ExactSurface& surface, int slot, const PointSet& probe,
                                         const std::vector<double>& area, const std::vector<int32_t>& region,
                                         const Rigid& T0, const AlignOptions& o) {
  SurfaceFit f;
  f.T = T0;
  if (region.empty()) return f;
  std::vector<int32_t> subset;
  {
    std::vector<Eigen::Vector3d> x;
    x.reserve(region.size());
    for (int32_t q : region) x.push_back(probe.x[q]);
    const std::vector<int32_t> pick = farthest_point_subset(x, kMaxFitPoints);
    for (int32_t i : pick) subset.push_back(region[i]);
  }
  const std::vector<int32_t>& fitted = subset.empty() ? region : subset;
  const double cut2 = sqr(o.surface_cut), cos_cut = std::cos(o.surface_cut_angle * M_PI / 180.0);
  const bool normals = !probe.n.empty();
  using Vector6d = Eigen::Matrix<double, 6, 1>;
  using Matrix6d = Eigen::Matrix<double, 6, 6>;
  bool converged = false;
  SurfaceAnswers& last = f.last;
  for (int it = 0;; ++it) {
    last.point.clear(), last.found.clear(), last.s.clear(), last.m.clear();
    // rotations about the region's centroid keep the two halves of the step apart
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    double wc = 0.0;
    for (int32_t q : fitted) {
      c += area[q] * f.T(probe.x[q]);
      wc += area[q];
    }
    c /= wc;
    double radius2 = 0.0;
    Matrix6d A = Matrix6d::Zero();
    Vector6d b = Vector6d::Zero();
    int k = 0;
    for (int32_t q : fitted) {
      const Eigen::Vector3d y = f.T(probe.x[q]);
      Eigen::Vector3d s = Eigen::Vector3d::Zero(), m = Eigen::Vector3d::Zero();
      if (beyond(surface, y, o.surface_cut)) continue;
      const bool found = closest(*surface.ses, y, slot, &s, &m);
      last.point.push_back(q), last.found.push_back(found), last.s.push_back(s), last.m.push_back(m);
      if (!found) continue;
      const Eigen::Vector3d d = y - s;
      if (d.squaredNorm() > cut2) continue;
      if (normals && m.dot(f.T.R * probe.n[q]) < cos_cut) continue;
      Vector6d J;
      J.head<3>() = (y - c).cross(m);
      J.tail<3>() = m;
      const double w = area[q];
      A.noalias() += w * J * J.transpose();
      b.noalias() -= (w * m.dot(d)) * J;
      radius2 = std::max(radius2, (y - c).squaredNorm());
      ++k;
    }
    f.iterations = it;
    f.pairs = k;
    if (converged || it >= o.surface_iterations || k < kMinFitPoints) break;
    A.diagonal().array() += kDamping * A.trace() / 6.0;
    const Vector6d x = A.ldlt().solve(b);
    if (!x.allFinite()) break;
    const Eigen::Vector3d w = x.head<3>(), v = x.tail<3>();
    const double angle = w.norm();
    const Eigen::Matrix3d Rw =
        angle > 0.0 ? Eigen::AngleAxisd(angle, w / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
    f.T.R = Rw * f.T.R;
    f.T.t = Rw * (f.T.t - c) + c + v;
    converged = angle * std::sqrt(radius2) + v.norm() < kConverged;
  }
  // in the order of the points, which the score walks
  std::vector<int32_t> order(last.point.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int32_t>(i);
  std::sort(order.begin(), order.end(), [&](int32_t a, int32_t b) { return last.point[a] < last.point[b]; });
  SurfaceAnswers sorted;
  for (int32_t i : order) {
    sorted.point.push_back(last.point[i]), sorted.found.push_back(last.found[i]);
    sorted.s.push_back(last.s[i]), sorted.m.push_back(last.m[i]);
  }
  f.last = std::move(sorted);
  return f;
}

namespace {

struct Cover {
  double sum = 0.0;                      // Σ of what the points cover
  double area = 0.0, area_d2 = 0.0;      // Σ a_i and Σ a_i·d_i² over the points that cover some
  bool short_of = false;                 // stopped: the sum cannot reach the need
};

// Σ over the points of `pts` (moved into the frame of `other` by M) of what each covers
// of other's surface (SurfaceOverlap's formula), and the distances of those that cover
// some; known (may be null): answers of the surface at M for some of the points, the
// same a query would give. need > 0: stops (short_of) once the sum so far and the areas
// of the points left that may cover any (each covers at most its area) fall short of it.
SURFALIGN_WIDE Cover covered(const ExactSurface& other, int slot, const PointSet& pts, const ExactSurface& own,
                             const Rigid& M, const AlignOptions& o, const SurfaceAnswers* known, double need) {
  const std::vector<double>& area = own.area;
  const SesDistance& surface = *other.ses;
  const double tau2 = sqr(o.contact_tolerance);
  const bool classes = o.match_classes;
  const size_t n_known = known ? known->point.size() : 0;
  size_t k = 0;
  Cover c;
  // what point i, at y in other's frame and near enough to cover some, covers
  auto add = [&](int i, const Eigen::Vector3d& y) {
    Eigen::Vector3d s, m;
    while (k < n_known && known->point[k] < i) ++k;
    if (k < n_known && known->point[k] == i) {
      if (!known->found[k]) return;
      s = known->s[k], m = known->m[k];
    } else if (!closest(surface, y, slot, &s, &m)) {
      return;
    }
    const double d2 = (y - s).squaredNorm();
    if (d2 >= tau2) return;
    double w = area[i] * (1.0 - d2 / tau2);
    if (!pts.n.empty()) w *= std::max(0.0, m.dot(M.R * pts.n[i]));
    if (!(w > 0.0)) return;
    if (classes && !own.point_class.empty() && !other.atom_class.empty() &&
        !classes_compatible(own.point_class[i], other.atom_class[nearest_atom(other, s)]))
      return;
    c.sum += w;
    c.area += area[i];
    c.area_d2 += area[i] * d2;
  };
  if (!(need > 0.0)) {  // no stop asked for: one pass
    for (int i = 0; i < pts.size(); ++i) {
      const Eigen::Vector3d y = M(pts.x[i]);
      if (!beyond(other, y, o.contact_tolerance)) add(i, y);
    }
    return c;
  }
  // the points near enough to cover any, and what they could cover at most
  std::vector<Eigen::Vector3d> ys;
  std::vector<int32_t> near;
  double left = 0.0;
  ys.reserve(pts.size());
  near.reserve(pts.size());
  for (int i = 0; i < pts.size(); ++i) {
    const Eigen::Vector3d y = M(pts.x[i]);
    if (beyond(other, y, o.contact_tolerance)) continue;
    ys.push_back(y);
    near.push_back(i);
    left += area[i];
  }
  for (size_t j = 0; j < near.size(); ++j) {
    if (c.sum + left < need) {
      c.short_of = true;
      return c;
    }
    left -= area[near[j]];
    add(near[j], ys[j]);
  }
  return c;
}

}  // namespace

SurfaceOverlap overlap(const ExactSurface& ref_surface, int ref_slot, const PointSet& probe,
                       const ExactSurface& probe_surface, const Rigid& T, const AlignOptions& o,
                       const SurfaceFit* fit, double need, bool* short_of) {
  if (short_of) *short_of = false;
  SurfaceOverlap out;
  out.reference_area = ref_surface.total_area;
  out.probe_area = probe_surface.total_area;
  const double a_p = out.probe_area, a_r = out.reference_area;
  if (!ref_surface.ses || !(a_p > 0.0 && a_r > 0.0)) return out;
  // the fit's last answers hold where it queried at this very pose (the same y, bit for bit)
  const bool same_pose = fit && fit->T.R == T.R && fit->T.t == T.t;
  const Cover c = covered(ref_surface, ref_slot, probe, probe_surface, T, o, same_pose ? &fit->last : nullptr,
                          short_of ? need : 0.0);
  if (c.short_of) {
    *short_of = true;
    return out;
  }
  out.probe_on_reference = c.sum;
  if (c.area > 0.0) out.contact_rmsd = std::sqrt(c.area_d2 / c.area);
  // C <= A_P holds but for rounding (the sums run in different orders): bounded here
  out.shared_area = std::min({out.probe_on_reference, a_r, a_p});
  const double beta = o.tversky_probe_weight;
  out.similarity = std::min(1.0, out.shared_area / (a_p + a_r - out.shared_area));
  out.tversky = std::min(1.0, out.shared_area / (beta * a_p + (1.0 - beta) * a_r));
  return out;
}

}  // namespace surfalign::detail
