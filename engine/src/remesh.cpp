#include "remesh.hpp"

#include "flood_fill.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>
#include <utility>
#include <vector>

namespace surfalign::detail {

using Eigen::Vector3d;
using L = LeanMesh;

namespace {

// Does a triangle with (unnormalised) normal fn face along n, by more than `cosine` of
// the angle? A triangle of area below 1e-9 of scale2 (a squared length) counts as not:
// the sign of its normal is rounding noise, and a decision on it would differ between
// two poses of the same molecule.
bool faces_along(const Vector3d& fn, const Vector3d& n, double cosine, double scale2) {
  const double len = fn.norm();
  return len > 1e-9 * scale2 && fn.dot(n) > cosine * len * n.norm();
}

// Normal of the face of corner x with its vertex placed at `at`.
Vector3d normal_with(const LeanMesh& m, int x, const Vector3d& at) {
  return (m.p[m.V[L::next(x)]] - at).cross(m.p[m.V[L::prev(x)]] - at);
}

// Calls fn(corner) for every corner at the vertex of corner c.
template <typename F>
void around(const LeanMesh& m, int c, F&& fn) {
  int x = c;
  do {
    fn(x);
    x = m.swing(x);
  } while (x != c);
}

int valence(const LeanMesh& m, int v) {
  int k = 0;
  around(m, m.vc[v], [&](int) { ++k; });
  return k;
}

// Valence of every vertex: on a closed manifold, its number of corners.
std::vector<int> valences(const LeanMesh& m) {
  std::vector<int> val(m.n_vertices(), 0);
  for (int c = 0; c < m.n_corners(); ++c)
    if (!m.dead[c / 3]) ++val[m.V[c]];
  return val;
}

bool adjacent(const LeanMesh& m, int a, int b) {
  bool found = false;
  around(m, m.vc[a], [&](int x) { found = found || m.V[L::next(x)] == b; });
  return found;
}

// Does a face with (unnormalised) normal fn face out along the unit surface normal n of
// one of its vertices, within about 78 degrees? A face of no area does not.
bool faces_out(const Vector3d& fn, const Vector3d& n) {
  const double len = fn.norm();
  return len >= 1e-14 && fn.dot(n) >= 0.2 * len;
}

// Would placing the vertex of corner c at `at` (with surface normal n) keep every
// incident face facing out?
bool keeps_orientation(const LeanMesh& m, int c, const Vector3d& at, const Vector3d& n) {
  bool ok = true;
  around(m, c, [&](int x) { ok = ok && faces_out(normal_with(m, x, at), n); });
  return ok;
}

// Splits the edge opposite corner c at a new vertex (q, nq): faces (A, B, C) and
// (D, C, B) become (A, B, M), (A, M, C), (D, C, M), (D, M, B).
void split(LeanMesh& m, int c, const Vector3d& q, const Vector3d& nq, bool placed) {
  const int c1 = L::next(c), c2 = L::prev(c), o = m.O[c], o1 = L::next(o), o2 = L::prev(o);
  const int A = m.V[c], B = m.V[c1], C = m.V[c2], D = m.V[o];
  const int X1 = m.O[c1], Y1 = m.O[o1];
  const int M = m.n_vertices();
  m.p.push_back(q);
  m.n.push_back(nq);
  m.placed.push_back(placed);
  m.vc.push_back(c2);
  const int g = m.n_corners(), h = g + 3;
  m.V.insert(m.V.end(), {A, M, C, D, M, B});
  m.O.resize(m.V.size());
  m.dead.insert(m.dead.end(), {0, 0});
  m.V[c2] = M;
  m.V[o2] = M;
  auto link = [&](int x, int y) {
    m.O[x] = y;
    m.O[y] = x;
  };
  link(c, h);
  link(c1, g + 2);
  link(g, o);
  link(o1, h + 2);
  link(g + 1, X1);
  link(h + 1, Y1);
  m.vc[A] = c;
  m.vc[B] = c1;
  m.vc[C] = o1;
  m.vc[D] = o;
}

// Link condition for collapsing the edge opposite c: the two ends share no neighbour
// but the two opposite vertices (else the collapse pinches the surface), and these
// keep three neighbours at least (else a tetrahedron would fold flat).
bool collapse_ok(const LeanMesh& m, int c) {
  const int o = m.O[c];
  const int A = m.V[c], C = m.V[L::prev(c)], D = m.V[o];
  if (A == D || valence(m, A) <= 3 || valence(m, D) <= 3) return false;
  int common = 0;
  around(m, L::next(c), [&](int x) {
    const int w = m.V[L::next(x)];
    if (w != A && w != D && w != C && adjacent(m, C, w)) ++common;
  });
  return common == 0;
}

// Collapses the edge opposite c: the vertex V[next(c)] goes, V[prev(c)] stays where it
// is; the two faces of the edge go.
void collapse(LeanMesh& m, int c) {
  const int c1 = L::next(c), c2 = L::prev(c), o = m.O[c], o1 = L::next(o), o2 = L::prev(o);
  const int A = m.V[c], B = m.V[c1], C = m.V[c2], D = m.V[o];
  const int X1 = m.O[c1], X2 = m.O[c2], Y1 = m.O[o1], Y2 = m.O[o2];
  around(m, c1, [&](int x) { m.V[x] = C; });
  m.O[X1] = X2;
  m.O[X2] = X1;
  m.O[Y1] = Y2;
  m.O[Y2] = Y1;
  m.vc[A] = L::prev(X2);
  m.vc[C] = L::prev(X1);
  m.vc[D] = L::prev(Y2);
  m.vc[B] = -1;
  m.dead[c / 3] = 1;
  m.dead[o / 3] = 1;
}

// Flips the edge opposite c: faces (A, B, C), (D, C, B) become (A, B, D), (D, C, A).
void flip(LeanMesh& m, int c) {
  const int c1 = L::next(c), c2 = L::prev(c), o = m.O[c], o1 = L::next(o), o2 = L::prev(o);
  const int A = m.V[c], B = m.V[c1], C = m.V[c2], D = m.V[o];
  const int X1 = m.O[c1], Y1 = m.O[o1];
  m.V[c2] = D;
  m.V[o2] = A;
  m.O[c] = Y1;
  m.O[Y1] = c;
  m.O[o] = X1;
  m.O[X1] = o;
  m.O[c1] = o1;
  m.O[o1] = c1;
  m.vc[A] = c;
  m.vc[B] = c1;
  m.vc[C] = o1;
  m.vc[D] = o;
}

bool live_edge(const LeanMesh& m, int c) { return !m.dead[c / 3] && c < m.O[c]; }

// The corner whose opposite edge runs a -> b, or -1.
int find_edge(const LeanMesh& m, int a, int b) {
  int found = -1;
  around(m, m.vc[a], [&](int y) {
    if (m.V[L::next(y)] == b) found = L::prev(y);
  });
  return found;
}

// With project_midpoints false the new vertices are the edges' midpoints, not yet on the
// surface, with the mean normal of the two ends (for the first pass over a
// polygoniser's mesh, where most of them are collapsed again before the next pass
// projects the rest).
void split_long_edges(LeanMesh& m, const Projector& project, bool project_midpoints, double hi,
                      const Slabs& slabs) {
  const double hi2 = hi * hi;
  // First the long edges of the mesh as it was, then once more the long edges the
  // splits made (halves and spokes: enough for a factor 4 in length, and a bound
  // however the projection behaves). Each list is taken before its sweep (a split moves
  // edges between corners, so a walk over the corners would miss some), and its
  // midpoints projected in parallel: a split moves no vertex, so they stay the same.
  const int nv0 = m.n_vertices();
  std::vector<std::pair<int, int>> todo;
  std::vector<Vector3d> pre_on, pre_n;
  std::vector<char> pre_ok;
  for (int sweep = 0; sweep < 2; ++sweep) {
    todo.clear();
    for (int c = 0; c < m.n_corners(); ++c) {
      if (!live_edge(m, c)) continue;
      const int a = m.V[L::next(c)], b = m.V[L::prev(c)];
      if ((a < nv0 && b < nv0) == (sweep == 0) && (m.p[a] - m.p[b]).squaredNorm() > hi2)
        todo.push_back({a, b});
    }
    pre_on.resize(todo.size());
    pre_n.resize(todo.size());
    pre_ok.assign(todo.size(), 0);
    // Room for every split of the sweep: one vertex and two faces each.
    const size_t nv = m.p.size() + todo.size(), nc = m.V.size() + 6 * todo.size();
    for (auto* v : {&m.p, &m.n}) v->reserve(nv);
    m.placed.reserve(nv);
    m.vc.reserve(nv);
    m.V.reserve(nc);
    m.O.reserve(nc);
    m.dead.reserve(nc / 3);
    if (project_midpoints)
      parallel_for(
          todo.size(), slabs, [&](size_t i) { return m.p[todo[i].first].z(); },
          [&](size_t i, int slot) {
            const auto [a, b] = todo[i];
            pre_ok[i] = project(0.5 * (m.p[a] + m.p[b]), &pre_on[i], &pre_n[i], slot);
          });
    for (size_t i = 0; i < todo.size(); ++i) {
      const auto [a, b] = todo[i];
      const int c = find_edge(m, a, b);
      if (c < 0) continue;
      const Vector3d pa = m.p[a], pb = m.p[b];
      if (!project_midpoints) {
        pre_on[i] = 0.5 * (pa + pb);
        pre_n[i] = (m.n[a] + m.n[b]).normalized();
        pre_ok[i] = pre_n[i].squaredNorm() > 0;
      }
      const Vector3d& on = pre_on[i];
      const Vector3d& n = pre_n[i];
      const bool projected = pre_ok[i];
      // The projected midpoint must split the edge: both halves clearly shorter. Across
      // a crease (where two concave patches meet) it lands by one end; such an edge
      // stays long rather than gain a vertex off the surface or be split without end.
      const double limit2 = 0.5625 * (pa - pb).squaredNorm();  // (3/4 of the length)^2
      if (!projected || (on - pa).squaredNorm() > limit2 || (on - pb).squaredNorm() > limit2)
        continue;
      // The four triangles around the new vertex must face outwards.
      bool faces_out = true;
      for (int x : {c, m.O[c]}) {
        const Vector3d& p0 = m.p[m.V[L::next(x)]];
        const Vector3d& p1 = m.p[m.V[L::prev(x)]];
        const Vector3d& pc = m.p[m.V[x]];
        for (const Vector3d& fn : {Vector3d((on - p0).cross(pc - p0)), Vector3d((p1 - on).cross(pc - on))})
          if (!faces_along(fn, n, 0.0, hi2)) faces_out = false;
      }
      if (faces_out) split(m, c, on, n, project_midpoints);
    }
  }
}

void collapse_short_edges(LeanMesh& m, double lo, double hi) {
  const double lo2 = lo * lo, hi2 = hi * hi;
  // Valences kept up to date, and the link condition by marking one ring: the same
  // decisions as valence() and collapse_ok(), without walking rings for them.
  std::vector<int> val = valences(m), mark(m.n_vertices(), -1);
  int stamp = 0;
  auto link_ok = [&](int x) {
    const int A = m.V[x], B = m.V[L::next(x)], C = m.V[L::prev(x)], D = m.V[m.O[x]];
    if (A == D || val[A] <= 3 || val[D] <= 3) return false;
    ++stamp;
    around(m, L::prev(x), [&](int y) { mark[m.V[L::next(y)]] = stamp; });
    bool ok = true;
    around(m, L::next(x), [&](int y) {
      const int w = m.V[L::next(y)];
      if (w != A && w != D && w != C && mark[w] == stamp) ok = false;
    });
    (void)B;
    return ok;
  };
  for (int c = 0; c < m.n_corners(); ++c) {
    if (!live_edge(m, c)) continue;
    // x: the edge opposite x loses V[next(x)] into V[prev(x)].
    int x = c;
    int a = m.V[L::next(x)], b = m.V[L::prev(x)];
    if ((m.p[a] - m.p[b]).squaredNorm() >= lo2) continue;
    // Keep the vertex of higher valence (fewer poor triangles), remove the other.
    if (val[a] > val[b]) {
      x = m.O[c];
      std::swap(a, b);
    }
    // Cheap geometric tests before the topological one.
    const Vector3d pb = m.p[b];
    bool ok = true;
    around(m, L::next(x), [&](int y) {
      if (ok && (m.p[m.V[L::next(y)]] - pb).squaredNorm() > hi2) ok = false;
    });
    if (!ok) continue;
    // Faces around a that survive must still face outwards with a moved onto b.
    const Vector3d nb = m.n[b];
    const int fl = x / 3, fr = m.O[x] / 3;
    around(m, L::next(x), [&](int y) {
      if (!ok || y / 3 == fl || y / 3 == fr) return;
      ok = faces_out(normal_with(m, y, pb), nb);
    });
    if (!ok || !link_ok(x)) continue;
    const int A = m.V[x], D = m.V[m.O[x]];
    collapse(m, x);
    --val[A];
    --val[D];
    val[b] += val[a] - 4;
    val[a] = 0;
  }
}

// May the edge opposite e be flipped? Its new edge must be no edge yet, the new
// triangles must face outwards, and the old and the new pair be nearly flat, so the
// surface they approximate stays the same.
bool flip_keeps_shape(const LeanMesh& m, int e) {
  const int a = m.V[L::prev(e)], b = m.V[L::next(e)], c = m.V[e], d = m.V[m.O[e]];
  if (c == d || adjacent(m, c, d)) return false;
  const Vector3d pa = m.p[a], pb = m.p[b], pc = m.p[c], pd = m.p[d];
  Vector3d n0 = (pc - pb).cross(pa - pb), n1 = (pd - pa).cross(pb - pa);  // old faces
  Vector3d m0 = (pd - pc).cross(pa - pc), m1 = (pc - pd).cross(pb - pd);  // new faces
  const Vector3d ns = m.n[a] + m.n[b] + m.n[c] + m.n[d];
  const double scale2 = (pa - pb).squaredNorm() + (pc - pd).squaredNorm();
  return faces_along(m0, ns, 0.0, scale2) && faces_along(m1, ns, 0.0, scale2) &&
         n0.normalized().dot(n1.normalized()) >= 0.7 &&
         m0.normalized().dot(m1.normalized()) >= 0.7;
}

void flip_to_valence(LeanMesh& m) {
  std::vector<int> val = valences(m);
  for (int e = 0; e < m.n_corners(); ++e) {
    if (!live_edge(m, e)) continue;
    // Edge ends a, b; opposite vertices c, d.
    const int a = m.V[L::prev(e)], b = m.V[L::next(e)], c = m.V[e], d = m.V[m.O[e]];
    auto dev = [](int v) { return std::abs(v - 6); };
    int& va = val[a];
    int& vb = val[b];
    int& vc = val[c];
    int& vd = val[d];
    const int before = dev(va) + dev(vb) + dev(vc) + dev(vd);
    const int after = dev(va - 1) + dev(vb - 1) + dev(vc + 1) + dev(vd + 1);
    if (after >= before || !flip_keeps_shape(m, e)) continue;
    flip(m, e);
    --va, --vb, ++vc, ++vd;
  }
}

// Do the angles at corners c and d sum to more than pi? With u, v the edges at a
// corner, |u x v| and u . v are sin and cos of its angle times one positive factor, so
// the sign of sin(c + d) needs no angle.
bool opposite_angles_exceed_pi(const LeanMesh& m, int c, int d) {
  auto sin_cos = [&](int x, double* sn, double* cs) {
    const Vector3d& p = m.p[m.V[x]];
    const Vector3d u = m.p[m.V[L::next(x)]] - p, v = m.p[m.V[L::prev(x)]] - p;
    *sn = u.cross(v).norm();
    *cs = u.dot(v);
  };
  double s1, c1, s2, c2;
  sin_cos(c, &s1, &c1);
  sin_cos(d, &s2, &c2);
  return s1 * c2 + c1 * s2 < -1e-12 * (s1 + std::abs(c1)) * (s2 + std::abs(c2));
}

// Flips every edge whose two opposite angles sum to more than pi (a Delaunay flip):
// the smallest angles of the pair grow.
void flip_to_delaunay(LeanMesh& m) {
  for (int e = 0; e < m.n_corners(); ++e) {
    if (!live_edge(m, e)) continue;
    if (opposite_angles_exceed_pi(m, e, m.O[e]) && flip_keeps_shape(m, e)) flip(m, e);
  }
}

void smooth_tangentially(LeanMesh& m, const Projector& project, bool project_targets,
                         const Slabs& slabs) {
  const size_t n = m.n_vertices();
  // Every target and its projection depend on the positions before the pass only: all
  // computed first, in parallel.
  std::vector<Vector3d> on(n), nrm(n);
  std::vector<char> moved(n, 0);
  parallel_for(
      n, slabs, [&](size_t v) { return m.p[v].z(); },
      [&](size_t v, int slot) {
        if (m.vc[v] < 0) return;
        Vector3d c = Vector3d::Zero();
        int k = 0;
        around(m, m.vc[v], [&](int x) {
          c += m.p[m.V[L::next(x)]];
          ++k;
        });
        const Vector3d& p = m.p[v];
        const Vector3d& nv = m.n[v];
        Vector3d d = c / std::max(k, 1) - p;
        const Vector3d target = p + 0.5 * (d - d.dot(nv) * nv);
        if (project_targets) {
          moved[v] = project(target, &on[v], &nrm[v], slot);
        } else {
          on[v] = target;
          nrm[v] = nv;
          moved[v] = 1;
        }
      });
  // All moves at once; a face that the moves turn against the normal of one of its
  // moved vertices sends its moved vertices back, until no face is turned. The result
  // depends on no order, so the checks run in parallel too.
  for (size_t v = 0; v < n; ++v)
    if (moved[v]) {
      std::swap(m.p[v], on[v]);  // on, nrm now keep the old place
      std::swap(m.n[v], nrm[v]);
    }
  const size_t nf = m.n_corners() / 3;
  std::vector<char> turned(nf, 0);
  for (bool again = true; again;) {
    parallel_ranges(nf, slabs.count(), [&](size_t f) {
      turned[f] = 0;
      if (m.dead[f]) return;
      const int* t = &m.V[3 * f];
      if (!moved[t[0]] && !moved[t[1]] && !moved[t[2]]) return;
      const Vector3d fn = (m.p[t[1]] - m.p[t[0]]).cross(m.p[t[2]] - m.p[t[0]]);
      for (int k = 0; k < 3; ++k)
        if (moved[t[k]] && !faces_out(fn, m.n[t[k]])) turned[f] = 1;
    });
    again = false;
    for (size_t f = 0; f < nf; ++f) {
      if (!turned[f]) continue;
      for (int k = 0; k < 3; ++k) {
        const int v = m.V[3 * f + k];
        if (!moved[v]) continue;
        std::swap(m.p[v], on[v]);
        std::swap(m.n[v], nrm[v]);
        moved[v] = 0;
        again = true;
      }
    }
  }
  for (size_t v = 0; v < n; ++v)
    if (moved[v]) m.placed[v] = project_targets;
}

// Vertices the remeshing could not project (moving them would have folded a triangle,
// typically next to a cusp) are moved now if they can be, else merged into the
// neighbour that keeps every triangle facing out.
void snap_to_surface(LeanMesh& m, const Projector& project, double tol, const Slabs& slabs) {
  // A collapse moves no surviving vertex: every projection can be made first.
  const size_t nv = m.n_vertices();
  std::vector<Vector3d> pre_on(nv), pre_n(nv);
  std::vector<char> pre_ok(nv, 0);
  // A vertex placed by a projection is on the surface: projecting it again gives it.
  parallel_for(
      nv, slabs, [&](size_t v) { return m.p[v].z(); },
      [&](size_t v, int slot) {
        if (m.vc[v] >= 0 && !m.placed[v])
          pre_ok[v] = project(m.p[v], &pre_on[v], &pre_n[v], slot);
      });
  for (size_t v = 0; v < nv; ++v) {
    if (m.vc[v] < 0 || m.placed[v]) continue;
    const Vector3d p = m.p[v];
    if (pre_ok[v] && (pre_on[v] - p).norm() <= tol) continue;
    if (pre_ok[v] && keeps_orientation(m, m.vc[v], pre_on[v], pre_n[v])) {
      m.p[v] = pre_on[v];
      m.n[v] = pre_n[v];
      m.placed[v] = 1;
      continue;
    }
    // Corner y at v: collapsing the edge opposite x = prev(y) merges v into V[next(y)].
    int chosen = -1;
    around(m, m.vc[v], [&](int y) {
      if (chosen >= 0) return;
      const int x = L::prev(y), w = m.V[L::next(y)];
      if (!collapse_ok(m, x)) return;
      const Vector3d& pw = m.p[w];
      const Vector3d& nw = m.n[w];
      const int fl = x / 3, fr = m.O[x] / 3;
      bool ok = true;
      around(m, y, [&](int z) {
        if (!ok || z / 3 == fl || z / 3 == fr) return;
        Vector3d fn = normal_with(m, z, pw);
        if (fn.dot(nw) <= 0.2 * fn.norm()) ok = false;
      });
      if (ok) chosen = x;
    });
    if (chosen >= 0) collapse(m, chosen);
  }
}

}  // namespace

Vector3d mesh_normal(const LeanMesh& m, int v) {
  Vector3d sum = Vector3d::Zero();
  around(m, m.vc[v], [&](int x) { sum += normal_with(m, x, m.p[v]).normalized(); });
  return sum.normalized();
}

bool build_lean_mesh(std::vector<Vector3d> points, std::vector<Vector3d> normals,
                     const std::vector<std::array<int, 3>>& triangles, LeanMesh* out,
                     int threads) {
  LeanMesh& m = *out;
  const int nv = static_cast<int>(points.size());
  m.p = std::move(points);
  m.n = std::move(normals);
  m.n.resize(m.p.size(), Vector3d::Zero());
  m.placed.resize(m.p.size());
  for (size_t v = 0; v < m.p.size(); ++v) m.placed[v] = m.n[v].squaredNorm() != 0;
  m.V.clear();
  m.V.reserve(3 * triangles.size());
  for (const auto& t : triangles) {
    for (int k = 0; k < 3; ++k)
      if (t[k] < 0 || t[k] >= nv) return false;
    m.V.insert(m.V.end(), {t[0], t[1], t[2]});
  }
  m.dead.assign(triangles.size(), 0);
  // Directed edge of corner c: V[next(c)] -> V[prev(c)]; its twin is the reverse. The
  // corners grouped by the start of their edge (a few per vertex) find both.
  const int nc = m.n_corners();
  std::vector<int> start(nv + 1, 0), by_start(nc);
  for (int c = 0; c < nc; ++c) ++start[m.V[L::next(c)] + 1];
  for (int v = 0; v < nv; ++v) start[v + 1] += start[v];
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (int c = 0; c < nc; ++c) by_start[fill[m.V[L::next(c)]]++] = c;
  }
  m.O.assign(nc, -1);
  std::atomic<bool> manifold{true};
  parallel_ranges(nc, threads, [&](size_t i) {
    const int c = static_cast<int>(i);
    const int u = m.V[L::next(c)], w = m.V[L::prev(c)];
    int same = 0, twin = -1, twins = 0;
    for (int k = start[u]; k < start[u + 1]; ++k) same += m.V[L::prev(by_start[k])] == w;
    for (int k = start[w]; k < start[w + 1]; ++k)
      if (m.V[L::prev(by_start[k])] == u) {
        twin = by_start[k];
        ++twins;
      }
    if (same != 1 || twins != 1)  // a directed edge twice, or a boundary
      manifold.store(false, std::memory_order_relaxed);
    else
      m.O[c] = twin;
  });
  if (!manifold) return false;
  // One fan per vertex: the fan of its first corner holds all of its corners.
  std::vector<int> corners(nv, 0);
  m.vc.assign(nv, -1);
  for (int c = 0; c < nc; ++c) {
    ++corners[m.V[c]];
    if (m.vc[m.V[c]] < 0) m.vc[m.V[c]] = c;
  }
  parallel_ranges(nv, threads, [&](size_t v) {
    // An unused vertex, or one with more than one fan.
    if (m.vc[v] < 0 || valence(m, static_cast<int>(v)) != corners[v])
      manifold.store(false, std::memory_order_relaxed);
  });
  return manifold;
}

