// Exact SES distance: features of the SAS boundary (exposed spheres, circles, triple
// points) are found once; a query takes the nearest unburied candidate among them.
#include "grid_cell.hpp"
#include "root_bound.hpp"
#include "simd.hpp"
#include "surfalign/ses.hpp"
#include "surfalign/validate.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <thread>
#include <unordered_map>
#include <unordered_set>

namespace surfalign {

using Eigen::Vector3d;
using detail::cube_half_diagonal;

namespace {

struct Sphere {
  Vector3d c;
  double R = 0, R2 = 0;
  bool candidate = true;  // some part of it is exposed
};

struct Circle {
  int i = 0, j = 0;
  Vector3d centre, axis;
  double radius = 0;
  std::vector<int> buriers;  // spheres (other than i, j) meeting both i and j
};

struct TriplePoint {
  Vector3d p;
};

// Spheres that contain p (strictly, with a relative tolerance) among `which`.
inline bool buried(const Vector3d& p, const std::vector<int>& which, const std::vector<Sphere>& s,
                   int skip_a, int skip_b) {
  for (int k : which) {
    if (k == skip_a || k == skip_b) continue;
    if ((p - s[k].c).squaredNorm() < s[k].R2 * (1.0 - 1e-10)) return true;
  }
  return false;
}

// Where x lies against a circle (centre, unit axis, radius): `along` the axis, and w
// in the circle's plane, |w| = wl. Its distance to the circle is
// sqrt(along^2 + (wl - radius)^2), and its nearest point of the circle
// centre + w radius / wl (any point of it, on the axis).
struct CircleFoot {
  double along, wl;
  Vector3d w;
  double squared_distance(double radius) const {
    const double off = wl - radius;
    return along * along + off * off;
  }
};
inline CircleFoot circle_foot(const Vector3d& x, const Vector3d& centre, const Vector3d& axis) {
  const Vector3d u = x - centre;
  CircleFoot f;
  f.along = u.dot(axis);
  f.w = u - f.along * axis;
  f.wl = f.w.norm();
  return f;
}

// Uniform cell hash over sphere centres.
struct CellHash {
  Vector3d lo;
  double cell = 4.0;
  int nx = 1, ny = 1, nz = 1;
  std::vector<std::vector<int>> cells;

  void build(const std::vector<Sphere>& s) {
    Vector3d mn = s[0].c, mx = s[0].c;
    for (const auto& a : s) {
      mn = mn.cwiseMin(a.c);
      mx = mx.cwiseMax(a.c);
    }
    lo = mn;
    // Atoms far apart would make most cells empty (and the counts overflow an int)
    const Vector3d span = mx - mn;
    cell = detail::capped_cell_edge(cell, span, s.size(), [&span](double c) {
      return (std::floor(span.x() / c) + 1) * (std::floor(span.y() / c) + 1) *
             (std::floor(span.z() / c) + 1);
    });
    Vector3d ext = span / cell;
    nx = static_cast<int>(ext.x()) + 1;
    ny = static_cast<int>(ext.y()) + 1;
    nz = static_cast<int>(ext.z()) + 1;
    cells.assign(static_cast<size_t>(nx) * ny * nz, {});
    for (int i = 0; i < static_cast<int>(s.size()); ++i) cells[index_of(s[i].c)].push_back(i);
  }
  // Clamped in floating point first: a far (or non-finite) point must not overflow the cast.
  int clampi(double v, int n) const {
    v = std::floor(v);
    if (!(v > 0)) return 0;
    if (v >= n - 1) return n - 1;
    return static_cast<int>(v);
  }
  size_t index_of(const Vector3d& p) const {
    Vector3d q = (p - lo) / cell;
    return (static_cast<size_t>(clampi(q.z(), nz)) * ny + clampi(q.y(), ny)) * nx + clampi(q.x(), nx);
  }
  // Calls fn(i) for every sphere whose centre lies within r of p (a superset).
  template <typename F>
  void around(const Vector3d& p, double r, F&& fn) const {
    Vector3d a = (p - lo) / cell, rr = Vector3d::Constant(r / cell);
    int x0 = clampi(a.x() - rr.x(), nx), x1 = clampi(a.x() + rr.x(), nx);
    int y0 = clampi(a.y() - rr.y(), ny), y1 = clampi(a.y() + rr.y(), ny);
    int z0 = clampi(a.z() - rr.z(), nz), z1 = clampi(a.z() + rr.z(), nz);
    // Cells beyond the grid are clamped onto its border, so nothing is missed.
    for (int z = z0; z <= z1; ++z)
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x)
          for (int i : cells[(static_cast<size_t>(z) * ny + y) * nx + x]) fn(i);
  }
};

}  // namespace

struct SesDistance::Impl {
  double rp = 1.4, band = 1.0, reach = 2.4;  // reach = rp + band: farthest distance we resolve
  double max_R = 0;
  std::vector<Sphere> s;
  std::vector<std::vector<int>> nbr;
  std::vector<Circle> circles;
  std::vector<std::vector<int>> circles_of;   // listed under the lower sphere index
  std::vector<TriplePoint> points;
  std::vector<std::vector<int>> points_of;    // listed under the lowest sphere index
  CellHash hash;

