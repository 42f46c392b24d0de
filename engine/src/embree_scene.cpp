#include "embree_scene.hpp"

#include "float_origin.hpp"

#include <embree3/rtcore.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace surfalign::detail {

namespace {

thread_local std::string embree_message;

void on_embree_error(void*, RTCError, const char* message) {
  embree_message = message ? message : "";
}

const char* error_name(RTCError code) {
  switch (code) {
    case RTC_ERROR_NONE: return "no error";
    case RTC_ERROR_INVALID_ARGUMENT: return "invalid argument";
    case RTC_ERROR_INVALID_OPERATION: return "invalid operation";
    case RTC_ERROR_OUT_OF_MEMORY: return "out of memory";
    case RTC_ERROR_UNSUPPORTED_CPU: return "unsupported CPU";
    case RTC_ERROR_CANCELLED: return "cancelled";
    default: return "unknown error";
  }
}

void check(RTCDevice device, const char* what) {
  const RTCError code = rtcGetDeviceError(device);
  if (code == RTC_ERROR_NONE) return;
  std::string msg = std::string("Embree failed to ") + what + ": " + error_name(code);
  if (!embree_message.empty()) msg += " (" + embree_message + ")";
  embree_message.clear();
  throw std::runtime_error(msg);
}

// One device per process: creating one costs milliseconds and a device may serve scenes
// on any number of threads. threads=1 keeps scene builds on the calling thread (the
// engine parallelises over molecules, not inside one). It is never released, so that
// it does not race other static destructors at exit.
RTCDevice device() {
  static RTCDevice dev = [] {
    RTCDevice d = rtcNewDevice("threads=1");
    if (!d) {
      const RTCError code = rtcGetDeviceError(nullptr);
      throw std::runtime_error(std::string("Embree could not create a device: ") +
                               error_name(code));
    }
    rtcSetDeviceErrorFunction(d, on_embree_error, nullptr);
    return d;
  }();
  return dev;
}

// Bound on the rounding of a float within `extent` (per axis) of the scene's origin, as
// a distance: half an ulp on each axis, with room to spare.
double float_rounding(const Eigen::Vector3d& extent) {
  return 2.0 * std::numeric_limits<float>::epsilon() * extent.maxCoeff();
}

struct ClosestQuery {
  const FaceGraph* graph;
  Eigen::Vector3d p;
  double slack;  // Å the float search sphere must exceed the best distance by
  SurfaceHit best;
};

bool closest_point_callback(RTCPointQueryFunctionArguments* args) {
  auto* q = static_cast<ClosestQuery*>(args->userPtr);
  const int32_t f = static_cast<int32_t>(args->primID);
  const int32_t* c = q->graph->corners(f);
  Eigen::Vector3d bary;
  const Eigen::Vector3d x = closest_point_on_triangle(q->p, q->graph->vertex[c[0]],
                                                      q->graph->vertex[c[1]],
                                                      q->graph->vertex[c[2]], &bary);
  const double d = (x - q->p).norm();
  if (q->best.face >= 0 && !(d < q->best.distance)) return false;
  q->best = {f, x, bary, d};
  // Shrink the search sphere, with a margin for the float query point and vertices.
  args->query->radius = static_cast<float>(d * (1.0 + 1e-6) + q->slack);
  return true;
}

}  // namespace

EmbreeScene::EmbreeScene(const FaceGraph& graph) : graph_(graph) {
  RTCDevice dev = device();
  scene_ = rtcNewScene(dev);
  check(dev, "create a scene");
  // ROBUST: no cracks between neighbouring triangles for rays through shared edges.
  rtcSetSceneFlags(scene_, RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(scene_, RTC_BUILD_QUALITY_LOW);
  RTCGeometry geom = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
  check(dev, "create the triangle geometry");
  // The scene serves a few thousand rays: a LOW-quality BVH builds several times faster
  // and so few rays do not notice the looser boxes. The geometry has its own setting.
  rtcSetGeometryBuildQuality(geom, RTC_BUILD_QUALITY_LOW);
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), graph.n_vertices));
  auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), graph.n_faces));
  if (!v || !idx) {
    rtcReleaseGeometry(geom);
    check(dev, "allocate the mesh buffers");
    throw std::runtime_error("Embree failed to allocate the mesh buffers");
  }
  if (graph.n_vertices > 0) {
    Eigen::Vector3d lo = graph.vertex[0], hi = graph.vertex[0];
    for (const Eigen::Vector3d& x : graph.vertex) lo = lo.cwiseMin(x), hi = hi.cwiseMax(x);
    origin_ = float_origin(0.5 * (lo + hi));
    float_error_ = float_rounding((lo - origin_).cwiseAbs().cwiseMax((hi - origin_).cwiseAbs()));
  }
  for (int i = 0; i < graph.n_vertices; ++i)
    for (int k = 0; k < 3; ++k)
      v[3 * i + k] = static_cast<float>(graph.vertex[i][k] - origin_[k]);
  for (size_t i = 0; i < graph.face_vertex.size(); ++i)
    idx[i] = static_cast<unsigned>(graph.face_vertex[i]);
  rtcCommitGeometry(geom);
  rtcAttachGeometry(scene_, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(scene_);
  try {
    check(dev, "build the ray-casting scene");
  } catch (...) {
    rtcReleaseScene(scene_);
    throw;
  }
}

