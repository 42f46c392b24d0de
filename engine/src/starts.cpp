// Starts: "small common substructures of the molecular skeletons" (Baum & Hege 2006, §2)
// as cliques of the correspondence graph, plus principal-axes frames.
#include "starts.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include <algorithm>
#include <numeric>

namespace surfalign::detail {

namespace {

// Without -mpopcnt the builtin is a library call; this is the branch-free bit count.
inline int popcount(uint64_t x) {
#if defined(__POPCNT__)
  return __builtin_popcountll(x);
#else
  x = x - ((x >> 1) & 0x5555555555555555ULL);
  x = (x & 0x3333333333333333ULL) + ((x >> 2) & 0x3333333333333333ULL);
  x = (x + (x >> 4)) & 0x0F0F0F0F0F0F0F0FULL;
  return static_cast<int>((x * 0x0101010101010101ULL) >> 56);
#endif
}

}  // namespace

BitGraph::BitGraph(int n) : n_(n), words_((n + 63) / 64), bits_(static_cast<size_t>(n) * words_, 0) {}

int BitGraph::degree(int v) const {
  int d = 0;
  const uint64_t* r = row(v);
  for (int w = 0; w < words_; ++w) d += popcount(r[w]);
  return d;
}

namespace {

// One search; P and X of each depth live in one buffer, and so do the vertices each depth
// branches on (at most all of them), so the recursion allocates nothing.
class CliqueSearch {
 public:
  CliqueSearch(const BitGraph& g, int min_size, int max_size, size_t cap, size_t per_root_cap)
      : g_(g), w_(g.words()), min_(min_size), max_(std::min(max_size, g.size())), cap_(cap),
        per_root_cap_(per_root_cap) {
    const int depths = max_ + 2;
    buf_.assign(static_cast<size_t>(depths) * 2 * w_, 0);
    cand_.assign(static_cast<size_t>(depths) * g.size(), 0);
  }

  // The cliques one after another in out.vertices, the i-th from out.start[i].
  void run(CliqueList* out) {
    out_ = out;
    out_->vertices.clear();
    out_->start.assign(1, 0);
    if (g_.size() == 0 || max_ < min_ || cap_ == 0) return;
    uint64_t* P = level(0);
    for (int v = 0; v < g_.size(); ++v) P[v >> 6] |= uint64_t{1} << (v & 63);
    expand(0);
  }

 private:
  uint64_t* level(int depth) { return buf_.data() + static_cast<size_t>(depth) * 2 * w_; }

  int count(const uint64_t* a) const {
    int c = 0;
    for (int i = 0; i < w_; ++i) c += popcount(a[i]);
    return c;
  }

  void report() {
    out_->vertices.insert(out_->vertices.end(), R_.begin(), R_.end());
    out_->start.push_back(static_cast<int32_t>(out_->vertices.size()));
    ++root_count_;
    if (out_->size() >= cap_) stop_ = true;
  }

  bool root_full() const { return per_root_cap_ > 0 && root_count_ >= per_root_cap_; }

  // mostly bit counts of the candidate sets
  SURFALIGN_POPCNT void expand(int depth) {
    uint64_t* P = level(depth);
    uint64_t* X = P + w_;
    const int r = static_cast<int>(R_.size());
    if (r == max_) {
      report();
      return;
    }
    const int np = count(P);
    if (np == 0) {
      if (count(X) == 0 && r >= min_) report();
      return;
    }
    if (r + np < min_) return;
    // Tomita pivot: the u in P ∪ X with most neighbours in P; only P \ N(u) is branched on
    int pivot = -1, best = -1;
    for (int i = 0; i < w_; ++i)
      for (uint64_t m = P[i] | X[i]; m; m &= m - 1) {
        const int u = i * 64 + __builtin_ctzll(m);
        const uint64_t* nu = g_.row(u);
        int c = 0;
        for (int k = 0; k < w_; ++k) c += popcount(P[k] & nu[k]);
        if (c > best) {
          best = c;
          pivot = u;
        }
      }
    int32_t* cand = cand_.data() + static_cast<size_t>(depth) * g_.size();
    int n_cand = 0;
    const uint64_t* npiv = g_.row(pivot);
    for (int i = 0; i < w_; ++i)
      for (uint64_t m = P[i] & ~npiv[i]; m; m &= m - 1) cand[n_cand++] = i * 64 + __builtin_ctzll(m);
    uint64_t* P1 = level(depth + 1);
    uint64_t* X1 = P1 + w_;
    for (int c = 0; c < n_cand; ++c) {
      const int32_t v = cand[c];
      if (depth == 0) root_count_ = 0;
      if (r + 1 == max_) {  // R + v has the largest size: what expand(depth + 1) would do
        R_.push_back(v);
        report();
        R_.pop_back();
        if (stop_) return;
        if (depth > 0 && root_full()) return;
        P[v >> 6] &= ~(uint64_t{1} << (v & 63));
        X[v >> 6] |= uint64_t{1} << (v & 63);
        continue;
      }
      const uint64_t* nv = g_.row(v);
      for (int i = 0; i < w_; ++i) {
        P1[i] = P[i] & nv[i];
        X1[i] = X[i] & nv[i];
      }
      R_.push_back(v);
      expand(depth + 1);
      R_.pop_back();
      if (stop_) return;
      if (depth > 0 && root_full()) return;
      P[v >> 6] &= ~(uint64_t{1} << (v & 63));
      X[v >> 6] |= uint64_t{1} << (v & 63);
    }
  }