  // The only spheres that can bury a point of sphere i are its neighbours (they must
  // overlap it), and a point of circle (i, j) only spheres meeting both: the burial
  // test of a candidate scans those, packed as (centre, R^2 (1 - 1e-10)).
  struct Burier {
    Vector3d c;
    double limit;  // R^2 (1 - 1e-10): the burial test
    double inner;  // R (1 - 1e-9): a safe radius for bounds that hold on a region
  };
  std::vector<Burier> buriers;
  std::vector<int> sphere_buriers, circle_buriers;  // offsets into buriers, n + 1 each

  bool buried_by(const Vector3d& p, int from, int to) const {
    for (int k = from; k < to; ++k)
      if ((p - buriers[k].c).squaredNorm() < buriers[k].limit) return true;
    return false;
  }

  // The features near a region, gathered once and reused for many queries. Besides
  // the indices, eval() reads packed copies of the features, in the same order, so a
  // query walks a few contiguous arrays. A sphere's centre and radii are held apart
  // from the rest (Local::cx ... R2): every query measures x against every sphere, a
  // pass that runs in vector lanes only over separate arrays.
  struct LocalSphere {
    bool candidate;
    int from, to;  // its buriers
    int atom;      // its index
  };
  struct LocalCircle {
    Vector3d centre, axis;
    double radius;
    int a, b;      // local indices of its two spheres
    int from, to;  // its buriers
  };
  // eval()'s per-query values per local sphere, as long as the most spheres of a cell
  // it served.
  struct Scratch {
    std::vector<double> d2, depth;
    void fit(size_t spheres) {
      if (d2.size() < spheres) d2.resize(spheres), depth.resize(spheres);
    }
  };
  struct Local {
    std::vector<int> spheres, circles, points;
    std::vector<double> cx, cy, cz, R, R2;  // per local sphere, in the order of ls
    std::vector<LocalSphere> ls;
    std::vector<LocalCircle> lc;
    std::vector<Vector3d> lp;
    Scratch own;  // for a query of this cell alone (a slot's scratch serves its caches)
    std::vector<int> scratch;

    Vector3d centre(int a) const { return Vector3d(cx[a], cy[a], cz[a]); }
    void add_sphere(const Vector3d& c, double r, double r2, const LocalSphere& sp) {
      cx.push_back(c.x()), cy.push_back(c.y()), cz.push_back(c.z()), R.push_back(r), R2.push_back(r2);
      ls.push_back(sp);
    }
    void clear_spheres() {
      cx.clear(), cy.clear(), cz.clear(), R.clear(), R2.clear();
      ls.clear();
    }
    void copy_spheres(const Local& from) {
      cx = from.cx, cy = from.cy, cz = from.cz, R = from.R, R2 = from.R2;
      ls = from.ls;
    }
  };

  // Two levels: 3.2 Å cells gather their features from the atom hash and prune them;
  // their 0.8 Å children, where queries look, prune the parent's lists again (the
  // smaller the cell, the fewer features can be nearest for some point of it, but the
  // more cells to set up; 0.8 Å was measured best).
  static constexpr double kCacheCell = 0.8;
  // The parent level: four small cells along each axis (cell indices >> 2).
  static constexpr double kCoarseCell = 4 * kCacheCell;
  struct CacheSlot {
    std::unordered_map<long long, Local> cache, coarse_cache;
    Local uncached;  // for a point beyond the keys' range, and a coarse cell's gathering
    Scratch scratch;  // eval()'s, for the cells a query of this slot reads
  };
  mutable CacheSlot slots[SesDistance::kCacheSlots];
  // The small cells cache_region() set up, the same for every slot and read-only after:
  // a slot reads them with its own scratch.
  std::unordered_map<long long, Local> shared;

  const Local* shared_cell(const Vector3d& x) const {
    if (shared.empty() || !has_key(x)) return nullptr;
    auto it = shared.find(cell_key(cell_index(x.x()), cell_index(x.y()), cell_index(x.z())));
    return it == shared.end() ? nullptr : &it->second;
  }
  // A slot's query: the one scratch of the slot, for whichever cell it reads, stays in
  // cache, where each cell's own would be another allocation to bring in.
  SesQuery eval_slot(const Vector3d& x, const Local& L, int slot) const {
    return eval(x, L, slots[slot].scratch);
  }

  // 21 bits per axis: cells within ±2^20 of the origin, ±838 km. ses_mesh works in
  // the molecule's own frame, so only queries far from any atom come near the edge.
  static constexpr long long kKeyHalfRange = 1 << 20;
  static long long cell_key(long long ix, long long iy, long long iz) {
    return ((iz + kKeyHalfRange) << 42) | ((iy + kKeyHalfRange) << 21) | (ix + kKeyHalfRange);
  }
  static bool has_key(const Vector3d& x) {
    const double limit = (kKeyHalfRange - 8) * kCacheCell;  // the parent cell too
    return std::abs(x.x()) < limit && std::abs(x.y()) < limit && std::abs(x.z()) < limit;
  }