void compact(LeanMesh& m) {
  std::vector<int> index(m.n_vertices(), -1);
  int nv = 0;
  for (int v = 0; v < m.n_vertices(); ++v) {
    if (m.vc[v] < 0) continue;
    index[v] = nv;
    m.p[nv] = m.p[v];
    m.n[nv] = m.n[v];
    m.placed[nv] = m.placed[v];
    ++nv;
  }
  m.p.resize(nv);
  m.n.resize(nv);
  m.placed.resize(nv);
  std::vector<int> corner(m.n_corners(), -1);
  int nc = 0;
  for (int c = 0; c < m.n_corners(); ++c)
    if (!m.dead[c / 3]) corner[c] = nc++;
  std::vector<int> V(nc), O(nc);
  for (int c = 0; c < m.n_corners(); ++c) {
    if (corner[c] < 0) continue;
    V[corner[c]] = index[m.V[c]];
    O[corner[c]] = corner[m.O[c]];
  }
  m.V = std::move(V);
  m.O = std::move(O);
  m.dead.assign(nc / 3, 0);
  m.vc.assign(nv, -1);
  for (int c = 0; c < nc; ++c)
    if (m.vc[m.V[c]] < 0) m.vc[m.V[c]] = c;
}

std::vector<int> euler_characteristics(const LeanMesh& m) {
  int n = 0;
  const std::vector<int> comp = flood_fill(
      m.n_corners() / 3,
      [&](int f, auto&& reach) {
        for (int k = 0; k < 3; ++k) reach(m.O[3 * f + k] / 3);
      },
      [](int, int) {}, &n);
  const int nf = m.n_corners() / 3;
  std::vector<long> F(n, 0), V(n, 0);
  for (int f = 0; f < nf; ++f) ++F[comp[f]];
  for (int v = 0; v < m.n_vertices(); ++v)
    if (m.vc[v] >= 0) ++V[comp[m.vc[v] / 3]];
  std::vector<int> chi(n);
  for (int c = 0; c < n; ++c) chi[c] = static_cast<int>(V[c] - 3 * F[c] / 2 + F[c]);
  return chi;
}

