#include "surfalign/surface.hpp"

#include "flood_fill.hpp"
#include "marching_tetrahedra.hpp"
#include "remesh.hpp"
#include "surfalign/ses.hpp"
#include "surfalign/validate.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>
#include <thread>
#include <tuple>

namespace surfalign {

using Eigen::Matrix3d;
using Eigen::Vector3d;

namespace {

// Grid spacing per target edge length (at most 0.6 Å, below): the grid and the
// polygoniser's vertices cost less the coarser it is, and the remesher makes the
// vertices the grid lacks. Measured against 1.6: the same accuracy on the 13 reference
// molecules at 20 and 80 per Å², all 486 CCDC ligands still closed and of genus 0.
constexpr double kGridPerEdge = 2.4;

double now() {
  using clock = std::chrono::steady_clock;
  return std::chrono::duration<double>(clock::now().time_since_epoch()).count();
}

// A frame that moves with the molecule: principal axes; where axes are degenerate,
// axes through atoms instead. Any rigid motion of the input moves this frame with it,
// so the mesh built in it does too. Each axis points to the side its third moment
// (the skew of the atoms' projections) leans to, else to the side of the farthest
// atom: both are kept by a motion and by any order of the atoms, so the grid, and the
// mesh, sit alike on the molecule however a file lists its atoms. A molecule
// symmetric about the plane normal to an axis (p-xylene), or whose axes are degenerate
// (benzene, CCl4), falls back to atoms in the order its input lists them (`listed`:
// indices into x, in that order), which a motion keeps; the canonical order of x, by
// coordinates, would not be.
Matrix3d molecule_frame(const std::vector<Vector3d>& x, const Vector3d& centroid,
                        const std::vector<int32_t>& listed) {
  Matrix3d C = Matrix3d::Zero();
  for (const auto& p : x) C += (p - centroid) * (p - centroid).transpose();
  Eigen::SelfAdjointEigenSolver<Matrix3d> es(C);
  const Vector3d ev = es.eigenvalues();  // ascending
  const double scale = std::max(ev(2), 1e-12);
  const bool distinct = (ev(2) - ev(1)) > 1e-3 * scale && (ev(1) - ev(0)) > 1e-3 * scale;
  auto first_with_component = [&](const Vector3d& axis, Vector3d* dir) {
    for (const int32_t k : listed) {
      const Vector3d& p = x[static_cast<size_t>(k)];
      Vector3d d = p - centroid;
      Vector3d perp = d - d.dot(axis) * axis;
      if (axis.isZero() ? d.norm() > 1e-3 : perp.norm() > 1e-3) {
        *dir = axis.isZero() ? d : perp;
        return true;
      }
    }
    return false;
  };
  Vector3d e1, e2;
  if (distinct) {
    e1 = es.eigenvectors().col(2);
    e2 = es.eigenvectors().col(1);
    auto orient = [&](Vector3d& e) {
      double skew = 0, scale3 = 0, far_plus = 0, far_minus = 0;
      for (const auto& p : x) {
        const double s = (p - centroid).dot(e);
        skew += s * s * s;
        scale3 += std::abs(s * s * s);
        far_plus = std::max(far_plus, s);
        far_minus = std::max(far_minus, -s);
      }
      // the same relative margin as the eigenvalues' above: a skew or an extent that
      // differs by less is a symmetry a moved or rounded copy might break either way
      if (std::abs(skew) > 1e-3 * scale3) {
        if (skew < 0) e = -e;
        return;
      }
      if (std::abs(far_plus - far_minus) > 1e-3) {
        if (far_plus < far_minus) e = -e;
        return;
      }
      for (const int32_t k : listed) {
        const double s = (x[static_cast<size_t>(k)] - centroid).dot(e);
        if (std::abs(s) > 1e-3) {
          if (s < 0) e = -e;
          return;
        }
      }
    };
    orient(e1);
    orient(e2);
  } else {
    Vector3d d;
    if (!first_with_component(Vector3d::Zero(), &d)) return Matrix3d::Identity();  // one atom
    e1 = d.normalized();
    if (first_with_component(e1, &d))
      e2 = d.normalized();
    else
      e2 = e1.unitOrthogonal();  // collinear atoms: the surface is symmetric about e1
  }
  Matrix3d R;
  R.col(0) = e1;
  R.col(1) = (e2 - e2.dot(e1) * e1).normalized();
  R.col(2) = R.col(0).cross(R.col(1));
  return R;
}

// The smallest angle of a triangle, in degrees: the one opposite its shortest edge.
double min_angle_deg(const Vector3d (&p)[3]) {
  int i = 0;
  double shortest = (p[1] - p[2]).squaredNorm();
  for (int k = 1; k < 3; ++k) {
    const double e = (p[(k + 1) % 3] - p[(k + 2) % 3]).squaredNorm();
    if (e < shortest) {
      shortest = e;
      i = k;
    }
  }
  const Vector3d a = p[(i + 1) % 3] - p[i], b = p[(i + 2) % 3] - p[i];
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / M_PI;
}

// An interpolating mesh lies inside convex parts of the surface and outside concave
// ones (chord error). Moving each vertex along the normal by the area-weighted mean
// deviation of its triangles makes the mesh unbiased: its enclosed volume and area
// converge an order faster. A triangle whose corners lie on the surface deviates from
// it by a quadratic that vanishes at the corners, so its mean deviation is the mean of
// the deviations at its edge midpoints; with the exact normals at both ends, an edge's
// midpoint lies off the surface by (n_b - n_a) . (p_b - p_a) / 8 (the sagitta
// kappa L^2 / 8 of the normal section, to third order in L), which needs no distance
// query. Across a crease the estimate is poor; the offset is capped at max_offset.
// Returns the offset of each vertex.
std::vector<double> remove_chord_bias(detail::LeanMesh& m, double max_offset) {
  using L = detail::LeanMesh;
  const int nv = m.n_vertices();
  std::vector<double> sum(nv, 0.0), wsum(nv, 0.0);
  auto edge_dev = [&](int c) {  // signed SES value at the midpoint of the edge opposite c
    const int a = m.V[L::next(c)], b = m.V[L::prev(c)];
    return -0.125 * (m.n[b] - m.n[a]).dot(m.p[b] - m.p[a]);
  };
  for (int c = 0; c < m.n_corners(); c += 3) {
    const int a = m.V[c], b = m.V[c + 1], d = m.V[c + 2];
    const double area = 0.5 * (m.p[b] - m.p[a]).cross(m.p[d] - m.p[a]).norm();
    const double dev = (edge_dev(c) + edge_dev(c + 1) + edge_dev(c + 2)) * area / 3.0;
    for (int v : {a, b, d}) {
      sum[v] += dev;
      wsum[v] += area;
    }
  }
  std::vector<double> offset(nv, 0.0);
  for (int v = 0; v < nv; ++v) {
    if (wsum[v] > 0) offset[v] = -std::clamp(sum[v] / wsum[v], -max_offset, max_offset);
    m.p[v] += offset[v] * m.n[v];
  }
  return offset;
}

// A point on the surface near vertex v of m (at p, SES value q->value): its closest
// point where project() gives one, else the crossing of a line from p by bisection:
// along the vertex normal, or towards the nearest neighbour on the other side (next to
// a crease the closest point from the solvent side is not on the surface, and the
// normal can run along the crease). *q holds the query at the result on return; p
// itself comes back if neither line crosses the surface.
Vector3d onto_surface(const SesDistance& f, const detail::LeanMesh& m, int v, const Vector3d& p,
                      SesQuery* q, int slot) {
  Vector3d on;
  if (f.project(p, &on, nullptr, slot)) {
    *q = f.query_cached(on, slot);
    return on;
  }
  const double d = q->value;
  const bool outside = d > 0;
  auto bisect = [&](Vector3d lo, Vector3d hi) {  // lo on p's side, hi on the other
    for (int k = 0; k < 40; ++k) {
      const Vector3d mid = 0.5 * (lo + hi);
      ((f.query_cached(mid, slot).value > 0) == outside ? lo : hi) = mid;
    }
    *q = f.query_cached(lo, slot);
    return lo;
  };
  // Along the normal, far enough for a normal a little off the gradient.
  const Vector3d& n = m.n[v];
  const Vector3d across = p - (outside ? 1.0 : -1.0) * (4 * std::abs(d) + 0.02) * n;
  if ((f.query_cached(across, slot).value > 0) != outside) return bisect(p, across);
  // Towards the nearest neighbour on the other side.
  const Vector3d* other = nullptr;
  int c = m.vc[v];
  do {
    const Vector3d& w = m.p[m.V[detail::LeanMesh::next(c)]];
    if ((f.query_cached(w, slot).value > 0) != outside &&
        (!other || (w - p).squaredNorm() < (*other - p).squaredNorm()))
      other = &w;
    c = m.swing(c);
  } while (c != m.vc[v]);
  return other ? bisect(p, *other) : p;
}

// Components of a closed mesh enclosing negative volume are interior cavities: they go.
void remove_cavities(detail::LeanMesh& m, SurfaceMesh* out) {
  const int nf = m.n_corners() / 3;
  std::vector<double> vol;
  const std::vector<int> comp = detail::flood_fill(
      nf,
      [&](int f, auto&& reach) {
        for (int k = 0; k < 3; ++k) reach(m.O[3 * f + k] / 3);
      },
      [&](int f, int id) {
        if (id == static_cast<int>(vol.size())) vol.push_back(0.0);
        const Vector3d &p0 = m.p[m.V[3 * f]], &p1 = m.p[m.V[3 * f + 1]], &p2 = m.p[m.V[3 * f + 2]];
        vol[id] += p0.dot(p1.cross(p2)) / 6.0;
      },
      nullptr);
  for (double v : vol) {
    if (v < 0) {
      ++out->cavities;
      out->cavity_volume += -v;
    } else {
      ++out->components;
    }
  }
  if (!out->cavities) return;
  for (int f = 0; f < nf; ++f) {
    if (vol[comp[f]] >= 0) continue;
    m.dead[f] = 1;
    for (int k = 0; k < 3; ++k) m.vc[m.V[3 * f + k]] = -1;  // a closed component goes whole
  }
  detail::compact(m);
}

// The exact SES distance on a grid of spacing h over [lo, hi] (padded), polygonised by
// marching tetrahedra (vertices not yet on the surface).
void polygonise(const SesDistance& f, const Vector3d& lo, const Vector3d& hi, double h,
                int threads, detail::LeanMesh* out, detail::Slabs* slabs,
                double* seconds_grid, double* seconds_polygonise) {
  const double t0 = now();
  // ses_mesh() checked the size of this grid (check_grid_size), before any allocation
  // and before the casts below could overflow.
  Vector3d origin;
  int dims[3];
  for (int k = 0; k < 3; ++k) {
    origin(k) = std::floor(lo(k) / h - 2.0) * h;  // lattice at multiples of h in the frame
    dims[k] = static_cast<int>(std::ceil((hi(k) - origin(k)) / h)) + 3;
  }
  std::vector<double> values;
  f.evaluate_grid(origin, h, dims[0], dims[1], dims[2], &values, threads);
  const double t1 = now();
  *seconds_grid = t1 - t0;

  detail::Polygonised poly = detail::marching_tetrahedra(values, dims[0], dims[1], dims[2], origin, h);
  values.clear();
  values.shrink_to_fit();
  *slabs = detail::Slabs::balanced(poly.vertices, threads);
  // The vertices stay where the grid put them, with the mesh normals: the remesher's
  // first pass works on them as they are, its second projects them.
  if (!detail::build_lean_mesh(std::move(poly.vertices), {}, poly.triangles, out, threads))
    throw std::runtime_error("surface polygonisation produced faces that do not form a "
                             "closed manifold");
  for (int v = 0; v < out->n_vertices(); ++v) out->n[v] = detail::mesh_normal(*out, v);
  *seconds_polygonise = now() - t1;
}

// Handles (genus) summed over the components of a closed mesh.
int count_handles(const detail::LeanMesh& m) {
  int handles = 0;
  for (int chi : detail::euler_characteristics(m)) handles += std::max(0, (2 - chi) / 2);
  return handles;
}

}  // namespace

std::vector<int32_t> canonical_atom_order(const std::vector<Vector3d>& centres,
                                          const std::vector<double>& radii) {
  std::vector<int32_t> order(centres.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int32_t>(i);
  auto radius = [&radii](int32_t i) { return static_cast<size_t>(i) < radii.size() ? radii[static_cast<size_t>(i)] : 0.0; };
  std::stable_sort(order.begin(), order.end(), [&](int32_t i, int32_t j) {
    const Vector3d &p = centres[static_cast<size_t>(i)], &q = centres[static_cast<size_t>(j)];
    return std::make_tuple(p.x(), p.y(), p.z(), radius(i)) <
           std::make_tuple(q.x(), q.y(), q.z(), radius(j));
  });
  return order;
}

SurfaceMesh ses_mesh(const std::vector<Vector3d>& centres_given,
                     const std::vector<double>& radii_given, const SurfaceOptions& o,
                     const std::vector<int32_t>& input_index) {
  validate_atoms(centres_given, radii_given, o.probe_radius);
  validate(o);
  if (!input_index.empty() && input_index.size() != centres_given.size())
    throw std::invalid_argument("ses_mesh: " + std::to_string(input_index.size()) +
                                " input indices for " + std::to_string(centres_given.size()) + " atoms");
  SurfaceMesh out;
  // the atoms in canonical order (order[k]: the k-th's index as given); the atom
  // indices that come out are mapped back
  const std::vector<int32_t> order = canonical_atom_order(centres_given, radii_given);
  std::vector<Vector3d> centres(order.size());
  std::vector<double> radii(order.size());
  for (size_t k = 0; k < order.size(); ++k) {
    centres[k] = centres_given[static_cast<size_t>(order[k])];
    radii[k] = radii_given[static_cast<size_t>(order[k])];
  }
  // an atom as the caller's input numbers it, and the sorted atoms in that input's order
  auto input_of = [&](int32_t k) {
    const int32_t given = order[static_cast<size_t>(k)];
    return input_index.empty() ? given : input_index[static_cast<size_t>(given)];
  };
  std::vector<int32_t> listed(order.size());
  for (size_t k = 0; k < listed.size(); ++k) listed[k] = static_cast<int32_t>(k);
  std::stable_sort(listed.begin(), listed.end(),
                   [&](int32_t a, int32_t b) { return input_of(a) < input_of(b); });

  Vector3d centroid = Vector3d::Zero();
  for (const auto& c : centres) centroid += c;
  centroid /= static_cast<double>(centres.size());
  const Matrix3d R = molecule_frame(centres, centroid, listed);
  std::vector<Vector3d> local(centres.size());
  for (size_t i = 0; i < centres.size(); ++i) local[i] = R.transpose() * (centres[i] - centroid);

  const double edge = mesh_edge_length(o.vertex_density);
  const double h = std::clamp(kGridPerEdge * edge, 0.05, 0.6);
  const double band = std::clamp(3.0 * h, 0.3, 1.0);
  Vector3d lo = local[0], hi = local[0];
  for (size_t i = 0; i < local.size(); ++i) {
    lo = lo.cwiseMin(local[i] - Vector3d::Constant(radii[i]));
    hi = hi.cwiseMax(local[i] + Vector3d::Constant(radii[i]));
  }
  check_grid_size(hi - lo, h, o.vertex_density);
  SesDistance f(local, radii, o.probe_radius, band);
  // An exposed atom is a convex patch of its own radius: like the probe (validate()),
  // it must be wider than one triangle for the mesh to follow it.
  for (int i = 0; i < f.n_atoms(); ++i)
    if (radii[i] < edge && f.exposed(i)) {
      const double denser = o.vertex_density * (edge / radii[i]) * (edge / radii[i]);
      throw std::invalid_argument(
          "atom " + std::to_string(input_of(i) + 1) + " (radius " + format_number(radii[i]) +
          " Å) is on the surface but smaller than the mesh edge, " + format_number(edge) +
          " Å at " + format_number(o.vertex_density) + " vertices per Å²: use larger radii" +
          (denser <= kMaxVertexDensity ? " or a vertex density of at least " + format_number(denser)
                                       : std::string()));
    }
  const int threads = thread_count(o.threads, SesDistance::kCacheSlots);  // a query slot each
  detail::LeanMesh lean;
  detail::Slabs slabs;
  polygonise(f, lo, hi, h, threads, &lean, &slabs, &out.seconds_grid,
             &out.seconds_polygonise);
  out.grid_spacing = h;
  // A neck or crease narrower than the grid can come out as a handle the surface does
  // not have (3FRJ_A49 at 20 per Å²). Handles from the grid vanish on a finer one; real
  // ones (a macrocycle the probe passes through) stay, and then the coarse mesh is kept.
  for (int refine = 0, handles = count_handles(lean); refine < 2 && handles > 0; ++refine) {
    const double finer = out.grid_spacing * 0.6;
    try {
      check_grid_size(hi - lo, finer, o.vertex_density);
    } catch (const std::invalid_argument&) {
      break;  // too large to refine: the coarse mesh stays, as when refining does not help
    }
    double sg = 0, sp = 0;
    detail::LeanMesh candidate;
    detail::Slabs candidate_slabs;
    polygonise(f, lo, hi, finer, threads, &candidate, &candidate_slabs, &sg,
               &sp);
    out.seconds_grid += sg;
    out.seconds_polygonise += sp;
    const int fewer = count_handles(candidate);
    if (fewer >= handles) break;
    lean = std::move(candidate);
    slabs = std::move(candidate_slabs);
    out.grid_spacing = finer;
    handles = fewer;
  }
  const double t2 = now();

  detail::Projector project = [&f](const Vector3d& x, Vector3d* on, Vector3d* n, int slot) {
    return f.project(x, on, n, slot);
  };
  detail::RemeshOptions ro;
  ro.target_edge = edge;
  ro.iterations = o.remesh_iterations;
  ro.slabs = slabs;
  detail::isotropic_remesh(lean, project, ro);
  double t3 = now();
  out.seconds_remesh = t3 - t2;

  remove_cavities(lean, &out);
  std::vector<double> offset(lean.n_vertices(), 0.0);
  if (o.unbias) offset = remove_chord_bias(lean, o.max_offset);

  // The topology is final: the OpenMesh form and its manifold check go to a second
  // thread while this one places, measures and moves the vertices into the input frame.
  auto build_trimesh = [&] {
    detail::to_trimesh(lean, &out.mesh);
    out.closed_manifold = check_manifold(out.mesh).closed_manifold;
  };
  std::thread build;
  if (threads > 1)
    build = std::thread(build_trimesh);
  else
    build_trimesh();
  const int nv = lean.n_vertices();
  std::vector<Vector3d> at(nv), normal(nv);  // in the input frame
  out.max_abs_distance = 0;
  out.nearest_atom.resize(nv);
  std::vector<double> worst(slabs.count(), 0.0);
  detail::parallel_for(
      nv, slabs, [&](size_t v) { return lean.p[v].z(); },
      [&](size_t v, int slot) {
        Vector3d p = lean.p[v];
        if (lean.placed[v]) {
          // On the surface before the offset: as the distance is 1-Lipschitz, it is
          // now within |offset| of it; no query needed.
          worst[slot] = std::max(worst[slot], std::abs(offset[v]));
          out.nearest_atom[v] = f.nearest_atom_cached(p, slot);
        } else {
          // A vertex the remesher could not place (next to a cusp or crease): measured,
          // and put onto the surface if it is off.
          SesQuery q = f.query_cached(p, slot);
          if (std::abs(q.value) > o.max_offset * 1.25)
            p = onto_surface(f, lean, static_cast<int>(v), p, &q, slot);
          worst[slot] = std::max(worst[slot], std::abs(q.value));
          out.nearest_atom[v] = q.atom >= 0 ? q.atom : f.nearest_atom(p);
        }
        at[v] = centroid + R * p;
        normal[v] = R * lean.n[v];
      });
  for (double w : worst) out.max_abs_distance = std::max(out.max_abs_distance, w);
  for (int32_t& a : out.nearest_atom)
    if (a >= 0 && static_cast<size_t>(a) < order.size()) a = order[static_cast<size_t>(a)];
  const size_t nf = lean.n_corners() / 3;
  out.min_angles.resize(nf);
  for (size_t f = 0; f < nf; ++f) {
    const Vector3d p[3] = {at[lean.V[3 * f]], at[lean.V[3 * f + 1]], at[lean.V[3 * f + 2]]};
    out.min_angles[f] = min_angle_deg(p);
  }
  if (build.joinable()) build.join();
  TriMesh& m = out.mesh;
  for (auto v : m.vertices()) {  // to_trimesh keeps the vertex order
    m.set_point(v, to_om(at[v.idx()]));
    m.set_normal(v, to_om(normal[v.idx()]));
  }
  m.update_face_normals();
  out.area = mesh_area(m);
  out.volume = mesh_volume(m);
  out.seconds_finish = now() - t3;
  return out;
}

}  // namespace surfalign
