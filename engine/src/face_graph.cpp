#include "face_graph.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace surfalign::detail {

FaceGraph build_face_graph(const TriMesh& mesh) {
  FaceGraph g;
  g.n_vertices = static_cast<int>(mesh.n_vertices());
  g.n_faces = static_cast<int>(mesh.n_faces());
  if (g.n_faces == 0) throw std::invalid_argument("the surface mesh has no triangles");
  const size_t nv = g.n_vertices, nf = g.n_faces;

  g.vertex.resize(nv);
  for (auto v : mesh.vertices()) {
    g.vertex[v.idx()] = to_eigen(mesh.point(v));
    if (!g.vertex[v.idx()].allFinite())
      throw std::invalid_argument("the surface mesh has a vertex with non-finite coordinates");
  }

  g.face_vertex.resize(3 * nf);
  for (auto f : mesh.faces()) {
    int32_t* c = &g.face_vertex[3 * static_cast<size_t>(f.idx())];
    int k = 0;
    for (auto v : mesh.fv_range(f)) {
      if (k == 3) throw std::invalid_argument("the surface mesh has a face that is not a triangle");
      c[k++] = v.idx();
    }
    if (k != 3) throw std::invalid_argument("the surface mesh has a face that is not a triangle");
  }

  g.face_area.resize(nf);
  g.face_centre.resize(nf);
  g.face_normal.resize(nf);
  std::vector<Eigen::Vector3d> normal_sum(nv, Eigen::Vector3d::Zero());
  for (size_t f = 0; f < nf; ++f) {
    const int32_t* c = g.corners(static_cast<int>(f));
    const Eigen::Vector3d &a = g.vertex[c[0]], &b = g.vertex[c[1]], &d = g.vertex[c[2]];
    const Eigen::Vector3d cross = (b - a).cross(d - a);
    const double len = cross.norm();
    g.face_area[f] = 0.5 * len;
    g.area += g.face_area[f];
    g.face_centre[f] = (a + b + d) / 3.0;
    g.face_normal[f] = len > 0.0 ? Eigen::Vector3d(cross / len) : Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k) normal_sum[c[k]] += cross;  // area-weighted
  }

  // Prefer the mesh's own vertex normals (the SES stage sets exact ones); fall back to
  // area-weighted face normals where they are missing.
  g.vertex_normal.resize(nv);
  for (auto v : mesh.vertices()) {
    Eigen::Vector3d n = Eigen::Vector3d::Zero();
    if (mesh.has_vertex_normals()) n = to_eigen(mesh.normal(v));
    const double len = n.norm();
    if (!(std::abs(len - 1.0) < 1e-3)) n = normal_sum[v.idx()].normalized();
    else n /= len;
    g.vertex_normal[v.idx()] = n;
  }

  // Faces around each vertex, compressed rows.
  std::vector<int32_t> vf_offset(nv + 1, 0), vf(3 * nf);
  for (int32_t v : g.face_vertex) ++vf_offset[v + 1];
  for (size_t v = 0; v < nv; ++v) vf_offset[v + 1] += vf_offset[v];
  {
    std::vector<int32_t> fill(vf_offset.begin(), vf_offset.end() - 1);
    for (size_t f = 0; f < nf; ++f)
      for (int k = 0; k < 3; ++k) vf[fill[g.face_vertex[3 * f + k]]++] = static_cast<int32_t>(f);
  }

  // Across edge (a, b) of f: the face around a that has the edge as (b, a).
  g.face_face.assign(3 * nf, -1);
  for (size_t f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) {
      const int32_t a = g.face_vertex[3 * f + k], b = g.face_vertex[3 * f + (k + 1) % 3];
      for (int32_t i = vf_offset[a]; i < vf_offset[a + 1]; ++i) {
        const int32_t t = vf[i];
        const int32_t* c = g.corners(t);
        if ((c[0] == b && c[1] == a) || (c[1] == b && c[2] == a) || (c[2] == b && c[0] == a)) {
          g.face_face[3 * f + k] = t;
          break;
        }
      }
    }

  // Extended dual graph: every face sharing a vertex with f, in the order the vertex
  // rings list them (deterministic); a stamp per face removes repeats without sorting.
  g.offset.resize(nf + 1);
  g.offset[0] = 0;
  g.arcs.clear();
  g.arcs.reserve(13 * nf);
  std::vector<int32_t> stamp(nf, -1);
  g.shortest_arc = std::numeric_limits<float>::infinity();
  g.longest_arc = 0.0f;
  for (size_t f = 0; f < nf; ++f) {
    stamp[f] = static_cast<int32_t>(f);
    const Eigen::Vector3d& cf = g.face_centre[f];
    for (int k = 0; k < 3; ++k) {
      const int32_t v = g.face_vertex[3 * f + k];
      for (int32_t i = vf_offset[v]; i < vf_offset[v + 1]; ++i) {
        const int32_t t = vf[i];
        if (stamp[t] == static_cast<int32_t>(f)) continue;
        stamp[t] = static_cast<int32_t>(f);
        const float w = static_cast<float>((g.face_centre[t] - cf).norm());
        g.shortest_arc = std::min(g.shortest_arc, w);
        g.longest_arc = std::max(g.longest_arc, w);
        g.arcs.push_back({t, w});
      }
    }
    g.offset[f + 1] = static_cast<int32_t>(g.arcs.size());
  }
  return g;
}