  // The 3.2 Å cell holding the 0.8 Å cell (ix, iy, iz): floor division by four, also
  // for negative indices.
  Local& parent(long long ix, long long iy, long long iz, int slot) const {
    auto& coarse_cache = slots[slot].coarse_cache;
    const long long px = ix >> 2, py = iy >> 2, pz = iz >> 2;
    const long long pkey = cell_key(px, py, pz);
    auto pit = coarse_cache.find(pkey);
    if (pit != coarse_cache.end()) return pit->second;
    Local& P = coarse_cache[pkey];
    const Vector3d centre = cell_centre(px, py, pz, kCoarseCell);
    constexpr double r = cube_half_diagonal(kCoarseCell);
    Local& found = slots[slot].uncached;
    gather(centre, r, &found);
    prune(centre, r, found, &P);
    return P;
  }

  static long long cell_index(double v) { return static_cast<long long>(std::floor(v / kCacheCell)); }

  // A point beyond the cache keys' range (or NaN) is not cached: the features of this
  // point alone.
  Local& uncached(const Vector3d& x, int slot) const {
    gather(x, 0.0, &slots[slot].uncached);
    return slots[slot].uncached;
  }

  Local& cached(const Vector3d& x, int slot) const {
    if (!has_key(x)) return uncached(x, slot);
    auto& cache = slots[slot].cache;
    const long long ix = cell_index(x.x()), iy = cell_index(x.y()), iz = cell_index(x.z());
    const long long key = cell_key(ix, iy, iz);
    auto it = cache.find(key);
    if (it != cache.end()) return it->second;
    Local& P = parent(ix, iy, iz, slot);
    Local& L = cache[key];
    prune(cell_centre(ix, iy, iz), kCellReach, P, &L);
    return L;
  }

  // The centre of cell (ix, iy, iz) of a level (edge: kCacheCell or kCoarseCell), and
  // the reach of a small cell's points from its own (half its diagonal): a cell is its
  // parent's lists pruned to what can be nearest within that reach.
  static constexpr double kCellReach = cube_half_diagonal(kCacheCell);
  static Vector3d cell_centre(long long ix, long long iy, long long iz, double edge = kCacheCell) {
    return edge * Vector3d(ix + 0.5, iy + 0.5, iz + 0.5);
  }

  // For scattered queries: the 0.8 Å cell where one is set up already, else its parent,
  // whose longer lists cost a query a few times what the child's do, but far less than
  // setting up a child that no second query may visit.
  Local& sparse(const Vector3d& x, int slot) const {
    if (!has_key(x)) return uncached(x, slot);
    auto& cache = slots[slot].cache;
    const long long ix = cell_index(x.x()), iy = cell_index(x.y()), iz = cell_index(x.z());
    auto it = cache.find(cell_key(ix, iy, iz));
    if (it != cache.end()) return it->second;
    return parent(ix, iy, iz, slot);
  }

  // Keeps in `out` the features of `in` that can be nearest for some point within r of
  // q: with D(q) exact, D(x) <= D(q) + r, so a feature farther than D(q) + 2r from q
  // never wins. Every sphere containing a point of the cell passes the same test, so
  // "deepest sphere" and "inside the SAS" stay exact. A sphere or circle whose nearest
  // point is buried for the whole cell is dropped too (a sphere stays, as a
  // non-candidate, for the depths). From packed lists into packed lists, in order: a
  // coarse cell from what gather() found, a child cell from its parent.
  void prune(const Vector3d& q, double r, Local& in, Local* out) const {
    SesQuery c = eval(q, in);
    const size_t n = in.ls.size();
    if (!c.has_probe) {
      out->copy_spheres(in);
      out->lc = in.lc;
      out->lp = in.lp;
    } else {
      const double keep = (q - c.probe).norm() + 2 * r;
      // For x within r of q the nearest point of a sphere or circle moves by at most
      // delta from that of q (|u/|u| - v/|v|| <= 2 |u - v| / |v|); if one burier holds
      // that point deeper than delta, it buries it for the whole cell.
      auto held = [&](const Vector3d& p, double delta, int from, int to) {
        for (int k = from; k < to; ++k) {
          const double lim = buriers[k].inner - delta;
          if (lim > 0 && (p - buriers[k].c).squaredNorm() < lim * lim) return true;
        }
        return false;
      };
      std::vector<int>& index = in.scratch;  // parent local -> child local
      index.assign(n, -1);
      out->clear_spheres();
      for (size_t a = 0; a < n; ++a) {
        LocalSphere sp = in.ls[a];
        const Vector3d c = in.centre(a);
        const double R = in.R[a];
        Vector3d b = q - c;
        const double len = b.norm();
        if (!(std::abs(len - R) < keep)) continue;
        if (sp.candidate && len > 2 * r && held(c + b * (R / len), 2 * R * r / len, sp.from, sp.to))
          sp.candidate = false;
        index[a] = static_cast<int>(out->ls.size());
        out->add_sphere(c, R, in.R2[a], sp);
      }
      out->lc.reserve(in.lc.size());
      for (const LocalCircle& ci : in.lc) {
        const CircleFoot f = circle_foot(q, ci.centre, ci.axis);
        if (!(f.squared_distance(ci.radius) < keep * keep)) continue;
        if (f.wl > 2 * r &&
            held(ci.centre + f.w * (ci.radius / f.wl), 2 * ci.radius * r / f.wl, ci.from, ci.to))
          continue;
        // A circle lies on both its spheres, so it is no nearer than either: if one
        // was dropped the circle is out of reach too (only rounding at equality can
        // keep it), and it must go with it.
        if (index[ci.a] < 0 || index[ci.b] < 0) continue;
        LocalCircle kept = ci;
        kept.a = index[ci.a];
        kept.b = index[ci.b];
        out->lc.push_back(kept);
      }
      for (const Vector3d& tp : in.lp)
        if ((q - tp).norm() < keep) out->lp.push_back(tp);
    }
  }

