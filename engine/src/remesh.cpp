#include "remesh.hpp"

#include <algorithm>
#include <cmath>
#include <thread>
#include <vector>

namespace surfalign::detail {

using Eigen::Vector3d;
using VH = TriMesh::VertexHandle;

namespace {

// Does a triangle with (unnormalised) normal fn face along n, by more than `cosine` of
// the angle? A triangle of area below 1e-9 of scale2 (a squared length) counts as not:
// the sign of its normal is rounding noise, and a decision on it would differ between
// two poses of the same molecule.
bool faces_along(const Vector3d& fn, const Vector3d& n, double cosine, double scale2) {
  const double len = fn.norm();
  return len > 1e-9 * scale2 && fn.dot(n) > cosine * len * n.norm();
}

Vector3d face_normal_if(const TriMesh& m, TriMesh::FaceHandle f, VH moved, const Vector3d& at) {
  Vector3d p[3];
  int k = 0;
  for (auto v : m.fv_range(f)) p[k++] = v == moved ? at : to_eigen(m.point(v));
  return (p[1] - p[0]).cross(p[2] - p[0]);
}

// Would placing `v` at `at` (with surface normal n) keep every incident face facing out?
bool keeps_orientation(const TriMesh& m, VH v, const Vector3d& at, const Vector3d& n) {
  for (auto f : m.vf_range(v)) {
    Vector3d fn = face_normal_if(m, f, v, at);
    const double len = fn.norm();
    if (len < 1e-14 || fn.dot(n) < 0.2 * len) return false;
  }
  return true;
}

void split_long_edges(TriMesh& m, const Projector& project, double hi, int threads) {
  const double hi2 = hi * hi;
  // The midpoints of the edges that are long at the start, projected in parallel: a
  // split changes the ends of no other edge, so the loop below meets these same points.
  const size_t n0 = m.n_edges();
  std::vector<char> pre_ok(n0, 0);
  std::vector<Vector3d> pre_on(n0), pre_n(n0);
  parallel_for(n0, threads, [&](size_t begin, size_t end, int slot) {
    for (size_t i = begin; i < end; ++i) {
      auto e = m.edge_handle(static_cast<int>(i));
      if (m.status(e).deleted()) continue;
      auto h = m.halfedge_handle(e, 0);
      const Vector3d pa = to_eigen(m.point(m.from_vertex_handle(h)));
      const Vector3d pb = to_eigen(m.point(m.to_vertex_handle(h)));
      if ((pa - pb).squaredNorm() > hi2)
        pre_ok[i] = project(0.5 * (pa + pb), &pre_on[i], &pre_n[i], slot);
    }
  });
  // One pass may split each edge it started with, and the halves once more: enough for
  // a factor 4 in length, and a bound however the projection behaves.
  const size_t last = 3 * n0;
  for (size_t i = 0; i < m.n_edges() && i < last; ++i) {
    auto e = m.edge_handle(static_cast<int>(i));
    if (m.status(e).deleted()) continue;
    auto h = m.halfedge_handle(e, 0);
    VH a = m.from_vertex_handle(h), b = m.to_vertex_handle(h);
    Vector3d pa = to_eigen(m.point(a)), pb = to_eigen(m.point(b));
    if ((pa - pb).squaredNorm() <= hi2) continue;
    Vector3d on, n;
    bool projected;
    if (i < n0) {
      projected = pre_ok[i];
      on = pre_on[i];
      n = pre_n[i];
    } else {
      projected = project(0.5 * (pa + pb), &on, &n, 0);
    }
    // The projected midpoint must split the edge: both halves clearly shorter. Across a
    // crease (where two concave patches meet) it lands by one end; such an edge stays
    // long rather than gain a vertex off the surface or be split without end.
    const double limit2 = 0.5625 * (pa - pb).squaredNorm();  // (3/4 of the length)^2
    if (!projected || (on - pa).squaredNorm() > limit2 || (on - pb).squaredNorm() > limit2)
      continue;
    // The four triangles around the new vertex must face outwards.
    bool faces_out = true;
    for (auto hh : {h, m.opposite_halfedge_handle(h)}) {
      if (m.is_boundary(hh)) continue;
      const Vector3d pc = to_eigen(m.point(m.to_vertex_handle(m.next_halfedge_handle(hh))));
      const Vector3d p0 = to_eigen(m.point(m.from_vertex_handle(hh)));
      const Vector3d p1 = to_eigen(m.point(m.to_vertex_handle(hh)));
      for (const Vector3d& fn : {Vector3d((on - p0).cross(pc - p0)), Vector3d((p1 - on).cross(pc - on))})
        if (!faces_along(fn, n, 0.0, hi2)) faces_out = false;
    }
    if (!faces_out) continue;
    VH v = m.split(e, to_om(on));
    m.set_normal(v, to_om(n));
  }
}

void collapse_short_edges(TriMesh& m, double lo, double hi) {
  const double lo2 = lo * lo, hi2 = hi * hi;
  for (auto e : m.edges()) {
    if (m.status(e).deleted()) continue;
    auto h = m.halfedge_handle(e, 0);
    VH a = m.from_vertex_handle(h), b = m.to_vertex_handle(h);
    if ((m.point(a) - m.point(b)).sqrnorm() >= lo2) continue;
    // Keep the vertex of higher valence (fewer poor triangles), remove the other.
    if (m.valence(a) > m.valence(b)) {
      h = m.opposite_halfedge_handle(h);
      std::swap(a, b);
    }
    // Cheap geometric tests before OpenMesh's topological one (the costly part).
    const Vector3d pb = to_eigen(m.point(b));
    bool ok = true;
    for (auto w : m.vv_range(a))
      if ((to_eigen(m.point(w)) - pb).squaredNorm() > hi2) {
        ok = false;
        break;
      }
    if (!ok) continue;
    // Faces around a that survive must still face outwards with a moved onto b.
    const Vector3d nb = to_eigen(m.normal(b));
    auto fl = m.face_handle(h), fr = m.face_handle(m.opposite_halfedge_handle(h));
    for (auto f : m.vf_range(a)) {
      if (f == fl || f == fr) continue;
      Vector3d fn = face_normal_if(m, f, a, pb);
      const double len = fn.norm();
      if (len < 1e-14 || fn.dot(nb) < 0.2 * len) {
        ok = false;
        break;
      }
    }
    if (ok && m.is_collapse_ok(h)) m.collapse(h);
  }
}

void flip_to_valence(TriMesh& m) {
  std::vector<int> valence(m.n_vertices());
  for (auto v : m.vertices()) valence[v.idx()] = static_cast<int>(m.valence(v));
  for (auto e : m.edges()) {
    if (m.status(e).deleted() || m.is_boundary(e)) continue;
    auto h0 = m.halfedge_handle(e, 0), h1 = m.halfedge_handle(e, 1);
    VH a = m.to_vertex_handle(h0), b = m.to_vertex_handle(h1);
    VH c = m.to_vertex_handle(m.next_halfedge_handle(h0));
    VH d = m.to_vertex_handle(m.next_halfedge_handle(h1));
    auto dev = [](int v) { return std::abs(v - 6); };
    int& va = valence[a.idx()];
    int& vb = valence[b.idx()];
    int& vc = valence[c.idx()];
    int& vd = valence[d.idx()];
    const int before = dev(va) + dev(vb) + dev(vc) + dev(vd);
    const int after = dev(va - 1) + dev(vb - 1) + dev(vc + 1) + dev(vd + 1);
    if (after >= before || !m.is_flip_ok(e)) continue;
    // The new triangles (c, d, ...) must face outwards and the quad be nearly flat.
    const Vector3d pa = to_eigen(m.point(a)), pb = to_eigen(m.point(b));
    const Vector3d pc = to_eigen(m.point(c)), pd = to_eigen(m.point(d));
    Vector3d n0 = (pc - pb).cross(pa - pb), n1 = (pd - pa).cross(pb - pa);  // old faces
    Vector3d m0 = (pd - pc).cross(pa - pc), m1 = (pc - pd).cross(pb - pd);  // new faces
    const Vector3d ns = to_eigen(m.normal(a) + m.normal(b) + m.normal(c) + m.normal(d));
    const double scale2 = (pa - pb).squaredNorm() + (pc - pd).squaredNorm();
    if (!faces_along(m0, ns, 0.0, scale2) || !faces_along(m1, ns, 0.0, scale2)) continue;
    if (n0.normalized().dot(n1.normalized()) < 0.7) continue;
    if (m0.normalized().dot(m1.normalized()) < 0.7) continue;
    m.flip(e);
    --va, --vb, ++vc, ++vd;
  }
}

void smooth_tangentially(TriMesh& m, const Projector& project, int threads) {
  const size_t n = m.n_vertices();
  // Every target and its projection depend on the positions before the pass only: all
  // computed first, in parallel; the moves that keep the orientation follow in order.
  std::vector<Vector3d> on(n), nrm(n);
  std::vector<char> ok(n, 0);
  parallel_for(n, threads, [&](size_t begin, size_t end, int slot) {
    for (size_t i = begin; i < end; ++i) {
      const VH v = m.vertex_handle(static_cast<int>(i));
      if (m.status(v).deleted()) continue;
      Vector3d c = Vector3d::Zero();
      int k = 0;
      for (auto w : m.vv_range(v)) {
        c += to_eigen(m.point(w));
        ++k;
      }
      const Vector3d p = to_eigen(m.point(v)), nv = to_eigen(m.normal(v));
      Vector3d d = c / std::max(k, 1) - p;
      ok[i] = project(p + 0.5 * (d - d.dot(nv) * nv), &on[i], &nrm[i], slot);
    }
  });
  for (auto v : m.vertices()) {
    const size_t i = v.idx();
    if (!ok[i] || !keeps_orientation(m, v, on[i], nrm[i])) continue;
    m.set_point(v, to_om(on[i]));
    m.set_normal(v, to_om(nrm[i]));
  }
}

// Vertices the remeshing could not project (moving them would have folded a triangle,
// typically next to a cusp) are moved now if they can be, else merged into the
// neighbour that keeps every triangle facing out.
void snap_to_surface(TriMesh& m, const Projector& project, double tol, int threads) {
  // A collapse moves no surviving vertex: every projection can be made first.
  const size_t nv = m.n_vertices();
  std::vector<Vector3d> pre_on(nv), pre_n(nv);
  std::vector<char> pre_ok(nv, 0);
  parallel_for(nv, threads, [&](size_t begin, size_t end, int slot) {
    for (size_t i = begin; i < end; ++i)
      pre_ok[i] = project(to_eigen(m.point(m.vertex_handle(static_cast<int>(i)))), &pre_on[i],
                          &pre_n[i], slot);
  });
  bool collapsed = false;
  for (auto v : m.vertices()) {
    if (m.status(v).deleted()) continue;
    const Vector3d p = to_eigen(m.point(v));
    Vector3d on = pre_on[v.idx()], n = pre_n[v.idx()];
    const bool projected = pre_ok[v.idx()];
    if (projected && (on - p).norm() <= tol) continue;
    if (projected && keeps_orientation(m, v, on, n)) {
      m.set_point(v, to_om(on));
      m.set_normal(v, to_om(n));
      continue;
    }
    for (auto h : m.voh_range(v)) {
      VH w = m.to_vertex_handle(h);
      if (!m.is_collapse_ok(h)) continue;
      const Vector3d pw = to_eigen(m.point(w)), nw = to_eigen(m.normal(w));
      auto fl = m.face_handle(h), fr = m.face_handle(m.opposite_halfedge_handle(h));
      bool ok = true;
      for (auto f : m.vf_range(v)) {
        if (f == fl || f == fr) continue;
        Vector3d fn = face_normal_if(m, f, v, pw);
        if (fn.dot(nw) <= 0.2 * fn.norm()) {
          ok = false;
          break;
        }
      }
      if (ok) {
        m.collapse(h);
        collapsed = true;
        break;
      }
    }
  }
  if (collapsed) m.garbage_collection();
}

}  // namespace

void parallel_for(size_t n, int threads, const std::function<void(size_t, size_t, int)>& body) {
  threads = static_cast<int>(std::clamp<size_t>(threads, 1, std::max<size_t>(n / 256, 1)));
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(body, n * t / threads, n * (t + 1) / threads, t);
  body(0, n / threads, 0);
  for (auto& th : pool) th.join();
}

void isotropic_remesh(TriMesh& mesh, const Projector& project, const RemeshOptions& o) {
  const double lo = 0.8 * o.target_edge, hi = 4.0 / 3.0 * o.target_edge;
  for (int it = 0; it < o.iterations; ++it) {
    split_long_edges(mesh, project, hi, o.threads);
    collapse_short_edges(mesh, lo, hi);
    flip_to_valence(mesh);
    smooth_tangentially(mesh, project, o.threads);
  }
  // Every step skips deleted elements: one compaction at the end is enough (OpenMesh's
  // garbage collection costs as much as the collapses).
  mesh.garbage_collection();
  snap_to_surface(mesh, project, 1e-4 * o.target_edge, o.threads);
}

}  // namespace surfalign::detail
