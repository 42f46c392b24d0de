// Per-face geometry of a triangle mesh and the two dual graphs the points stage walks:
// the edge-dual graph (faces sharing an edge: METIS's graph, patch connectivity) and the
// extended dual graph of Baum & Hege 2006, Fig. 1 (faces sharing a vertex, weighted by
// the distance between barycentres), on which a multi-source Dijkstra approximates
// geodesic Voronoi cells.
#pragma once

#include "surfalign/mesh.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <utility>
#include <vector>

namespace surfalign::detail {

struct FaceGraph {
  int n_vertices = 0;
  int n_faces = 0;
  double area = 0.0;
  std::vector<Eigen::Vector3d> vertex;         // positions
  std::vector<Eigen::Vector3d> vertex_normal;  // unit
  std::vector<int32_t> face_vertex;            // 3 per face, counter-clockwise
  std::vector<int32_t> face_face;              // 3 per face, across edge (v_k, v_k+1); -1 on a boundary
  std::vector<double> face_area;
  std::vector<Eigen::Vector3d> face_centre;    // barycentre
  std::vector<Eigen::Vector3d> face_normal;    // unit (zero for a degenerate face)

  // Extended dual graph in compressed rows: the arcs of face f are
  // arcs[offset[f] .. offset[f + 1]).
  struct Arc {
    int32_t to;
    float weight;  // Å; float halves the memory the Dijkstra streams through
  };
  std::vector<int32_t> offset;
  std::vector<Arc> arcs;
  float shortest_arc = 0.0f, longest_arc = 0.0f;

  const int32_t* corners(int f) const { return &face_vertex[3 * static_cast<size_t>(f)]; }
};

// Throws std::invalid_argument for an empty mesh or non-finite coordinates.
FaceGraph build_face_graph(const TriMesh& mesh);

// Multi-source Dijkstra over the extended dual graph. For every face: the graph distance
// to the nearest source face and the index of that source (-1 if unreachable). A face
// given twice as a source belongs to its first occurrence. The queue is a bucket queue
// (Dial) with buckets no wider than the shortest arc, which settles each bucket's faces
// exactly in any order: no heap, O(1) per update. Buffers are kept between runs.
class DualDijkstra {
 public:
  explicit DualDijkstra(const FaceGraph& graph);
  void run(const std::vector<int32_t>& source_faces);
  // As run, but each source sits at a point of its face: the face and its extended-dual
  // neighbours start at their Euclidean distance from that point, so the cells follow
  // the point within its face instead of jumping from face to face.
  void run(const std::vector<int32_t>& source_faces,
           const std::vector<Eigen::Vector3d>& source_points);
  const std::vector<float>& distance() const { return distance_; }
  const std::vector<int32_t>& owner() const { return owner_; }

 private:
  void reset();
  void push(float d, int32_t face);
  void propagate();

  const FaceGraph& graph_;
  float width_ = 1.0f;  // of a bucket, Å
  std::vector<float> distance_;
  std::vector<int32_t> owner_;
  std::vector<char> settled_;
  std::vector<std::vector<int32_t>> buckets_;  // circular, a power of two of them
  size_t pending_ = 0;
};

// Closest point of triangle (a, b, c) to p (Ericson, Real-Time Collision Detection,
// §5.1.5); bary receives its barycentric coordinates.
Eigen::Vector3d closest_point_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                          const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                                          Eigen::Vector3d* bary);

}  // namespace surfalign::detail