void to_trimesh(const LeanMesh& m, TriMesh* mesh) {
  TriMesh& out = *mesh;
  out.clear();
  out.reserve(m.n_vertices(), m.n_corners() / 2, m.n_corners() / 3);
  std::vector<TriMesh::VertexHandle> vh(m.n_vertices());
  for (int v = 0; v < m.n_vertices(); ++v) {
    vh[v] = out.add_vertex(to_om(m.p[v]));
    out.set_normal(vh[v], to_om(m.n[v]));
  }
  // The half-edges straight from the corner table (add_face would search for each
  // edge): the half-edge of corner c runs V[next(c)] -> V[prev(c)] in the face of c.
  const int nc = m.n_corners();
  std::vector<OpenMesh::HalfedgeHandle> he(nc);
  for (int c = 0; c < nc; ++c) {
    if (c > m.O[c]) continue;
    he[c] = out.new_edge(vh[m.V[L::next(c)]], vh[m.V[L::prev(c)]]);
    he[m.O[c]] = out.opposite_halfedge_handle(he[c]);
  }
  for (int f = 0; f < nc / 3; ++f) {
    const auto fh = out.new_face();
    out.set_halfedge_handle(fh, he[3 * f]);
    for (int c = 3 * f; c < 3 * f + 3; ++c) {
      out.set_face_handle(he[c], fh);
      out.set_next_halfedge_handle(he[c], he[L::next(c)]);
    }
  }
  for (int v = 0; v < m.n_vertices(); ++v) out.set_halfedge_handle(vh[v], he[L::prev(m.vc[v])]);
}