  // The features within `limit` (default reach) of some point within radius of q.
  void gather(const Vector3d& q, double radius, Local* L, double limit = 0) const {
    L->spheres.clear();
    L->circles.clear();
    L->points.clear();
    const double r = (limit > 0 && limit < reach ? limit : reach) + radius;
    hash.around(q, r + max_R, [&](int i) {
      if ((q - s[i].c).norm() < s[i].R + r) L->spheres.push_back(i);
    });
    std::sort(L->spheres.begin(), L->spheres.end());
    for (int i : L->spheres) {
      // A circle lies on its second sphere j too: if j is not within R_j + r of q, no
      // point of the circle is within r, so the circle is out of reach as well (and
      // eval() could not look up j's depth).
      for (int c : circles_of[i])
        if ((q - circles[c].centre).norm() < circles[c].radius + r &&
            has_sphere(L->spheres, circles[c].j))
          L->circles.push_back(c);
      for (int p : points_of[i])
        if ((q - points[p].p).norm() < r) L->points.push_back(p);
    }
    finish_local(L);
  }

  static bool has_sphere(const std::vector<int>& sorted, int i) {
    return std::binary_search(sorted.begin(), sorted.end(), i);
  }

  // Every circle kept must have both its spheres kept (gather() and prune() see to it):
  // eval() reads their depths by local index.
  void finish_local(Local* L) const {
    const size_t n = L->spheres.size();
    L->clear_spheres();
    for (size_t a = 0; a < n; ++a) {
      const int i = L->spheres[a];
      const Sphere& sp = s[i];
      L->add_sphere(sp.c, sp.R, sp.R2, {sp.candidate, sphere_buriers[i], sphere_buriers[i + 1], i});
    }
    auto local_index = [&](int i) {
      const auto it = std::lower_bound(L->spheres.begin(), L->spheres.end(), i);
      if (it == L->spheres.end() || *it != i)
        throw std::logic_error("SES distance: a circle kept without its sphere");
      return static_cast<int>(it - L->spheres.begin());
    };
    L->lc.resize(L->circles.size());
    for (size_t c = 0; c < L->circles.size(); ++c) {
      const int g = L->circles[c];
      const Circle& ci = circles[g];
      L->lc[c] = {ci.centre, ci.axis, ci.radius, local_index(ci.i), local_index(ci.j),
                  circle_buriers[g], circle_buriers[g + 1]};
    }
    L->lp.resize(L->points.size());
    for (size_t t = 0; t < L->points.size(); ++t) L->lp[t] = points[L->points[t]].p;
  }

