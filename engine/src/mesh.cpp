#include "surfalign/mesh.hpp"

#include "flood_fill.hpp"

#include <cstdio>
#include <cstring>
#include <fstream>
#include <stdexcept>

namespace surfalign {

MeshArrays to_arrays(const TriMesh& mesh) {
  MeshArrays a;
  a.vertices.reserve(3 * mesh.n_vertices());
  a.normals.reserve(3 * mesh.n_vertices());
  for (auto v : mesh.vertices()) {
    const auto& p = mesh.point(v);
    const auto& n = mesh.normal(v);
    a.vertices.insert(a.vertices.end(), {p[0], p[1], p[2]});
    a.normals.insert(a.normals.end(), {n[0], n[1], n[2]});
  }
  a.faces.reserve(3 * mesh.n_faces());
  for (auto f : mesh.faces())
    for (auto v : mesh.fv_range(f)) a.faces.push_back(static_cast<int32_t>(v.idx()));
  return a;
}

TriMesh from_arrays(const std::vector<double>& vertices, const std::vector<int32_t>& faces) {
  TriMesh mesh;
  const size_t nv = vertices.size() / 3;
  std::vector<TriMesh::VertexHandle> vh(nv);
  for (size_t i = 0; i < nv; ++i)
    vh[i] = mesh.add_vertex({vertices[3 * i], vertices[3 * i + 1], vertices[3 * i + 2]});
  for (size_t f = 0; f + 2 < faces.size(); f += 3) {
    for (int k = 0; k < 3; ++k)
      if (faces[f + k] < 0 || static_cast<size_t>(faces[f + k]) >= nv)
        throw std::invalid_argument("face refers to a vertex that does not exist");
    if (!mesh.add_face(vh[faces[f]], vh[faces[f + 1]], vh[faces[f + 2]]).is_valid())
      throw std::invalid_argument("faces do not form an oriented 2-manifold");
  }
  mesh.update_normals();
  return mesh;
}

double mesh_area(const TriMesh& mesh) {
  double area = 0.0;
  for (auto f : mesh.faces()) area += mesh.calc_face_area(f);
  return area;
}

double mesh_volume(const TriMesh& mesh) {
  // Tetrahedra from the vertices' centroid rather than the origin: the sum is the same
  // for a closed mesh, but far from the origin each term grows with the distance and
  // the cancellation between them eats the digits of the result.
  OpenMesh::Vec3d o(0, 0, 0);
  for (auto v : mesh.vertices()) o += mesh.point(v);
  if (mesh.n_vertices() > 0) o /= static_cast<double>(mesh.n_vertices());
  double six_v = 0.0;
  for (auto f : mesh.faces()) {
    auto it = mesh.cfv_iter(f);
    const auto a = mesh.point(*it) - o;
    const auto b = mesh.point(*++it) - o;
    const auto c = mesh.point(*++it) - o;
    six_v += OpenMesh::dot(a, OpenMesh::cross(b, c));
  }
  return six_v / 6.0;
}

std::vector<int> face_components(const TriMesh& mesh, int* n_components) {
  return detail::flood_fill(
      static_cast<int>(mesh.n_faces()),
      [&](int f, auto&& reach) {
        for (auto g : mesh.ff_range(TriMesh::FaceHandle(f))) reach(g.idx());
      },
      [](int, int) {}, n_components);
}

ManifoldReport check_manifold(const TriMesh& mesh) {
  ManifoldReport r;
  for (auto e : mesh.edges())
    if (mesh.is_boundary(e)) ++r.boundary_edges;
  // OpenMesh cannot represent non-manifold edges; a vertex is non-manifold when its
  // incident faces do not form a single fan (OpenMesh can hold such vertices).
  for (auto v : mesh.vertices()) {
    if (mesh.is_isolated(v)) {
      ++r.nonmanifold_vertices;
      continue;
    }
    if (!mesh.is_manifold(v)) {
      ++r.nonmanifold_vertices;
      continue;
    }
    size_t fan = 0;
    for (auto h : mesh.voh_range(v)) {
      (void)h;
      ++fan;
    }
    size_t faces = 0;
    for (auto f : mesh.vf_range(v)) {
      (void)f;
      ++faces;
    }
    if (!mesh.is_boundary(v) && fan != faces) ++r.nonmanifold_vertices;
  }
  int nc = 0;
  auto comp = face_components(mesh, &nc);
  r.components = nc;
  std::vector<long> V(nc, 0), E(nc, 0), F(nc, 0);
  for (auto f : mesh.faces()) ++F[comp[f.idx()]];
  for (auto e : mesh.edges()) {
    auto h = mesh.halfedge_handle(e, 0);
    auto f = mesh.face_handle(h);
    if (!f.is_valid()) f = mesh.face_handle(mesh.halfedge_handle(e, 1));
    if (f.is_valid()) ++E[comp[f.idx()]];
  }
  for (auto v : mesh.vertices()) {
    for (auto f : mesh.vf_range(v)) {
      ++V[comp[f.idx()]];
      break;
    }
  }
  r.euler.resize(nc);
  for (int c = 0; c < nc; ++c) r.euler[c] = static_cast<int>(V[c] - E[c] + F[c]);
  r.closed_manifold = r.boundary_edges == 0 && r.nonmanifold_vertices == 0 && mesh.n_faces() > 0;
  return r;
}

void write_ply(const std::string& path, const MeshArrays& mesh, const std::vector<uint8_t>& colors) {
  const size_t nv = mesh.vertices.size() / 3, nf = mesh.faces.size() / 3;
  const bool with_color = !colors.empty();
  if (with_color && colors.size() != 3 * nv)
    throw std::invalid_argument("write_ply: need 3 colour bytes per vertex");
  if (mesh.normals.size() != mesh.vertices.size())
    throw std::invalid_argument("write_ply: need one normal per vertex");
  std::ofstream out(path, std::ios::binary);
  if (!out) throw std::runtime_error("cannot write '" + path + "'");
  out << "ply\nformat binary_little_endian 1.0\ncomment surfalign " SURFALIGN_VERSION "\n"
      << "element vertex " << nv << "\n"
      << "property float x\nproperty float y\nproperty float z\n"
      << "property float nx\nproperty float ny\nproperty float nz\n";
  if (with_color) out << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out << "element face " << nf << "\nproperty list uchar int vertex_indices\nend_header\n";
  for (size_t i = 0; i < nv; ++i) {
    float rec[6];
    for (int k = 0; k < 3; ++k) {
      rec[k] = static_cast<float>(mesh.vertices[3 * i + k]);
      rec[3 + k] = static_cast<float>(mesh.normals[3 * i + k]);
    }
    out.write(reinterpret_cast<const char*>(rec), sizeof rec);
    if (with_color) out.write(reinterpret_cast<const char*>(&colors[3 * i]), 3);
  }
  for (size_t f = 0; f < nf; ++f) {
    const uint8_t three = 3;
    out.write(reinterpret_cast<const char*>(&three), 1);
    out.write(reinterpret_cast<const char*>(&mesh.faces[3 * f]), 3 * sizeof(int32_t));
  }
  out.close();  // the last buffer's write can fail too (a full disk, a size limit)
  if (!out) throw std::runtime_error("error while writing '" + path + "'");
}

}  // namespace surfalign
