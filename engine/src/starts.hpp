// Starts of the alignment stage (private): the typed correspondence graph of two
// molecules' heavy atoms, its small cliques by Bron–Kerbosch with Tomita pivoting
// (Tomita, Tanaka & Takahashi 2006), and the principal-axes frames.
#pragma once

#include "matching.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <utility>
#include <vector>

namespace surfalign::detail {

// Undirected graph as rows of adjacency bits.
class BitGraph {
 public:
  explicit BitGraph(int n = 0);
  void add_edge(int a, int b) {
    if (a == b) return;
    bits_[static_cast<size_t>(a) * words_ + (b >> 6)] |= uint64_t{1} << (b & 63);
    bits_[static_cast<size_t>(b) * words_ + (a >> 6)] |= uint64_t{1} << (a & 63);
  }
  bool has_edge(int a, int b) const { return (row(a)[b >> 6] >> (b & 63)) & 1u; }
  int size() const { return n_; }
  int words() const { return words_; }
  const uint64_t* row(int v) const { return bits_.data() + static_cast<size_t>(v) * words_; }
  int degree(int v) const;

 private:
  int n_ = 0, words_ = 0;
  std::vector<uint64_t> bits_;
};

// Bron–Kerbosch with pivoting, cut at max_size: each reported set is a clique of
// min_size..max_size vertices, those smaller than max_size are maximal, none is reported
// twice, and (uncapped) every maximal clique C with |C| >= min_size contains a reported
// one of min(|C|, max_size) vertices (the first ones along the search). With max_size >=
// the number of vertices, exactly the maximal cliques. Vertices are tried in index order.
// Stops after cap cliques; per_root_cap > 0 also limits the cliques under each top-level
// vertex, so a capped search still spreads over the graph.
std::vector<std::vector<int32_t>> bron_kerbosch(const BitGraph& g, int min_size, int max_size,
                                                size_t cap, size_t per_root_cap = 0);
// The same into flat storage: clique i is vertices[start[i] .. start[i + 1]).
struct CliqueList {
  std::vector<int32_t> vertices, start;
  size_t size() const { return start.empty() ? 0 : start.size() - 1; }
};
void bron_kerbosch(const BitGraph& g, int min_size, int max_size, size_t cap, size_t per_root_cap,
                   CliqueList* out);

struct CorrespondenceGraph {
  // (reference atom, probe atom) of equal type, by decreasing degree: a pair of truly
  // corresponding atoms agrees in distance with many others, so it comes first.
  std::vector<std::pair<int32_t, int32_t>> nodes;
  BitGraph graph;
};

// The largest correspondence graph the clique starts are sought in. Its adjacency bits
// take n²/8 bytes (128 MB at this size) and building it n² distance tests; two drugs
// make hundreds to a few thousand nodes, and two untyped (XYZR) inputs of 181 atoms
// still fit, where two small proteins would make millions, and the graph, built
// regardless, ran out of memory after minutes (17 GB, std::bad_alloc).
constexpr size_t kMaxCorrespondenceNodes = size_t{1} << 15;

// Edge between (i, k) and (j, l) when i != j, k != l, both distances d_A(i, j) and
// d_B(k, l) are >= min_distance and they differ by less than tolerance. Types empty on
// either side: every pair is a node. More than kMaxCorrespondenceNodes nodes: an empty
// graph (no clique starts; the principal axes remain).
CorrespondenceGraph correspondence_graph(const std::vector<Eigen::Vector3d>& ref_atoms,
                                         const std::vector<int32_t>& ref_types,
                                         const std::vector<Eigen::Vector3d>& probe_atoms,
                                         const std::vector<int32_t>& probe_types,
                                         double tolerance, double min_distance);

// Cliques of clique_min..clique_max nodes as atom pairs, flat: clique i is
// pairs[start[i] .. start[i + 1]). Larger ones first, each size in search order (high-
// degree nodes first). At most cap, at most max(8, cap / 16) under one top-level node.
struct CorrespondenceCliques {
  std::vector<std::pair<int32_t, int32_t>> pairs;
  std::vector<int32_t> start;
  size_t size() const { return start.empty() ? 0 : start.size() - 1; }
};
CorrespondenceCliques correspondence_cliques(const CorrespondenceGraph& g, int clique_min,
                                             int clique_max, size_t cap);

// The 4 proper rotations that carry the probe's principal axes onto the reference's
// (axes paired by eigenvalue, signs free), centroid onto centroid.
std::vector<Rigid> principal_axes_starts(const std::vector<Eigen::Vector3d>& ref,
                                         const std::vector<Eigen::Vector3d>& probe);

}  // namespace surfalign::detail