  // With `limit` (< reach), distances from limit on are not resolved: the value is
  // clamped at r_p - limit instead of -band.
  SesQuery eval(const Vector3d& x, Local& L, double limit = 0) const { return eval(x, L, L.own, limit); }
  // The same with the given scratch.
  SURFALIGN_WIDE SesQuery eval(const Vector3d& x, const Local& L, Scratch& scratch, double limit = 0) const {
    scratch.fit(L.ls.size());
    double* d2 = scratch.d2.data();
    double* depth = scratch.depth.data();
    SesQuery out;
    if (!(limit > 0 && limit < reach)) limit = reach;
    const double floor_value = limit == reach ? -band : rp - limit;
    const int n = static_cast<int>(L.ls.size());
    double deepest = 0.0;
    int arg = -1;
    // The squared distance and the signed depth R - |x - c| of every sphere, in vector
    // lanes (the same operations, in the same order, as one sphere alone; Eigen's square
    // root of an array is the lanes' correctly rounded one), then the deepest of those
    // that contain x: most queries go on to read every depth.
    const double x0 = x.x(), x1 = x.y(), x2 = x.z();
    const double* cx = L.cx.data();
    const double* cy = L.cy.data();
    const double* cz = L.cz.data();
    for (int a = 0; a < n; ++a) {
      const double dx = x0 - cx[a], dy = x1 - cy[a], dz = x2 - cz[a];
      d2[a] = dx * dx + dy * dy + dz * dz;
    }
    Eigen::Map<Eigen::ArrayXd>(depth, n) =
        Eigen::Map<const Eigen::ArrayXd>(L.R.data(), n) - Eigen::Map<const Eigen::ArrayXd>(d2, n).sqrt();
    for (int a = 0; a < n; ++a)
      if (d2[a] < L.R2[a] && depth[a] > deepest) {
        deepest = depth[a];
        arg = a;
      }
    if (arg < 0) {  // outside every SAS sphere: a probe fits at x
      out.value = rp;
      return out;
    }
    out.atom = L.ls[arg].atom;
    if (deepest >= limit) {
      out.value = floor_value;
      return out;
    }
    // A candidate nearer than the answer is buried, most often by the sphere x is
    // deepest in: that one is tried before the candidate's list (a point strictly inside
    // any other sphere is buried, and no sphere holds a point of its own surface so).
    const Vector3d c_arg = L.centre(arg);
    const double lim_arg = L.R2[arg] * (1.0 - 1e-10);
    auto buried_first = [&](const Vector3d& p) { return (p - c_arg).squaredNorm() < lim_arg; };
    double best = limit;
    Vector3d witness;
    bool found = false, radial = false;  // radial: the witness projects x onto a sphere
    // Sphere a's nearest point to x (dist = |depth|, at len = |x - c|), if no other
    // sphere buries it.
    auto try_sphere = [&](int a, double dist, double len) {
      const LocalSphere& sp = L.ls[a];
      if (!sp.candidate || dist >= best) return;
      // At the centre every point of the sphere is as near: any exposed one will do,
      // and if the one tried is buried, a circle through an exposed one is as near.
      const Vector3d c = L.centre(a);
      const double R = L.R[a];
      Vector3d p = len < 1e-12 ? Vector3d(c + Vector3d(R, 0, 0)) : Vector3d(c + (x - c) * (R / len));
      if (!buried_first(p) && !buried_by(p, sp.from, sp.to)) {
        best = dist;
        witness = p;
        found = true;
        radial = true;
      }
    };
    // The deepest sphere bounds the distance from below: if its projection is exposed,
    // that is the answer (the common, convex case).
    try_sphere(arg, deepest, L.R[arg] - deepest);
    if (found) return finish(x, best, witness, out.atom, true);
    // Triple points need no burial test: they give a good bound cheaply.
    for (const Vector3d& tp : L.lp) {
      const double d2 = (x - tp).squaredNorm();
      if (detail::root_surely_not_below(d2, best)) continue;  // most are farther than the best
      const double d = std::sqrt(d2);
      if (d < best) {
        best = d;
        witness = tp;
        found = true;
        radial = false;
      }
    }
    for (const LocalCircle& ci : L.lc) {
      // The circle lies on both its spheres: it is no nearer than either surface.
      if (std::max(std::abs(depth[ci.a]), std::abs(depth[ci.b])) >= best) continue;
      const CircleFoot f = circle_foot(x, ci.centre, ci.axis);
      // On the axis every point of the circle is as near: any exposed one will do, and
      // if the one tried is buried, an exposed arc ends in a triple point as near.
      Vector3d p = f.wl < 1e-12 ? Vector3d(ci.centre + ci.radius * ci.axis.unitOrthogonal())
                                : Vector3d(ci.centre + f.w * (ci.radius / f.wl));
      const double d2 = (x - p).squaredNorm();
      if (detail::root_surely_not_below(d2, best)) continue;  // most are farther than the best
      const double d = std::sqrt(d2);
      if (d < best && !buried_first(p) && !buried_by(p, ci.from, ci.to)) {
        best = d;
        witness = p;
        found = true;
        radial = false;
      }
    }
    for (int a = 0; a < n; ++a)
      if (a != arg) try_sphere(a, std::abs(depth[a]), L.R[a] - depth[a]);
    if (!found) {
      out.value = floor_value;
      return out;
    }
    return finish(x, best, witness, out.atom, radial);
  }

  SesQuery finish(const Vector3d& x, double dist, const Vector3d& witness, int atom,
                  bool radial) const {
    SesQuery out;
    out.radial = radial;
    out.value = std::max(-band, rp - dist);
    out.probe = witness;
    out.has_probe = true;
    out.atom = atom;
    return out;
  }

