// The last stage of an alignment (private): the probe's matched points fitted onto the
// reference's exact SES (point-to-plane ICP, trimmed), and the final score from each
// molecule's area lying on the other's surface.
#pragma once

#include "matching.hpp"
#include "surfalign/alignment.hpp"
#include "surfalign/ses.hpp"

#include <array>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <vector>

namespace surfalign::detail {

// What the refinement and the score read of a molecule besides its points: its exact
// SES (only the reference's is built: a SesDistance costs several alignments), the
// points' areas and the class of each surface atom.
struct ExactSurface {
  std::unique_ptr<SesDistance> ses;  // null: not built, or no surface atoms
  std::vector<double> area;          // per point, Å² (1 each without point_area)
  double total_area = 0.0;
  // Per surface atom: the point class most of the points nearest to it have (0: none),
  // so that the class of any place on the surface is that of its nearest atom whatever
  // the sampling; and per point, the class of its nearest atom.
  std::vector<uint8_t> atom_class;
  std::vector<uint8_t> point_class;
  // The SES's atoms, for bounds a query need not be made for: (centre, van der Waals
  // radius, SAS radius and its square), in SesDistance's order and arithmetic.
  struct Atom {
    Eigen::Vector3d c;
    double r, R, R2;
  };
  std::vector<Atom> atoms;
  // With the SES: a grid of cells (edge cell_edge, from lo), each listing in order the
  // atoms whose SAS sphere meets it, so the bounds read a point's few atoms instead of
  // all; a point outside the grid is outside every SAS sphere.
  Eigen::Vector3d lo = Eigen::Vector3d::Zero();
  double cell_edge = 0.0;
  int nx = 0, ny = 0, nz = 0;
  std::vector<int32_t> cell_start, cell_atoms;  // cell c: cell_atoms[cell_start[c] .. cell_start[c + 1])
};
// with_ses: build the distance function (its band covers every query made of it).
ExactSurface exact_surface(const SurfaceDescriptor& d, const AlignOptions& o, bool with_ses);
// For a surface built with_ses that many probes are scored on (an Aligner's reference):
// sets up its query cells over the whole SAS once (SesDistance::cache_region).
void cache_surface(ExactSurface* surface);

// One of SesDistance::kCacheSlots per thread: a call takes a free slot for as long as it
// queries and gives it back, waiting while all are taken.
class SlotPool {
 public:
  class Lease {
   public:
    Lease(SlotPool& pool);
    ~Lease();
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    int slot() const { return slot_; }

   private:
    SlotPool& pool_;
    int slot_;
  };

 private:
  std::mutex mutex_;
  std::condition_variable freed_;
  std::array<bool, SesDistance::kCacheSlots> busy_{};
};

// What the surface told a fit about some probe points at one pose: for each point it
// queried, whether it found a closest point and that point and the normal there. The
// final score at the same pose reads these instead of asking the surface again.
struct SurfaceAnswers {
  std::vector<int32_t> point;           // probe point indices, ascending
  std::vector<uint8_t> found;
  std::vector<Eigen::Vector3d> s, m;
};

struct SurfaceFit {
  Rigid T;
  int iterations = 0;
  int pairs = 0;       // points kept in the last round
  SurfaceAnswers last;  // of its last round, which queried at T
};

// Point-to-plane ICP of the probe's points `region` (moved by T0) onto `surface` (which
// must have its ses), each point weighted by its area.
SurfaceFit fit_to_surface(const ExactSurface& surface, int slot, const PointSet& probe,
                          const std::vector<double>& area, const std::vector<int32_t>& region,
                          const Rigid& T0, const AlignOptions& o);

// The final score of the probe moved by T, as SurfaceOverlap documents it, read on the
// reference's surface (which must have its ses). fit (may be null): a fit of the probe on
// that surface, whose last answers are reused where its pose is T to the bit. short_of
// (may be null; else need counts): set, the result left unfinished, when the walk over
// the points stops because the probe's area on the reference (probe_on_reference) surely
// stays below need: what the points walked cover and the areas of those left that are
// near enough to cover any (each covers at most its area) fall short of it.
SurfaceOverlap overlap(const ExactSurface& ref_surface, int ref_slot, const PointSet& probe,
                       const ExactSurface& probe_surface, const Rigid& T, const AlignOptions& o,
                       const SurfaceFit* fit = nullptr, double need = 0.0, bool* short_of = nullptr);

}  // namespace surfalign::detail