  const BitGraph& g_;
  const int w_, min_, max_;
  const size_t cap_, per_root_cap_;
  std::vector<uint64_t> buf_;
  std::vector<int32_t> cand_;  // depth d's from d · size
  std::vector<int32_t> R_;
  CliqueList* out_ = nullptr;
  size_t root_count_ = 0;
  bool stop_ = false;
};

std::vector<double> distances(const std::vector<Eigen::Vector3d>& x) {
  const size_t n = x.size();
  std::vector<double> d(n * n, 0.0);
  for (size_t i = 0; i < n; ++i)
    for (size_t j = i + 1; j < n; ++j) d[i * n + j] = d[j * n + i] = (x[i] - x[j]).norm();
  return d;
}

}  // namespace

void bron_kerbosch(const BitGraph& g, int min_size, int max_size, size_t cap, size_t per_root_cap,
                   CliqueList* out) {
  CliqueSearch(g, min_size, max_size, cap, per_root_cap).run(out);
}

std::vector<std::vector<int32_t>> bron_kerbosch(const BitGraph& g, int min_size, int max_size,
                                                size_t cap, size_t per_root_cap) {
  CliqueList flat;
  bron_kerbosch(g, min_size, max_size, cap, per_root_cap, &flat);
  std::vector<std::vector<int32_t>> out(flat.size());
  for (size_t i = 0; i < flat.size(); ++i)
    out[i].assign(flat.vertices.begin() + flat.start[i], flat.vertices.begin() + flat.start[i + 1]);
  return out;
}

CorrespondenceGraph correspondence_graph(const std::vector<Eigen::Vector3d>& ref_atoms,
                                         const std::vector<int32_t>& ref_types,
                                         const std::vector<Eigen::Vector3d>& probe_atoms,
                                         const std::vector<int32_t>& probe_types,
                                         double tolerance, double min_distance) {
  const bool typed = !ref_types.empty() && !probe_types.empty();
  std::vector<std::pair<int32_t, int32_t>> nodes;
  for (int32_t i = 0; i < static_cast<int32_t>(ref_atoms.size()); ++i)
    for (int32_t k = 0; k < static_cast<int32_t>(probe_atoms.size()); ++k)
      if (!typed || ref_types[i] == probe_types[k]) {
        nodes.emplace_back(i, k);
        if (nodes.size() > kMaxCorrespondenceNodes) return CorrespondenceGraph();
      }
  const size_t na = ref_atoms.size(), nb = probe_atoms.size();
  const std::vector<double> da = distances(ref_atoms), db = distances(probe_atoms);
  const int n = static_cast<int>(nodes.size());
  // nodes come by reference atom: first[i] .. first[i + 1] are those of atom i, so the
  // partners j > i of a node are whole blocks, each with one reference distance
  std::vector<int> first(na + 1, 0);
  for (const auto& nd : nodes) ++first[nd.first + 1];
  for (size_t i = 0; i < na; ++i) first[i + 1] += first[i];
  // Whether two nodes' distances agree is in no order a branch predicts: each partner
  // b is written as an edge and the count moves by the test. Edge's constructor
  // leaves it unset, so room for a node's every partner costs nothing to make.
  struct Edge {
    int a, b;
    Edge() {}
  };
  std::vector<Edge> edges;
  size_t n_edges = 0;
  std::vector<int> degree(n, 0);
  for (int a = 0; a < n; ++a) {
    const auto [i, k] = nodes[a];
    const double* dbk = db.data() + static_cast<size_t>(k) * nb;
    edges.resize(n_edges + static_cast<size_t>(n - first[i + 1]));  // every partner of a at most
    Edge* e = edges.data();
    int degree_a = 0;
    for (size_t j = i + 1; j < na; ++j) {
      const double x = da[i * na + j];
      if (x < min_distance) continue;
      for (int b = first[j]; b < first[j + 1]; ++b) {
        const int32_t l = nodes[b].second;
        const double y = dbk[l];
        const bool edge = (l != k) & (y >= min_distance) & (std::abs(x - y) < tolerance);
        e[n_edges].a = a, e[n_edges].b = b;
        n_edges += edge;
        degree_a += edge;
        degree[b] += edge;
      }
    }
    degree[a] += degree_a;
  }
  edges.resize(n_edges);
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return degree[a] > degree[b]; });
  std::vector<int> rank(n);
  for (int r = 0; r < n; ++r) rank[order[r]] = r;
  CorrespondenceGraph out;
  out.graph = BitGraph(n);
  out.nodes.resize(n);
  for (int r = 0; r < n; ++r) out.nodes[r] = nodes[order[r]];
  for (const Edge& e : edges) out.graph.add_edge(rank[e.a], rank[e.b]);
  return out;
}