  void build() {
    const int n = static_cast<int>(s.size());
    for (const auto& a : s) max_R = std::max(max_R, a.R);
    hash.cell = std::max(2.0, max_R);
    hash.build(s);
    // Counted before anything is allocated for them: atoms repeated on top of each
    // other make the lists (and the burial tests) grow as n^2.
    double overlaps = 0;
    for (int i = 0; i < n; ++i)
      hash.around(s[i].c, s[i].R + max_R, [&](int j) {
        if (j != i && (s[i].c - s[j].c).norm() < s[i].R + s[j].R) ++overlaps;
      });
    if (overlaps > kMaxOverlaps)
      throw std::invalid_argument(
          "the atoms' spheres overlap " + format_number(overlaps / 2) + " times (" +
          format_number(overlaps / n) + " per atom; a molecule has about 20, the limit is " +
          format_number(kMaxOverlaps / 2) + " in all): are atoms repeated on top of each other?");
    nbr.assign(n, {});
    std::vector<char> contained(n, 0);
    for (int i = 0; i < n; ++i) {
      hash.around(s[i].c, s[i].R + max_R, [&](int j) {
        if (j == i) return;
        const double d = (s[i].c - s[j].c).norm();
        if (d >= s[i].R + s[j].R) return;
        nbr[i].push_back(j);
        if (d + s[i].R <= s[j].R && (d + s[i].R < s[j].R || i > j)) contained[i] = 1;
      });
      std::sort(nbr[i].begin(), nbr[i].end());
    }
    for (int i = 0; i < n; ++i) s[i].candidate = !contained[i];

    circles_of.assign(n, {});
    points_of.assign(n, {});
    std::vector<std::vector<int>> circles_touching(n);  // both ends
    std::vector<char> sphere_meets(n, 0);  // its surface crosses another's
    for (int i = 0; i < n; ++i) {
      if (contained[i]) continue;
      for (int j : nbr[i]) {
        if (j <= i || contained[j]) continue;
        Vector3d u = s[j].c - s[i].c;
        const double d = u.norm();
        if (d <= std::abs(s[i].R - s[j].R) || d < 1e-9) continue;
        Circle ci;
        ci.i = i;
        ci.j = j;
        ci.axis = u / d;
        const double a = (d * d + s[i].R2 - s[j].R2) / (2 * d);
        ci.centre = s[i].c + a * ci.axis;
        ci.radius = std::sqrt(std::max(0.0, s[i].R2 - a * a));
        std::set_intersection(nbr[i].begin(), nbr[i].end(), nbr[j].begin(), nbr[j].end(),
                              std::back_inserter(ci.buriers));
        sphere_meets[i] = sphere_meets[j] = 1;
        circles.push_back(std::move(ci));
      }
    }
    // Exposed triple points and which circles carry one.
    std::vector<char> circle_has_point(circles.size(), 0);
    auto circle_index = [&](int i, int j) -> int {
      for (int c : circles_touching[i])
        if ((circles[c].i == i && circles[c].j == j) || (circles[c].i == j && circles[c].j == i))
          return c;
      return -1;
    };
    for (int c = 0; c < static_cast<int>(circles.size()); ++c) {
      circles_touching[circles[c].i].push_back(c);
      circles_touching[circles[c].j].push_back(c);
    }
    for (int c = 0; c < static_cast<int>(circles.size()); ++c) {
      const int i = circles[c].i, j = circles[c].j;
      for (int k : circles[c].buriers) {
        if (k <= j || contained[k]) continue;  // each triple once, i < j < k
        Vector3d u = s[j].c - s[i].c, v = s[k].c - s[i].c;
        Vector3d nrm = u.cross(v);
        const double nn = nrm.squaredNorm();
        if (nn < 1e-14) continue;  // collinear centres: the circles meet in a circle or not at all
        const double alpha = 0.5 * (s[i].R2 - s[j].R2 + u.squaredNorm());
        const double beta = 0.5 * (s[i].R2 - s[k].R2 + v.squaredNorm());
        const double uu = u.squaredNorm(), uv = u.dot(v), vv = v.squaredNorm();
        const double det = uu * vv - uv * uv;
        const double a = (alpha * vv - beta * uv) / det;
        const double b = (beta * uu - alpha * uv) / det;
        Vector3d q = a * u + b * v;
        const double t2 = (s[i].R2 - q.squaredNorm()) / nn;
        if (t2 < 0) continue;
        const double t = std::sqrt(t2);
        for (double sign : {-1.0, 1.0}) {
          Vector3d p = s[i].c + q + sign * t * nrm;
          if (buried(p, nbr[i], s, j, k)) continue;
          // Also buried by a neighbour of j or k that does not meet i? Such a sphere
          // cannot contain a point of sphere i, so nbr[i] suffices.
          points.push_back({p});
          points_of[i].push_back(static_cast<int>(points.size()) - 1);
          for (auto [x, y] : {std::pair{i, j}, std::pair{i, k}, std::pair{j, k}}) {
            int ci = circle_index(x, y);
            if (ci >= 0) circle_has_point[ci] = 1;
          }
        }
      }
    }
    // A circle without exposed triple points is wholly exposed or wholly buried.
    std::vector<Circle> kept;
    std::vector<char> sphere_has_circle(n, 0);
    for (int c = 0; c < static_cast<int>(circles.size()); ++c) {
      Circle& ci = circles[c];
      if (!circle_has_point[c]) {
        Vector3d e = ci.axis.unitOrthogonal();
        if (buried(ci.centre + ci.radius * e, ci.buriers, s, -1, -1)) continue;
      }
      sphere_has_circle[ci.i] = sphere_has_circle[ci.j] = 1;
      kept.push_back(std::move(ci));
    }
    circles = std::move(kept);
    for (int c = 0; c < static_cast<int>(circles.size()); ++c) circles_of[circles[c].i].push_back(c);
    auto pack = [&](const std::vector<int>& which) {
      for (int k : which) buriers.push_back({s[k].c, s[k].R2 * (1.0 - 1e-10), s[k].R * (1.0 - 1e-9)});
    };
    sphere_buriers.assign(1, 0);
    for (int i = 0; i < n; ++i) {
      if (!contained[i]) pack(nbr[i]);  // a contained sphere is never a candidate
      sphere_buriers.push_back(static_cast<int>(buriers.size()));
    }
    circle_buriers.assign(1, static_cast<int>(buriers.size()));
    for (const Circle& ci : circles) {
      pack(ci.buriers);
      circle_buriers.push_back(static_cast<int>(buriers.size()));
    }
    // A sphere whose surface crosses others' but has no exposed circle is wholly
    // buried. Spheres it merely contains do not count: a sphere with only those (water
    // with TIP3P hydrogen radii) is wholly exposed, not buried.
    for (int i = 0; i < n; ++i)
      if (sphere_meets[i] && !sphere_has_circle[i]) s[i].candidate = false;
  }
};