EmbreeScene::~EmbreeScene() {
  if (scene_) rtcReleaseScene(scene_);
}

bool EmbreeScene::cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double* t,
                       int32_t* face) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh;
  rh.ray.org_x = static_cast<float>(origin[0] - origin_[0]);
  rh.ray.org_y = static_cast<float>(origin[1] - origin_[1]);
  rh.ray.org_z = static_cast<float>(origin[2] - origin_[2]);
  rh.ray.dir_x = static_cast<float>(direction[0]);
  rh.ray.dir_y = static_cast<float>(direction[1]);
  rh.ray.dir_z = static_cast<float>(direction[2]);
  rh.ray.tnear = 0.0f;
  rh.ray.tfar = std::numeric_limits<float>::infinity();
  rh.ray.time = 0.0f;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene_, &context, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return false;
  *t = rh.ray.tfar;
  *face = static_cast<int32_t>(rh.hit.primID);
  return true;
}

SurfaceHit EmbreeScene::refine(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                               double t, int32_t face) const {
  // Intersect the line with the face's plane in double precision, then keep the point
  // on the triangle (a float hit may lie a hair outside it).
  const int32_t* c = graph_.corners(face);
  const Eigen::Vector3d &a = graph_.vertex[c[0]], &b = graph_.vertex[c[1]],
                        &d = graph_.vertex[c[2]];
  const Eigen::Vector3d n = (b - a).cross(d - a);
  const double denom = n.dot(direction);
  Eigen::Vector3d x = origin + t * direction;
  if (std::abs(denom) > 1e-12 * n.norm() * direction.norm())
    x = origin + (n.dot(a - origin) / denom) * direction;
  SurfaceHit hit;
  hit.face = face;
  hit.point = closest_point_on_triangle(x, a, b, d, &hit.bary);
  hit.distance = (hit.point - origin).norm();
  return hit;
}

bool EmbreeScene::project_along(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                                SurfaceHit* hit) const {
  const double len = direction.norm();
  if (!(len > 0.0) || !std::isfinite(len)) return false;
  const Eigen::Vector3d dir = direction / len;
  // Start each ray a little behind the origin so that a surface through the origin
  // itself (a one-triangle patch) is found rather than skipped.
  constexpr double back = 1e-4;  // Å
  double t_plus = 0.0, t_minus = 0.0;
  int32_t f_plus = -1, f_minus = -1;
  const bool plus = cast(origin - back * dir, dir, &t_plus, &f_plus);
  const bool minus = cast(origin + back * dir, -dir, &t_minus, &f_minus);
  if (!plus && !minus) return false;
  if (plus && (!minus || std::abs(t_plus - back) <= std::abs(t_minus - back)))
    *hit = refine(origin - back * dir, dir, t_plus, f_plus);
  else
    *hit = refine(origin + back * dir, -dir, t_minus, f_minus);
  hit->distance = (hit->point - origin).norm();
  return true;
}

SurfaceHit EmbreeScene::closest_point(const Eigen::Vector3d& p) const {
  // The search sphere is a float one around the rounded query point: its margin covers
  // that rounding and the vertices', plus the margin the scene always had.
  const double slack = float_error_ + float_rounding((p - origin_).cwiseAbs()) + 1e-6;
  ClosestQuery q{&graph_, p, slack, {}};
  RTCPointQuery query;
  query.x = static_cast<float>(p[0] - origin_[0]);
  query.y = static_cast<float>(p[1] - origin_[1]);
  query.z = static_cast<float>(p[2] - origin_[2]);
  query.time = 0.0f;
  query.radius = std::numeric_limits<float>::infinity();
  RTCPointQueryContext context;
  rtcInitPointQueryContext(&context);
  rtcPointQuery(scene_, &query, &context, closest_point_callback, &q);
  if (q.best.face < 0) {
    // Cannot happen on a committed non-empty scene; scan rather than fail.
    for (int f = 0; f < graph_.n_faces; ++f) {
      const int32_t* c = graph_.corners(f);
      Eigen::Vector3d bary;
      const Eigen::Vector3d x =
          closest_point_on_triangle(p, graph_.vertex[c[0]], graph_.vertex[c[1]],
                                    graph_.vertex[c[2]], &bary);
      const double d = (x - p).norm();
      if (q.best.face < 0 || d < q.best.distance) q.best = {f, x, bary, d};
    }
  }
  return q.best;
}

}  // namespace surfalign::detail
