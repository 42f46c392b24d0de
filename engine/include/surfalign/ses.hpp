// The exact solvent-excluded surface (SES) as a distance function.
// With SAS spheres S_i = (c_i, r_i + r_p), the probe centres that touch no atom form
// A = {c : |c - c_i| >= r_i + r_p for all i}; the SES is {x : dist(x, A) = r_p}. The
// nearest point of the boundary of A is a radial projection onto one sphere, the
// nearest point of a circle where two spheres meet, or a point where three meet,
// whichever is closest among those no other sphere buries (Connolly 1983; docs/method.md, section 1).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <memory>
#include <vector>

namespace surfalign {

struct SesQuery {
  // r_p - dist(x, A): > 0 on the solvent side, < 0 inside the molecule, 0 on the SES.
  // Exact where |value| < band, clamped to [-band, r_p] beyond.
  double value = 0.0;
  // Nearest probe centre (nearest point of the boundary of A); valid when has_probe.
  Eigen::Vector3d probe = Eigen::Vector3d::Zero();
  bool has_probe = false;
  // The atom whose SAS sphere holds x deepest, which is the atom whose van der Waals
  // sphere is nearest to x (as nearest_atom()); -1 where x is outside the SAS.
  int atom = -1;
  // The nearest probe position is the radial projection of x onto an SAS sphere (x
  // faces a convex, contact part of the surface).
  bool radial = false;
};

class SesDistance {
 public:
  // Throws std::invalid_argument for input outside validate_atoms()'s ranges, and for
  // atoms so crowded that their spheres overlap more than kMaxOverlaps times.
  SesDistance(const std::vector<Eigen::Vector3d>& centres, const std::vector<double>& radii,
              double probe_radius, double band = 1.0);
  ~SesDistance();
  SesDistance(SesDistance&&) noexcept;
  SesDistance& operator=(SesDistance&&) noexcept;

  // Up to this many threads may query one SesDistance at once, each with its own slot.
  static constexpr int kCacheSlots = 4;

  // A query at a point with a non-finite coordinate answers value NaN, no probe and no
  // atom (nearest_atom() and nearest_atom_cached() -1, project() false): no point of
  // space, so neither solvent nor molecule.
  SesQuery query(const Eigen::Vector3d& x) const;
  // The same value, with the features near each small cell gathered once and kept:
  // much faster for many queries on one surface. One cache per slot in
  // [0, kCacheSlots): calls with different slots may run in parallel, calls with the
  // same slot may not. The value does not depend on the slot.
  SesQuery query_cached(const Eigen::Vector3d& x, int slot = 0) const;
  // The same value through the same caches, for queries scattered a few per small cell
  // (points of another molecule): the cell a query shares with no other is not set up,
  // the query reads the larger cell around it instead.
  SesQuery query_sparse(const Eigen::Vector3d& x, int slot = 0) const;
  double signed_distance(const Eigen::Vector3d& x) const { return query(x).value; }
  // Sets up the small cells of the query cache over the box [lo, hi] once, for every
  // slot: a function that many scattered points are measured on (a reference that many
  // probes are scored on) then answers each from its small cell, the same value.
  // Not thread-safe: call it before the queries.
  void cache_region(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi);

  // Nearest point on the SES to x (x within the band); the outward unit normal there.
  // Returns false where the nearest point is not unique (a cusp, or x outside the SAS),
  // and where the point it would give is not on the surface (x on the solvent side of
  // a crease, where a second probe position comes nearer on the way).
  // Uses query_cached(x, slot).
  bool project(const Eigen::Vector3d& x, Eigen::Vector3d* on_surface,
               Eigen::Vector3d* normal, int slot = 0) const;

  // Index of the atom whose van der Waals sphere is nearest to x.
  int nearest_atom(const Eigen::Vector3d& x) const;
  // The same through the query cache of `slot` (as query_cached(x, slot).atom where x
  // is inside the SAS), without resolving the distance: a fraction of a query.
  int nearest_atom_cached(const Eigen::Vector3d& x, int slot = 0) const;

  double probe_radius() const;
  double band() const;
  int n_atoms() const;

  // Evaluates the function on a regular grid origin + (i, j, k) * h, i fastest, for a
  // polygoniser: the values query() would give, except below -sqrt(3) h (where no grid
  // edge at the point changes sign), clamped there. Uses blocks so each block gathers
  // its features once, shared out over `threads` threads (thread_count's rule: 0 is
  // one per core, and no more than there are blocks).
  void evaluate_grid(const Eigen::Vector3d& origin, double h, int nx, int ny, int nz,
                     std::vector<double>* values, int threads = 1) const;

  // Some part of the atom's SAS sphere is on the SAS boundary (the atom is on the SES).
  bool exposed(int atom) const;

  // Counts of the features of the SAS boundary (for reports and tests).
  int n_exposed_circles() const;
  int n_exposed_vertices() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace surfalign