SesDistance::SesDistance(const std::vector<Vector3d>& centres, const std::vector<double>& radii,
                         double probe_radius, double band)
    : impl_(std::make_unique<Impl>()) {
  validate_atoms(centres, radii, probe_radius);
  if (!(band > 0) || !std::isfinite(band)) throw std::invalid_argument("band must be > 0 Å");
  impl_->rp = probe_radius;
  impl_->band = band;
  impl_->reach = probe_radius + band;
  impl_->s.resize(centres.size());
  for (size_t i = 0; i < centres.size(); ++i) {
    auto& sp = impl_->s[i];
    sp.c = centres[i];
    sp.R = radii[i] + probe_radius;
    sp.R2 = sp.R * sp.R;
  }
  impl_->build();
}

SesDistance::~SesDistance() = default;
SesDistance::SesDistance(SesDistance&&) noexcept = default;
SesDistance& SesDistance::operator=(SesDistance&&) noexcept = default;

namespace {
// What every query answers at a point that is none (ses.hpp)
SesQuery nowhere() {
  SesQuery q;
  q.value = std::numeric_limits<double>::quiet_NaN();
  return q;
}
}  // namespace

SesQuery SesDistance::query(const Vector3d& x) const {
  if (!x.allFinite()) return nowhere();
  Impl::Local L;
  impl_->gather(x, 0.0, &L);
  return impl_->eval(x, L);
}

SesQuery SesDistance::query_cached(const Vector3d& x, int slot) const {
  if (slot < 0 || slot >= kCacheSlots)
    throw std::invalid_argument("query cache slot out of range: " + std::to_string(slot));
  if (!x.allFinite()) return nowhere();
  if (const Impl::Local* c = impl_->shared_cell(x)) return impl_->eval_slot(x, *c, slot);
  return impl_->eval_slot(x, impl_->cached(x, slot), slot);
}

SesQuery SesDistance::query_sparse(const Vector3d& x, int slot) const {
  if (slot < 0 || slot >= kCacheSlots)
    throw std::invalid_argument("query cache slot out of range: " + std::to_string(slot));
  if (!x.allFinite()) return nowhere();
  if (const Impl::Local* c = impl_->shared_cell(x)) return impl_->eval_slot(x, *c, slot);
  return impl_->eval_slot(x, impl_->sparse(x, slot), slot);
}

void SesDistance::cache_region(const Vector3d& lo, const Vector3d& hi) {
  Impl& I = *impl_;
  if (!Impl::has_key(lo) || !Impl::has_key(hi)) return;
  const double r = Impl::kCellReach;
  const long long x0 = Impl::cell_index(lo.x()), y0 = Impl::cell_index(lo.y()), z0 = Impl::cell_index(lo.z());
  const long long x1 = Impl::cell_index(hi.x()), y1 = Impl::cell_index(hi.y()), z1 = Impl::cell_index(hi.z());
  auto set_up = [&](long long ix, long long iy, long long iz) {
    // as cached() sets a cell up: its parent's lists pruned
    Impl::Local& P = I.parent(ix, iy, iz, 0);
    if (P.ls.empty()) return;  // no SAS sphere near: a query there is outside the SAS
    const Vector3d q = Impl::cell_centre(ix, iy, iz);
    bool meets = false;
    for (size_t a = 0; a < P.ls.size() && !meets; ++a) meets = (q - P.centre(a)).norm() < P.R[a] + r;
    if (!meets) return;  // wholly outside the SAS: no query there needs the cell
    I.prune(q, r, P, &I.shared[Impl::cell_key(ix, iy, iz)]);
  };
  // The box's cells one by one, unless the atoms' own neighbourhoods hold fewer: atoms
  // far apart (fragments of one record) leave most of their box empty, and its volume,
  // not the atoms, would set the cost.
  const double box = static_cast<double>(x1 - x0 + 1) * static_cast<double>(y1 - y0 + 1) *
                     static_cast<double>(z1 - z0 + 1);
  double near = 0.0;
  for (const auto& sp : I.s) near += std::pow(2.0 * (sp.R + r) / Impl::kCacheCell + 1.0, 3);
  if (box <= near) {
    for (long long iz = z0; iz <= z1; ++iz)
      for (long long iy = y0; iy <= y1; ++iy)
        for (long long ix = x0; ix <= x1; ++ix) set_up(ix, iy, iz);
  } else {
    std::unordered_set<long long> seen;
    for (const auto& sp : I.s) {
      const Vector3d a = (sp.c - Vector3d::Constant(sp.R + r)).cwiseMax(lo);
      const Vector3d b = (sp.c + Vector3d::Constant(sp.R + r)).cwiseMin(hi);
      if ((a.array() > b.array()).any()) continue;
      for (long long iz = Impl::cell_index(a.z()); iz <= Impl::cell_index(b.z()); ++iz)
        for (long long iy = Impl::cell_index(a.y()); iy <= Impl::cell_index(b.y()); ++iy)
          for (long long ix = Impl::cell_index(a.x()); ix <= Impl::cell_index(b.x()); ++ix)
            if (seen.insert(Impl::cell_key(ix, iy, iz)).second) set_up(ix, iy, iz);
    }
  }
  // The parents were only the way there: a query outside the cells sets up its own.
  std::unordered_map<long long, Impl::Local>().swap(I.slots[0].coarse_cache);
}

