#include "metis_partition.hpp"

#include <metis.h>

#include <algorithm>
#include <cmath>
#include <mutex>
#include <stdexcept>
#include <string>

namespace surfalign::detail {

namespace {

// Work arrays of the METIS calls, kept between the components of one mesh.
struct MetisBuffers {
  std::vector<idx_t> local, xadj, adjncy, vwgt, epart;
};

static_assert(sizeof(idx_t) == sizeof(int32_t), "surfalign expects METIS built with 32-bit idx_t");

// Edge-connected components of the faces; faces listed per component in index order.
int face_components(const FaceGraph& g, std::vector<int32_t>* comp,
                    std::vector<std::vector<int32_t>>* faces) {
  comp->assign(g.n_faces, -1);
  faces->clear();
  std::vector<int32_t> stack;
  for (int32_t f0 = 0; f0 < g.n_faces; ++f0) {
    if ((*comp)[f0] >= 0) continue;
    const int32_t c = static_cast<int32_t>(faces->size());
    faces->emplace_back();
    (*comp)[f0] = c;
    stack.assign(1, f0);
    while (!stack.empty()) {
      const int32_t f = stack.back();
      stack.pop_back();
      (*faces)[c].push_back(f);
      for (int k = 0; k < 3; ++k) {
        const int32_t t = g.face_face[3 * f + k];
        if (t >= 0 && (*comp)[t] < 0) {
          (*comp)[t] = c;
          stack.push_back(t);
        }
      }
    }
    std::sort((*faces)[c].begin(), (*faces)[c].end());
  }
  return static_cast<int>(faces->size());
}

// Parts per component by area (Sainte-Laguë), never more parts than faces.
std::vector<int> share_parts(int n_parts, const std::vector<double>& area,
                             const std::vector<std::vector<int32_t>>& faces) {
  std::vector<int> alloc(area.size(), 0);
  for (int k = 0; k < n_parts; ++k) {
    int best = -1;
    double best_q = -1.0;
    for (size_t c = 0; c < area.size(); ++c) {
      if (alloc[c] >= static_cast<int>(faces[c].size())) continue;
      const double q = area[c] / (2.0 * alloc[c] + 1.0);
      if (q > best_q) {
        best_q = q;
        best = static_cast<int>(c);
      }
    }
    ++alloc[best];  // exists: n_parts <= total faces
  }
  return alloc;
}

// METIS_PartMeshDual would rebuild the edge-dual graph from the triangles (and a node
// partition nobody reads); the engine holds that graph already, so METIS_PartGraphKway
// gets it directly. Its adjacency lists are in the order METIS's own dual builder
// (CreateGraphDual) gives them, by the first corner a neighbour shares and then by
// index, so the patches are the ones PartMeshDual made.
void metis_component(const FaceGraph& g, const std::vector<int32_t>& faces, int n_parts, int seed,
                     int base, std::vector<int32_t>* part, MetisBuffers* buf) {
  const size_t ne = faces.size();
  std::vector<idx_t>& local = buf->local;
  local.resize(static_cast<size_t>(g.n_faces));
  for (size_t i = 0; i < ne; ++i) local[static_cast<size_t>(faces[i])] = static_cast<idx_t>(i);
  std::vector<idx_t>&xadj = buf->xadj, &adjncy = buf->adjncy, &vwgt = buf->vwgt, &epart = buf->epart;
  xadj.resize(ne + 1);
  adjncy.clear();
  vwgt.resize(ne);
  epart.resize(ne);
  double area = 0.0;
  for (int32_t f : faces) area += g.face_area[f];
  const double mean_area = area / static_cast<double>(ne);
  for (size_t i = 0; i < ne; ++i) {
    xadj[i] = static_cast<idx_t>(adjncy.size());
    const int32_t f = faces[i];
    const int32_t* c = g.corners(f);
    std::pair<int, idx_t> nbr[3];
    int k_nbr = 0;
    for (int k = 0; k < 3; ++k) {
      const int32_t t = g.face_face[3 * static_cast<size_t>(f) + k];
      if (t < 0) continue;
      const int32_t* d = g.corners(t);
      int first = 3;  // the first corner of f that t shares
      for (int j = 0; j < 3 && first == 3; ++j)
        if (c[j] == d[0] || c[j] == d[1] || c[j] == d[2]) first = j;
      nbr[k_nbr++] = {first, local[static_cast<size_t>(t)]};
    }
    std::sort(nbr, nbr + k_nbr);
    for (int k = 0; k < k_nbr; ++k) adjncy.push_back(nbr[k].second);
    // Area weights: patches of equal area rather than of equal triangle count.
    const double w = mean_area > 0.0 ? 100.0 * g.face_area[f] / mean_area : 100.0;
    vwgt[i] = std::max<idx_t>(1, static_cast<idx_t>(std::lround(w)));
  }
  xadj[ne] = static_cast<idx_t>(adjncy.size());

  // METIS draws from GKlib's one process-wide random generator (seeded at every call),
  // so two calls at once would take each other's numbers and the patches would depend
  // on the timing: one METIS call at a time keeps the points the same for any thread
  // count (the rest of the preparation runs in parallel).
  static std::mutex metis_mutex;
  const std::lock_guard<std::mutex> lock(metis_mutex);
  idx_t options[METIS_NOPTIONS];
  METIS_SetDefaultOptions(options);
  options[METIS_OPTION_SEED] = seed;
  options[METIS_OPTION_NUMBERING] = 0;
  // Ask k-way refinement for connected parts; the repair below catches what remains.
  options[METIS_OPTION_CONTIG] = 1;
  idx_t n_vertices = static_cast<idx_t>(ne), ncon = 1, nparts = n_parts, objval = 0;
  const int status = METIS_PartGraphKway(&n_vertices, &ncon, xadj.data(), adjncy.data(), vwgt.data(),
                                         nullptr, nullptr, &nparts, nullptr, nullptr, options, &objval,
                                         epart.data());
  if (status != METIS_OK) {
    const char* why = status == METIS_ERROR_INPUT    ? "input error"
                      : status == METIS_ERROR_MEMORY ? "out of memory"
                                                     : "internal error";
    throw std::runtime_error(std::string("METIS PartGraphKway failed (") + why + ") on a mesh of " +
                             std::to_string(ne) + " triangles into " + std::to_string(n_parts) +
                             " patches");
  }
  for (size_t i = 0; i < ne; ++i) (*part)[faces[i]] = base + static_cast<int32_t>(epart[i]);
}

// Every part edge-connected: each part keeps its largest piece; each other piece joins
// the part it shares most edges with (among pieces already attached), until none is left.
int merge_disconnected_pieces(const FaceGraph& g, int n_parts, std::vector<int32_t>* part) {
  const int nf = g.n_faces;
  std::vector<int32_t> piece(nf, -1), piece_label, stack;
  std::vector<double> piece_area;
  for (int32_t f0 = 0; f0 < nf; ++f0) {
    if (piece[f0] >= 0 || (*part)[f0] < 0) continue;
    const int32_t p = static_cast<int32_t>(piece_label.size()), label = (*part)[f0];
    piece_label.push_back(label);
    piece_area.push_back(0.0);
    piece[f0] = p;
    stack.assign(1, f0);
    while (!stack.empty()) {
      const int32_t f = stack.back();
      stack.pop_back();
      piece_area[p] += g.face_area[f];
      for (int k = 0; k < 3; ++k) {
        const int32_t t = g.face_face[3 * f + k];
        if (t >= 0 && piece[t] < 0 && (*part)[t] == label) {
          piece[t] = p;
          stack.push_back(t);
        }
      }
    }
  }
  const size_t n_pieces = piece_label.size();
  if (n_pieces == static_cast<size_t>(n_parts)) return 0;  // one piece per part

  std::vector<int32_t> main_piece(n_parts, -1);
  for (size_t p = 0; p < n_pieces; ++p) {
    int32_t& m = main_piece[piece_label[p]];
    if (m < 0 || piece_area[p] > piece_area[m]) m = static_cast<int32_t>(p);
  }
  std::vector<char> attached(n_pieces, 0);
  for (int32_t m : main_piece)
    if (m >= 0) attached[m] = 1;
  // Faces of each piece, compressed rows.
  std::vector<int32_t> offset(n_pieces + 1, 0), members(nf);
  for (int32_t f = 0; f < nf; ++f)
    if (piece[f] >= 0) ++offset[piece[f] + 1];
  for (size_t p = 0; p < n_pieces; ++p) offset[p + 1] += offset[p];
  {
    std::vector<int32_t> fill(offset.begin(), offset.end() - 1);
    for (int32_t f = 0; f < nf; ++f)
      if (piece[f] >= 0) members[fill[piece[f]]++] = f;
  }
  int merged = 0;
  std::vector<std::pair<int32_t, int>> shared;  // (label, edges)
  for (bool progress = true; progress;) {
    progress = false;
    for (size_t p = 0; p < n_pieces; ++p) {
      if (attached[p]) continue;
      shared.clear();
      for (int32_t i = offset[p]; i < offset[p + 1]; ++i) {
        const int32_t f = members[i];
        for (int k = 0; k < 3; ++k) {
          const int32_t t = g.face_face[3 * f + k];
          if (t < 0 || piece[t] == static_cast<int32_t>(p) || !attached[piece[t]]) continue;
          const int32_t label = (*part)[t];
          auto it = std::find_if(shared.begin(), shared.end(),
                                 [label](const auto& s) { return s.first == label; });
          if (it == shared.end()) shared.emplace_back(label, 1);
          else ++it->second;
        }
      }
      if (shared.empty()) continue;
      auto best = shared.begin();
      for (auto it = shared.begin(); it != shared.end(); ++it)
        if (it->second > best->second || (it->second == best->second && it->first < best->first))
          best = it;
      for (int32_t i = offset[p]; i < offset[p + 1]; ++i) (*part)[members[i]] = best->first;
      attached[p] = 1;
      ++merged;
      progress = true;
    }
  }
  return merged;
}

// Gives an empty part a piece of the largest part of the same component: a two-source
// breadth-first split over the edge-dual graph, which leaves both halves connected.
void fill_empty_part(const FaceGraph& g, int32_t empty, const std::vector<int32_t>& label_comp,
                     std::vector<int32_t>* part) {
  const int nf = g.n_faces;
  std::vector<double> area(label_comp.size(), 0.0);
  std::vector<int> count(label_comp.size(), 0);
  for (int32_t f = 0; f < nf; ++f)
    if ((*part)[f] >= 0) {
      area[(*part)[f]] += g.face_area[f];
      ++count[(*part)[f]];
    }
  int32_t big = -1;
  for (size_t l = 0; l < label_comp.size(); ++l)
    if (label_comp[l] == label_comp[empty] && count[l] >= 2 && (big < 0 || area[l] > area[big]))
      big = static_cast<int32_t>(l);
  if (big < 0) throw std::logic_error("no part to split for an empty METIS part");

  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (int32_t f = 0; f < nf; ++f)
    if ((*part)[f] == big) centre += g.face_area[f] * g.face_centre[f];
  centre /= area[big] > 0.0 ? area[big] : 1.0;
  auto farthest_from = [&](const Eigen::Vector3d& x, int32_t skip) {
    int32_t best = -1;
    double best_d = -1.0;
    for (int32_t f = 0; f < nf; ++f) {
      if ((*part)[f] != big || f == skip) continue;
      const double d = (g.face_centre[f] - x).squaredNorm();
      if (d > best_d) {
        best_d = d;
        best = f;
      }
    }
    return best;
  };
  const int32_t s0 = farthest_from(centre, -1);
  const int32_t s1 = farthest_from(g.face_centre[s0], s0);
  std::vector<int8_t> side(nf, -1);
  std::vector<int32_t> queue = {s0, s1};
  side[s0] = 0;
  side[s1] = 1;
  for (size_t head = 0; head < queue.size(); ++head) {
    const int32_t f = queue[head];
    for (int k = 0; k < 3; ++k) {
      const int32_t t = g.face_face[3 * f + k];
      if (t >= 0 && side[t] < 0 && (*part)[t] == big) {
        side[t] = side[f];
        queue.push_back(t);
      }
    }
  }
  for (int32_t f : queue)
    if (side[f] == 1) (*part)[f] = empty;
}

}  // namespace

FacePartition partition_faces(const FaceGraph& g, int n_parts, int seed) {
  if (n_parts < 1 || n_parts > g.n_faces)
    throw std::invalid_argument("cannot cut a mesh of " + std::to_string(g.n_faces) +
                                " triangles into " + std::to_string(n_parts) + " patches");
  std::vector<int32_t> comp;
  std::vector<std::vector<int32_t>> faces;
  const int n_comp = face_components(g, &comp, &faces);
  std::vector<double> comp_area(n_comp, 0.0);
  for (int32_t f = 0; f < g.n_faces; ++f) comp_area[comp[f]] += g.face_area[f];
  const std::vector<int> alloc = share_parts(n_parts, comp_area, faces);

  FacePartition r;
  r.part.assign(g.n_faces, -1);
  std::vector<int32_t> label_comp;
  label_comp.reserve(n_parts);
  int base = 0;
  MetisBuffers buffers;
  for (int c = 0; c < n_comp; ++c) {
    if (alloc[c] == 0) continue;
    if (alloc[c] == 1) {  // METIS needs nparts >= 2
      for (int32_t f : faces[c]) r.part[f] = base;
    } else {
      metis_component(g, faces[c], alloc[c], seed, base, &r.part, &buffers);
    }
    label_comp.insert(label_comp.end(), alloc[c], c);
    base += alloc[c];
  }

  r.disconnected_pieces = merge_disconnected_pieces(g, n_parts, &r.part);
  std::vector<int> count(n_parts, 0);
  for (int32_t p : r.part)
    if (p >= 0) ++count[p];
  for (int32_t l = 0; l < n_parts; ++l)
    if (count[l] == 0) {
      fill_empty_part(g, l, label_comp, &r.part);
      ++r.empty_parts;
    }
  return r;
}

}  // namespace surfalign::detail
