#include "marching_tetrahedra.hpp"

#include <algorithm>
#include <vector>

namespace surfalign::detail {

using Eigen::Vector3d;

Polygonised marching_tetrahedra(const std::vector<double>& values, int nx, int ny, int nz,
                                const Vector3d& origin, double h) {
  Polygonised out;
  auto gid = [&](int x, int y, int z) { return (static_cast<long long>(z) * ny + y) * nx + x; };
  auto pos = [&](long long g) {
    const long long x = g % nx, y = (g / nx) % ny, z = g / (static_cast<long long>(nx) * ny);
    return Vector3d(origin.x() + h * x, origin.y() + h * y, origin.z() + h * z);
  };
  // Corner c of a cube (bit 0: +x, bit 1: +y, bit 2: +z); every tetrahedron edge joins
  // corners a ⊂ b, so (grid point of a, b - a) names a grid edge uniquely. The cubes of
  // layer z reach grid points of layers z and z + 1 only: two planes of eight slots
  // per point (by the parity of z) hold the vertex of each edge.
  const int perms[6][3] = {{1, 2, 4}, {1, 4, 2}, {2, 1, 4}, {2, 4, 1}, {4, 1, 2}, {4, 2, 1}};
  const long long plane = static_cast<long long>(nx) * ny;
  std::vector<int> edge_vertex(2 * plane * 8, -1);
  auto slot = [&](long long g, int dir) -> int& {
    return edge_vertex[(((g / plane) & 1) * plane + g % plane) * 8 + dir];
  };

  auto vertex_on = [&](long long ga, int ca, long long gb, int cb) {
    if (ca > cb) {
      std::swap(ca, cb);
      std::swap(ga, gb);
    }
    int& id = slot(ga, cb - ca);
    if (id >= 0) return id;
    const double fa = values[ga], fb = values[gb];
    // Kept off the grid points: a value of exactly 0 would put the vertices of all the
    // point's crossing edges on one spot, in triangles of zero area that the remesher
    // can neither orient nor collapse (one atom of radius 3 Å on a 0.6 Å grid).
    const double t = std::clamp(fa / (fa - fb), 0.02, 0.98);
    const Vector3d pa = pos(ga), pb = pos(gb);
    out.vertices.push_back(pa + t * (pb - pa));
    id = static_cast<int>(out.vertices.size()) - 1;
    return id;
  };
  // The triangle (a, b, c) on the grid edges whose midpoints are ma, mb, mc, facing
  // the positive side. Its orientation is read off the midpoints: the vertices may
  // coincide (a grid value exactly 0 puts the vertices of its edges all on the grid
  // point), the midpoints of distinct edges of a tetrahedron never do, and between the
  // two the triangle never turns over.
  auto emit = [&](int a, int b, int c, const Vector3d& ma, const Vector3d& mb,
                  const Vector3d& mc, const Vector3d& towards_positive) {
    if ((mb - ma).cross(mc - ma).dot(towards_positive) < 0) std::swap(b, c);
    out.triangles.push_back({a, b, c});
  };

  for (int z = 0; z + 1 < nz; ++z) {
    // The plane that held layer z - 1 now takes layer z + 1.
    if (z > 0) std::fill_n(edge_vertex.begin() + ((z + 1) & 1) * plane * 8, plane * 8, -1);
    for (int y = 0; y + 1 < ny; ++y)
      for (int x = 0; x + 1 < nx; ++x) {
        long long g[8];
        int npos = 0;
        for (int c = 0; c < 8; ++c) {
          g[c] = gid(x + (c & 1), y + ((c >> 1) & 1), z + ((c >> 2) & 1));
          npos += values[g[c]] >= 0.0;
        }
        if (npos == 0 || npos == 8) continue;
        for (const auto& p : perms) {
          const int corner[4] = {0, p[0], p[0] | p[1], 7};
          int neg[4], posi[4], nn = 0, np = 0;
          for (int k = 0; k < 4; ++k) {
            if (values[g[corner[k]]] >= 0.0)
              posi[np++] = corner[k];
            else
              neg[nn++] = corner[k];
          }
          if (nn == 0 || np == 0) continue;
          Vector3d cp = Vector3d::Zero(), cn = Vector3d::Zero();
          for (int k = 0; k < np; ++k) cp += pos(g[posi[k]]);
          for (int k = 0; k < nn; ++k) cn += pos(g[neg[k]]);
          const Vector3d up = cp / np - cn / nn;
          auto V = [&](int a, int b) { return vertex_on(g[a], a, g[b], b); };
          auto M = [&](int a, int b) { return Vector3d(0.5 * (pos(g[a]) + pos(g[b]))); };
          if (nn == 1) {
            emit(V(neg[0], posi[0]), V(neg[0], posi[1]), V(neg[0], posi[2]), M(neg[0], posi[0]),
                 M(neg[0], posi[1]), M(neg[0], posi[2]), up);
          } else if (np == 1) {
            emit(V(posi[0], neg[0]), V(posi[0], neg[1]), V(posi[0], neg[2]), M(posi[0], neg[0]),
                 M(posi[0], neg[1]), M(posi[0], neg[2]), up);
          } else {
            const int a = V(neg[0], posi[0]), b = V(neg[0], posi[1]);
            const int c = V(neg[1], posi[1]), d = V(neg[1], posi[0]);
            const Vector3d ma = M(neg[0], posi[0]), mb = M(neg[0], posi[1]);
            const Vector3d mc = M(neg[1], posi[1]), md = M(neg[1], posi[0]);
            emit(a, b, c, ma, mb, mc, up);
            emit(a, c, d, ma, mc, md, up);
          }
        }
      }
  }
  return out;
}

}  // namespace surfalign::detail