int SesDistance::nearest_atom(const Vector3d& x) const {
  if (!x.allFinite()) return -1;  // the search below would widen for ever
  const auto& s = impl_->s;
  int best = -1;
  double bd = std::numeric_limits<double>::infinity();
  double r = impl_->reach + impl_->max_R;
  while (best < 0) {
    impl_->hash.around(x, r, [&](int i) {
      const double d = (x - s[i].c).norm() - s[i].R;
      if (d < bd) {
        bd = d;
        best = i;
      }
    });
    r *= 2;
  }
  return best;
}

int SesDistance::nearest_atom_cached(const Vector3d& x, int slot) const {
  if (slot < 0 || slot >= kCacheSlots)
    throw std::invalid_argument("query cache slot out of range: " + std::to_string(slot));
  if (!x.allFinite()) return -1;
  // The deepest SAS sphere at x, as eval() finds it; the cell keeps every sphere that
  // holds a point of it.
  const Impl::Local& L = impl_->cached(x, slot);
  double deepest = 0.0;
  int atom = -1;
  for (size_t a = 0; a < L.ls.size(); ++a) {
    const double d2 = (x - L.centre(a)).squaredNorm();
    if (d2 >= L.R2[a]) continue;
    const double depth = L.R[a] - std::sqrt(d2);
    if (depth > deepest) {
      deepest = depth;
      atom = L.ls[a].atom;
    }
  }
  return atom >= 0 ? atom : nearest_atom(x);
}

bool SesDistance::project(const Vector3d& x, Vector3d* on_surface, Vector3d* normal,
                          int slot) const {
  SesQuery q = query_cached(x, slot);
  if (!q.has_probe) return false;
  Vector3d d = x - q.probe;
  const double len = d.norm();
  if (len < 1e-12) return false;
  Vector3d n = -d / len;
  const Vector3d on = q.probe - n * impl_->rp;
  // From inside, the point at r_p from the nearest probe position towards x has that
  // one nearest too: it is on the surface. From outside it lies beyond x, where another
  // position can be nearer (next to a crease of the concave or toroidal parts; never
  // for a radial projection, as every position lies outside that atom's SAS sphere):
  // then there is no closest point to give.
  if (q.value > 0 && !q.radial && std::abs(query_cached(on, slot).value) > 1e-9) return false;
  if (on_surface) *on_surface = on;
  if (normal) *normal = n;
  return true;
}

double SesDistance::probe_radius() const { return impl_->rp; }
double SesDistance::band() const { return impl_->band; }
int SesDistance::n_atoms() const { return static_cast<int>(impl_->s.size()); }
bool SesDistance::exposed(int atom) const {
  if (atom < 0 || atom >= n_atoms())
    throw std::invalid_argument("atom index out of range: " + std::to_string(atom));
  return impl_->s[atom].candidate;
}
int SesDistance::n_exposed_circles() const { return static_cast<int>(impl_->circles.size()); }
int SesDistance::n_exposed_vertices() const { return static_cast<int>(impl_->points.size()); }

void SesDistance::evaluate_grid(const Vector3d& origin, double h, int nx, int ny, int nz,
                                std::vector<double>* values, int threads) const {
  constexpr int B = 4;
  values->assign(static_cast<size_t>(nx) * ny * nz, impl_->rp);
  const double half_diag = cube_half_diagonal(B - 1) * h;  // of a block's B³ grid points
  const int zblocks = (nz + B - 1) / B;
  // The function is 1-Lipschitz (a clamped distance): at a point where it is below
  // -sqrt(3) h no grid edge (at most the cube diagonal long) changes sign, and the
  // polygoniser reads only signs there. So distances beyond r_p + sqrt(3) h need not be
  // resolved: fewer candidates, and the mesh is the same.
  const double limit = impl_->rp + std::sqrt(3.0) * h * (1 + 1e-9);
  // Slabs of blocks along z, one contiguous range per thread; each writes its own points.
  auto slab = [&](int zb0, int zb1) {
    Impl::Local L;
    for (int bz = zb0 * B; bz < std::min(nz, zb1 * B); bz += B)
      for (int by = 0; by < ny; by += B)
        for (int bx = 0; bx < nx; bx += B) {
          const int ex = std::min(nx, bx + B), ey = std::min(ny, by + B), ez = std::min(nz, bz + B);
          Vector3d q = origin + h * Vector3d(0.5 * (bx + ex - 1), 0.5 * (by + ey - 1),
                                             0.5 * (bz + ez - 1));
          impl_->gather(q, half_diag, &L, limit);
          if (L.spheres.empty()) continue;  // wholly outside the SAS: already r_p
          for (int z = bz; z < ez; ++z)
            for (int y = by; y < ey; ++y)
              for (int x = bx; x < ex; ++x) {
                Vector3d p = origin + h * Vector3d(x, y, z);
                (*values)[(static_cast<size_t>(z) * ny + y) * nx + x] =
                    impl_->eval(p, L, limit).value;
              }
        }
  };
  threads = thread_count(threads, static_cast<size_t>(zblocks));
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t)
    pool.emplace_back(slab, zblocks * t / threads, zblocks * (t + 1) / threads);
  slab(0, zblocks / threads);
  for (auto& th : pool) th.join();
}

}  // namespace surfalign
