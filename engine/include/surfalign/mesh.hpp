// Triangle meshes of molecular surfaces: an OpenMesh half-edge mesh in double
// precision, the representation every later stage (points, properties, matching)
// walks over, plus small queries on it (area, volume, manifold checks).
#pragma once

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstdint>
#include <string>
#include <vector>

namespace surfalign {

struct MeshTraits : public OpenMesh::DefaultTraits {
  using Point = OpenMesh::Vec3d;
  using Normal = OpenMesh::Vec3d;
  VertexAttributes(OpenMesh::Attributes::Normal | OpenMesh::Attributes::Status);
  FaceAttributes(OpenMesh::Attributes::Normal | OpenMesh::Attributes::Status);
  EdgeAttributes(OpenMesh::Attributes::Status);
  HalfedgeAttributes(OpenMesh::Attributes::PrevHalfedge);
};
using TriMesh = OpenMesh::TriMesh_ArrayKernelT<MeshTraits>;

inline Eigen::Vector3d to_eigen(const OpenMesh::Vec3d& p) { return {p[0], p[1], p[2]}; }
inline OpenMesh::Vec3d to_om(const Eigen::Vector3d& p) { return {p[0], p[1], p[2]}; }

// Flat arrays, the form meshes cross to Python and to files in.
struct MeshArrays {
  std::vector<double> vertices;   // 3 per vertex
  std::vector<double> normals;    // 3 per vertex
  std::vector<int32_t> faces;     // 3 per triangle, counter-clockwise seen from outside
};
MeshArrays to_arrays(const TriMesh& mesh);
TriMesh from_arrays(const std::vector<double>& vertices, const std::vector<int32_t>& faces);

double mesh_area(const TriMesh& mesh);
// Signed enclosed volume (divergence theorem); positive for outward-oriented shells.
double mesh_volume(const TriMesh& mesh);

struct ManifoldReport {
  bool closed_manifold = false;   // every edge in two faces, every vertex one fan, consistent orientation
  int boundary_edges = 0;
  int nonmanifold_vertices = 0;
  int components = 0;
  std::vector<int> euler;         // Euler characteristic per component
};
ManifoldReport check_manifold(const TriMesh& mesh);

// Connected components by face adjacency; returns the component index of each face.
std::vector<int> face_components(const TriMesh& mesh, int* n_components);

// Writes binary little-endian PLY: vertex x y z nx ny nz [red green blue], face vertex_indices.
// colors, if non-empty, holds 3 bytes per vertex.
void write_ply(const std::string& path, const MeshArrays& mesh,
               const std::vector<uint8_t>& colors = {});

}  // namespace surfalign
