// The matching kernel of the alignment stage (private): rigid transforms, running Kabsch
// sums, the reference's neighbour grid and nearest-point voxels, and the Matcher that
// matches a probe's points under a transform (greedy or exact) and iterates match + refit.
#pragma once

#include "simd.hpp"
#include "surfalign/alignment.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

namespace surfalign::detail {

struct Rigid {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator()(const Eigen::Vector3d& x) const { return R * x + t; }
  Eigen::Matrix4d matrix() const;
  static Rigid from_matrix(const Eigen::Matrix4d& m);
};

// Sums of a weighted least-squares rigid fit, so a refit needs no copy of the pairs.
class KabschSums {
 public:
  void add(const Eigen::Vector3d& target, const Eigen::Vector3d& moving, double w = 1.0) {
    w_ += w;
    st_ += w * target;
    sm_ += w * moving;
    sq_ += w * (target.squaredNorm() + moving.squaredNorm());
    smt_.noalias() += (w * moving) * target.transpose();
  }
  double weight() const { return w_; }
  // The proper rigid T minimising Σ w |target − T moving|²; identity when no weight.
  Rigid solve() const { return solve(nullptr); }
  // The same, and that minimum (the weighted sum of squared residuals) in *residual.
  Rigid solve(double* residual) const;

 private:
  // The largest eigenvalue of Horn's quaternion matrix K (= Σ w t·(R m) at the best R,
  // centred) by Newton's method on its characteristic polynomial, with K and the
  // centred Σ w (|t|² + |m|²).
  double max_eigenvalue(Eigen::Matrix4d* K, double* g) const;
  double w_ = 0.0, sq_ = 0.0;
  Eigen::Vector3d st_ = Eigen::Vector3d::Zero(), sm_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d smt_ = Eigen::Matrix3d::Zero();  // Σ w moving targetᵀ
};

// RMS distance between two poses of one point set, from its first and second moments:
// mean |A x + b|² = tr(A M Aᵀ) + 2 bᵀ A μ + |b|², A = R1 − R2, b = t1 − t2.
class PoseDistance {
 public:
  PoseDistance() = default;
  explicit PoseDistance(const std::vector<Eigen::Vector3d>& x);
  double rms(const Rigid& a, const Rigid& b) const;

 private:
  Eigen::Vector3d mean_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d second_ = Eigen::Matrix3d::Zero();  // mean x xᵀ
};

// One molecule's points in the form the matcher reads.
struct PointSet {
  std::vector<Eigen::Vector3d> x, n;   // n empty: no normals
  std::vector<uint8_t> cls;            // point_class, 0 where not given
  std::vector<double> potential, lipophilicity, shape_index;  // empty: not given
  double potential_ms = 0.0, lipophilicity_ms = 0.0;          // mean squares
  int size() const { return static_cast<int>(x.size()); }
};
PointSet make_point_set(const SurfaceDescriptor& d);
// Farthest-point subsample, from the point farthest from the centroid; empty when n does
// not make it smaller than the whole set (the caller then takes all points).
std::vector<int32_t> farthest_point_subset(const std::vector<Eigen::Vector3d>& x, int n);
// Σ over the points of pair_weight(c, c): the weighted size of the score's normaliser.
double weighted_size(const PointSet& s, const AlignOptions& o);

// Candidate voxels: for each voxel of a fine grid over the reference (padded by the
// query radius), the points within radius of some place in the voxel (of its centre
// within radius + h·√3/2). A query is one voxel's short list, with no cell scan and no
// per-start neighbour list to rebuild; positions off the grid have no point that near.
// Points are stored with what the candidate test reads, in single precision, and the
// lists' coordinates once more in list order, for distance tests in vector lanes.
class PointGrid {
 public:
  struct Slot {
    Eigen::Vector3f x;
    int32_t index;
    Eigen::Vector3f n;  // zero without normals
    int32_t cls;
  };
  // h is raised as needed to keep the grid below max_voxels.
  void build(const PointSet& s, double radius, double h, size_t max_voxels = size_t{1} << 21);
  double radius() const { return radius_; }
  const Slot& slot(int32_t s) const { return slots_[s]; }
  const Slot* slots() const { return slots_.data(); }
  // The list of y's voxel: positions [*first, *last), false off the grid. Position k
  // holds the point lists()[k], whose coordinates are xs()[k], ys()[k], zs()[k].
  bool voxel(const Eigen::Vector3f& y, int32_t* first, int32_t* last) const {
    const Eigen::Vector3f c = (y - origin_) * inv_h_;
    if (!(c[0] >= 0.0f && c[1] >= 0.0f && c[2] >= 0.0f && c[0] < nx_ && c[1] < ny_ && c[2] < nz_)) return false;
    const size_t v = (static_cast<size_t>(c[2]) * ny_ + static_cast<size_t>(c[1])) * nx_ + static_cast<size_t>(c[0]);
    *first = start_[v];
    *last = start_[v + 1];
    return true;
  }
  const int32_t* lists() const { return list_.data(); }
  const float* xs() const { return list_x_.data(); }
  const float* ys() const { return list_y_.data(); }
  const float* zs() const { return list_z_.data(); }
  int32_t longest_list() const { return longest_; }