DualDijkstra::DualDijkstra(const FaceGraph& graph)
    : graph_(graph), distance_(graph.n_faces), owner_(graph.n_faces), settled_(graph.n_faces) {
  const float shortest = graph.shortest_arc;
  float longest = graph.longest_arc;
  // Degenerate faces can make arcs of length ~0; a floor on the width keeps the number of
  // buckets bounded, at the price of settling such faces in approximate order.
  width_ = std::max(shortest, 1e-3f);
  if (!(longest > 0.0f)) longest = 1.0f;
  size_t n = 4;
  while (n < 2.0 * longest / width_ + 4) n *= 2;
  buckets_.resize(n);
}

void DualDijkstra::reset() {
  std::fill(distance_.begin(), distance_.end(), std::numeric_limits<float>::infinity());
  std::fill(owner_.begin(), owner_.end(), -1);
  std::fill(settled_.begin(), settled_.end(), 0);
  for (auto& b : buckets_) b.clear();
  pending_ = 0;
}

void DualDijkstra::push(float d, int32_t face) {
  buckets_[static_cast<size_t>(d / width_) & (buckets_.size() - 1)].push_back(face);
  ++pending_;
}

void DualDijkstra::run(const std::vector<int32_t>& source_faces) {
  reset();
  for (size_t i = 0; i < source_faces.size(); ++i) {
    const int32_t f = source_faces[i];
    if (owner_[f] >= 0) continue;
    distance_[f] = 0.0f;
    owner_[f] = static_cast<int32_t>(i);
    push(0.0f, f);
  }
  propagate();
}

void DualDijkstra::run(const std::vector<int32_t>& source_faces,
                       const std::vector<Eigen::Vector3d>& source_points) {
  reset();
  // Seeds span at most a few arcs, but make sure the circular buckets cannot wrap.
  float spread = 0.0f;
  auto seed = [&](int32_t f, int32_t i) {
    const float d = static_cast<float>((graph_.face_centre[f] - source_points[i]).norm());
    if (d < distance_[f]) {
      distance_[f] = d;
      owner_[f] = i;
      spread = std::max(spread, d);
    }
  };
  for (size_t i = 0; i < source_faces.size(); ++i) {
    const int32_t f = source_faces[i];
    seed(f, static_cast<int32_t>(i));
    for (int32_t k = graph_.offset[f]; k < graph_.offset[f + 1]; ++k)
      seed(graph_.arcs[k].to, static_cast<int32_t>(i));
  }
  size_t n = buckets_.size();
  while (n < 2.0 * spread / width_ + 4) n *= 2;
  if (n != buckets_.size()) buckets_.resize(n);
  for (int32_t f = 0; f < graph_.n_faces; ++f)
    if (owner_[f] >= 0) push(distance_[f], f);
  propagate();
}

void DualDijkstra::propagate() {
  const FaceGraph::Arc* arcs = graph_.arcs.data();
  const int32_t* offset = graph_.offset.data();
  float* dist = distance_.data();
  int32_t* own = owner_.data();
  char* done = settled_.data();
  const size_t mask = buckets_.size() - 1;
  for (size_t k = 0; pending_ > 0; ++k) {
    std::vector<int32_t>& bucket = buckets_[k & mask];
    // Indexing, not iterators: with the width floor a face may land in this bucket again.
    for (size_t j = 0; j < bucket.size(); ++j) {
      const int32_t f = bucket[j];
      --pending_;
      if (done[f]) continue;  // an older, longer entry
      done[f] = 1;
      const float d = dist[f];
      const int32_t o = own[f];
      for (int32_t i = offset[f], end = offset[f + 1]; i < end; ++i) {
        const int32_t t = arcs[i].to;
        const float nd = d + arcs[i].weight;
        // A settled face already has dist <= d < nd (bucket width <= shortest arc),
        // so the distance test alone keeps it settled.
        if (nd < dist[t]) {
          dist[t] = nd;
          own[t] = o;
          push(nd, t);
        }
      }
    }
    bucket.clear();
  }
}

Eigen::Vector3d closest_point_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                          const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                                          Eigen::Vector3d* bary) {
  // Classify p against the Voronoi regions of the triangle's vertices, edges and face.
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0.0 && d2 <= 0.0) {
    *bary = {1.0, 0.0, 0.0};
    return a;
  }
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0.0 && d4 <= d3) {
    *bary = {0.0, 1.0, 0.0};
    return b;
  }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double s = d1 / (d1 - d3);
    *bary = {1.0 - s, s, 0.0};
    return a + s * ab;
  }
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0.0 && d5 <= d6) {
    *bary = {0.0, 0.0, 1.0};
    return c;
  }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double s = d2 / (d2 - d6);
    *bary = {1.0 - s, 0.0, s};
    return a + s * ac;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double s = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    *bary = {0.0, 1.0 - s, s};
    return b + s * (c - b);
  }
  const double denom = va + vb + vc;
  if (!(denom > 0.0)) {  // degenerate triangle: nearest corner
    const double da = ap.squaredNorm(), db = bp.squaredNorm(), dc = cp.squaredNorm();
    if (da <= db && da <= dc) {
      *bary = {1.0, 0.0, 0.0};
      return a;
    }
    if (db <= dc) {
      *bary = {0.0, 1.0, 0.0};
      return b;
    }
    *bary = {0.0, 0.0, 1.0};
    return c;
  }
  const double v = vb / denom, w = vc / denom;
  *bary = {1.0 - v - w, v, w};
  return a + v * ab + w * ac;
}

}  // namespace surfalign::detail
