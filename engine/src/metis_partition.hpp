// The initial patches of the points stage: METIS k-way partitions of the edge-dual graph
// (triangles as nodes, the graph PartMeshDual with ncommon = 2 would build), run per
// connected component of the mesh with the parts shared out by area, followed by a
// repair of what METIS does not guarantee (every part non-empty and edge-connected). METIS status codes become exceptions here.
#pragma once

#include "face_graph.hpp"

#include <cstdint>
#include <vector>

namespace surfalign::detail {

struct FacePartition {
  std::vector<int32_t> part;  // per face, in [0, n_parts); -1 for a component given no part
  int disconnected_pieces = 0;  // pieces METIS left apart from their part, merged into a neighbour
  int empty_parts = 0;          // parts METIS left empty, filled by splitting the largest part
};

// Requires 1 <= n_parts <= graph.n_faces. Parts are balanced by area (element weights).
FacePartition partition_faces(const FaceGraph& graph, int n_parts, int seed);

}  // namespace surfalign::detail