int Slabs::of(double z) const {
  return static_cast<int>(std::upper_bound(cuts.begin(), cuts.end(), z) - cuts.begin());
}

Slabs Slabs::balanced(const std::vector<Vector3d>& points, int threads) {
  Slabs out;
  if (threads <= 1 || points.size() < 1024) return out;
  std::vector<double> z(points.size());
  for (size_t i = 0; i < points.size(); ++i) z[i] = points[i].z();
  std::sort(z.begin(), z.end());
  for (int t = 1; t < threads; ++t) out.cuts.push_back(z[z.size() * t / threads]);
  return out;
}

void parallel_ranges(size_t n, int threads, const std::function<void(size_t)>& body) {
  auto run = [&](int t) {
    for (size_t i = n * t / threads; i < n * (t + 1) / threads; ++i) body(i);
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(run, t);
  run(0);
  for (auto& th : pool) th.join();
}

void parallel_for(size_t n, const Slabs& slabs, const std::function<double(size_t)>& z,
                  const std::function<void(size_t, int)>& body) {
  const int threads = slabs.count();
  if (threads == 1) {
    for (size_t i = 0; i < n; ++i) body(i, 0);
    return;
  }
  // Slots first: the body may move the points z() reads.
  std::vector<unsigned char> slot(n);
  for (size_t i = 0; i < n; ++i) slot[i] = static_cast<unsigned char>(slabs.of(z(i)));
  auto run = [&](int t) {
    for (size_t i = 0; i < n; ++i)
      if (slot[i] == t) body(i, t);
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(run, t);
  run(0);
  for (auto& th : pool) th.join();
}

void isotropic_remesh(LeanMesh& mesh, const Projector& project, const RemeshOptions& o) {
  const double lo = 0.8 * o.target_edge, hi = 4.0 / 3.0 * o.target_edge;
  for (int it = 0; it < o.iterations; ++it) {
    split_long_edges(mesh, project, /*project_midpoints=*/it > 0, hi, o.slabs);
    collapse_short_edges(mesh, lo, hi);
    flip_to_valence(mesh);
    smooth_tangentially(mesh, project, /*project_targets=*/it > 0, o.slabs);
    compact(mesh);
  }
  // The last smoothing can bring vertices together where projections converge (a
  // crease): such edges go.
  collapse_short_edges(mesh, 0.25 * lo, hi);
  snap_to_surface(mesh, project, 1e-4 * o.target_edge, o.slabs);
  flip_to_delaunay(mesh);
  compact(mesh);
}

}  // namespace surfalign::detail
