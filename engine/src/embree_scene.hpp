// Ray casting and closest-point queries on one triangle mesh with Embree 3 (the paper
// used an octree). Embree works in float; every answer is refined on the double-precision
// triangle, so returned points lie on the mesh to double rounding. The scene holds the
// vertices relative to an origin near the mesh, and each query is moved by it in double
// first: single precision then resolves the molecule's own size, not its distance from
// the origin (a float at 5e4 Å is good to 4 mÅ, a sixtieth of a mesh edge, enough to
// pick a neighbouring triangle). Embree error codes become std::runtime_error here.
#pragma once

#include "face_graph.hpp"

#include <Eigen/Core>

#include <cstdint>

struct RTCSceneTy;

namespace surfalign::detail {

struct SurfaceHit {
  int32_t face = -1;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d bary = Eigen::Vector3d::Zero();  // of point on face
  double distance = 0.0;                           // from the query point
};

class EmbreeScene {
 public:
  // Keeps a reference to graph, which must outlive the scene.
  explicit EmbreeScene(const FaceGraph& graph);
  ~EmbreeScene();
  EmbreeScene(const EmbreeScene&) = delete;
  EmbreeScene& operator=(const EmbreeScene&) = delete;

  // Nearest intersection of the line origin + t * direction, t of either sign (the
  // projection along a normal or its opposite); false if neither ray hits.
  bool project_along(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                     SurfaceHit* hit) const;
  // Closest point of the mesh (always succeeds on a non-empty mesh).
  SurfaceHit closest_point(const Eigen::Vector3d& p) const;

 private:
  bool cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double* t,
            int32_t* face) const;
  SurfaceHit refine(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double t,
                    int32_t face) const;

  const FaceGraph& graph_;
  RTCSceneTy* scene_ = nullptr;
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();  // of the scene's float coordinates
  double float_error_ = 0.0;  // Å: bound on the rounding of a scene vertex
};

}  // namespace surfalign::detail