CorrespondenceCliques correspondence_cliques(const CorrespondenceGraph& g, int clique_min,
                                             int clique_max, size_t cap) {
  const size_t per_root = std::max<size_t>(8, cap / 16);
  CliqueList found;
  bron_kerbosch(g.graph, clique_min, clique_max, cap, per_root, &found);
  CorrespondenceCliques out;
  // every clique found has clique_min..clique_max nodes (bron_kerbosch reports no other
  // size), so the copy fills the arrays exactly
  out.pairs.resize(found.vertices.size());
  out.start.resize(found.size() + 1);
  std::pair<int32_t, int32_t>* pairs = out.pairs.data();
  const int32_t* vertices = found.vertices.data();
  const int32_t* start = found.start.data();
  const std::pair<int32_t, int32_t>* nodes = g.nodes.data();
  int32_t filled = 0;
  size_t n = 0;
  out.start[0] = 0;
  for (int size = clique_max; size >= clique_min; --size)  // larger first, each in search order
    for (size_t i = 0; i < found.size(); ++i) {
      if (start[i + 1] - start[i] != size) continue;
      for (int32_t k = start[i]; k < start[i + 1]; ++k) pairs[filled++] = nodes[vertices[k]];
      out.start[++n] = filled;
    }
  return out;
}

std::vector<Rigid> principal_axes_starts(const std::vector<Eigen::Vector3d>& ref,
                                         const std::vector<Eigen::Vector3d>& probe) {
  auto frame = [](const std::vector<Eigen::Vector3d>& x, Eigen::Vector3d* centroid) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& p : x) c += p;
    c /= static_cast<double>(x.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto& p : x) cov.noalias() += (p - c) * (p - c).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    Eigen::Matrix3d e = eig.eigenvectors();  // columns by increasing eigenvalue
    if (e.determinant() < 0.0) e.col(0) = -e.col(0);
    *centroid = c;
    return e;
  };
  Eigen::Vector3d ca, cb;
  const Eigen::Matrix3d ea = frame(ref, &ca), eb = frame(probe, &cb);
  std::vector<Rigid> out;
  for (double s1 : {1.0, -1.0})
    for (double s2 : {1.0, -1.0}) {
      Rigid T;
      // det(diag(s1 s2, s2, s1)) = 1: each sign choice is a proper rotation
      T.R = ea * Eigen::Vector3d(s1 * s2, s2, s1).asDiagonal() * eb.transpose();
      T.t = ca - T.R * cb;
      out.push_back(T);
    }
  return out;
}

}  // namespace surfalign::detail