 private:
  Eigen::Vector3f origin_ = Eigen::Vector3f::Zero();
  float inv_h_ = 1.0f;
  double radius_ = 0.0;
  int nx_ = 0, ny_ = 0, nz_ = 0;
  std::vector<int32_t> start_, list_;
  std::vector<float> list_x_, list_y_, list_z_;
  int32_t longest_ = 0;
  std::vector<Slot> slots_;
};

// For each voxel of a fine grid, the point nearest its centre (-1 when none is within
// radius): an O(1) approximate nearest point, for ranking many starts cheaply.
class NearestVoxels {
 public:
  void build(const std::vector<Eigen::Vector3d>& x, double radius, double h);
  // The nearest point to each of n positions (-1 off the grid), given as coordinate
  // arrays in single precision, in a form the compiler vectorises: the many small
  // batches of the prescore.
  void nearest(const float* x, const float* y, const float* z, int n, int32_t* out) const;

 private:
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  double inv_h_ = 1.0;
  Eigen::Vector3f origin_f_ = Eigen::Vector3f::Zero();
  float inv_h_f_ = 1.0f;
  int nx_ = 0, ny_ = 0, nz_ = 0;
  std::vector<int32_t> nearest_;
};

// What the property terms need of one reference/probe pair: per point, the weighted
// property coordinates whose L1 distance is the pair's penalty in Å.
struct PropertyTerms {
  std::vector<Eigen::Vector3f> ref, probe;  // empty: no property term applies
};
PropertyTerms property_terms(const PointSet& ref, const PointSet& probe, const AlignOptions& o);

// Per pair of point classes (7 bits each), from the options: may the two be matched
// (classes_compatible, or always without match_classes) and the pair's weight.
struct ClassTables {
  explicit ClassTables(const AlignOptions& o);
  uint8_t compatible[128][128];
  float weight[128][128];
};

struct Match {
  Rigid T;
  double score = 0.0;
  double rmsd = 0.0;
  std::vector<std::pair<int32_t, int32_t>> pairs;  // (reference, probe), in acceptance order
  double weight = 0.0;                             // Σ pair weights
  int iterations = 0;
};

// Matches one probe against one reference; keeps its buffers between calls. Not shared
// between threads.
class Matcher {
 public:
  Matcher(const PointSet& ref, const PointGrid& grid, const PointSet& probe,
          const PropertyTerms& terms, const ClassTables& tables, const AlignOptions& options);

  // The best-scoring prefix of the matching under T of the probe points in subset (all
  // when null); normaliser is the N of the score. Fewer than 3 pairs: score 0, no pairs.
  double match(const Rigid& T, const std::vector<int32_t>* subset, double normaliser, Match* out);
  // Match and refit from T until the score gains no more than epsilon or max_iterations;
  // gives up early (returning what it has) when after two rounds the score is below
  // give_up_below. The result's T is the transform its pairs were matched under.
  Match iterate(const Rigid& T, const std::vector<int32_t>* subset, double normaliser,
                int max_iterations, double give_up_below = 0.0);
  // Whether match() uses the exact min-cost matching (the option's value at first).
  void set_exact(bool exact) { exact_ = exact; }
  // The refit of a match's pairs.
  Rigid refit(const Match& m) const;
  // The first step of match(): the candidate pairs under T.
  void collect(const Rigid& T, const std::vector<int32_t>* subset);

 private:
  struct Candidate {
    float key;
    int32_t p, q;
    // Left unset: collect() sizes cand_ for every point's whole list, writes each near
    // point and keeps those that pass, then cuts it back; clearing what is overwritten
    // or cut would cost as much again.
    Candidate() {}
    Candidate(float key, int32_t p, int32_t q) : key(key), p(p), q(q) {}
  };
  void sort_candidates();
  double greedy(double normaliser, Match* out);
  // std::log(w) of a sum of pair weights, kept for whole sums (log_table_).
  double log_weight(double w) {
    if (w >= 1.0 && w < static_cast<double>(log_table_.size())) {
      const int i = static_cast<int>(w);
      if (static_cast<double>(i) == w) {
        double& l = log_table_[i];
        if (std::isnan(l)) l = std::log(w);
        return l;
      }
    }
    return std::log(w);
  }
  double exact(double normaliser, Match* out);

  const PointSet& ref_;
  const PointGrid& grid_;
  const PointSet& probe_;
  const PropertyTerms& terms_;
  const ClassTables& tables_;
  const AlignOptions& o_;
  double d2_max_ = 0.0, cos_max_ = -1.0;
  float key_max_ = 0.0f;                // bound of the sort keys: d_max + the property weights
  bool use_normals_ = false, exact_ = false;

  std::vector<Candidate> cand_, sorted_;
  std::vector<float> voxel_d2_;         // collect()'s squared distances to one voxel's points
  std::vector<int32_t> voxel_near_;     // and the positions of those within d_max
  // The logarithms of the whole numbers a matching's Σ weights takes (NaN: not yet
  // asked): with whole pair weights (the default's 1 and 3) the same few hundred sums
  // recur in every matching, and each prefix of one is scored by the log of its sum.
  std::vector<double> log_table_;
  std::vector<Eigen::Vector3d> y_;      // transformed probe points (only those of the subset)
  std::vector<char> ref_used_, probe_used_;
  std::vector<std::pair<int32_t, int32_t>> accepted_;
  Match scratch_[2];
  struct ExactBuffers {
    std::vector<int32_t> node_of_probe, node_of_ref, to, cap, cand, start, adj, fill, prev;
    std::vector<double> cost, d2, pot, dist;
    std::vector<char> done;
    std::vector<std::pair<double, int>> heap;
  } exact_buffers_;
};

}  // namespace surfalign::detail
