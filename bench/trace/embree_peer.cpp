// Embree 3 on the original triangles: the reference a user would pick to
// trace the mesh itself. One BVH at the default build quality, one
// rtcIntersect1 (or rtcOccluded1) per ray, rows dealt to threads like the
// renderer deals them, so the timings compare like with like.
#include <embree3/rtcore.h>
#include <pmmintrin.h>
#include <xmmintrin.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "bench/trace/peers.h"
#include "core/error.h"

namespace svodag::bench {

namespace {

const char* embreeErrorName(RTCError e) {
  switch (e) {
    case RTC_ERROR_NONE:
      return "no error";
    case RTC_ERROR_UNKNOWN:
      return "unknown error";
    case RTC_ERROR_INVALID_ARGUMENT:
      return "invalid argument";
    case RTC_ERROR_INVALID_OPERATION:
      return "invalid operation";
    case RTC_ERROR_OUT_OF_MEMORY:
      return "out of memory";
    case RTC_ERROR_UNSUPPORTED_CPU:
      return "unsupported CPU";
    case RTC_ERROR_CANCELLED:
      return "cancelled";
  }
  return "unrecognized error";
}

void checkDevice(RTCDevice device, const char* what) {
  const RTCError e = rtcGetDeviceError(device);
  if (e != RTC_ERROR_NONE)
    throw Error(ErrorKind::Io, std::string("Embree: ") + what + ": " + embreeErrorName(e));
}

// Embree asks every thread that traces to flush denormals to zero (its
// documented performance setting); the renderer's threads are plain, so
// this only gives Embree its best case.
void setEmbreeFloatMode() {
  _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
  _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
}

// One camera ray, as Embree wants it: world space, the whole line ahead.
RTCRayHit primaryRay(const CameraRays& camera, const WorldTransform& transform, int x, int y) {
  const Vec3 dir = camera.direction(x, y);
  RTCRayHit r;
  r.ray.org_x = float(transform.origin[0] + camera.eye[0] * transform.voxelSize);
  r.ray.org_y = float(transform.origin[1] + camera.eye[1] * transform.voxelSize);
  r.ray.org_z = float(transform.origin[2] + camera.eye[2] * transform.voxelSize);
  r.ray.dir_x = float(dir[0]), r.ray.dir_y = float(dir[1]), r.ray.dir_z = float(dir[2]);
  r.ray.tnear = 0;
  r.ray.tfar = std::numeric_limits<float>::infinity();
  r.ray.time = 0;
  r.ray.mask = ~0u;
  r.ray.id = 0;
  r.ray.flags = 0;
  r.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  r.hit.primID = RTC_INVALID_GEOMETRY_ID;
  r.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  return r;
}

}  // namespace

struct EmbreePeer::State {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  double buildSeconds = 0;
};

EmbreePeer::EmbreePeer(const TriangleMesh& mesh) : state_(std::make_unique<State>()) {
  for (const auto& t : mesh.triangles)
    for (uint32_t v : t)
      if (v >= mesh.vertices.size())
        throw Error(ErrorKind::Usage, "Embree peer: a triangle names vertex " + std::to_string(v) +
                                          " of " + std::to_string(mesh.vertices.size()));
  State& s = *state_;
  s.device = rtcNewDevice(nullptr);
  if (!s.device)
    throw Error(ErrorKind::Io, std::string("Embree: cannot create a device: ") +
                                   embreeErrorName(rtcGetDeviceError(nullptr)));

  // The build is everything from the float copy of the mesh to the
  // committed BVH: what a user of Embree pays before the first ray.
  const auto start = std::chrono::steady_clock::now();
  s.scene = rtcNewScene(s.device);
  rtcSetSceneFlags(s.scene, RTC_SCENE_FLAG_NONE);
  rtcSetSceneBuildQuality(s.scene, RTC_BUILD_QUALITY_MEDIUM);  // Embree's default
  if (!mesh.triangles.empty()) {
    RTCGeometry geometry = rtcNewGeometry(s.device, RTC_GEOMETRY_TYPE_TRIANGLE);
    // Embree allocates these itself, with the padding it reads past the end.
    auto* vertices = static_cast<float*>(
        rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                3 * sizeof(float), mesh.vertices.size()));
    auto* indices = static_cast<uint32_t*>(
        rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                3 * sizeof(uint32_t), mesh.triangles.size()));
    if (!vertices || !indices) {
      rtcReleaseGeometry(geometry);
      checkDevice(s.device, "cannot allocate the mesh buffers");
      throw Error(ErrorKind::Io, "Embree: cannot allocate the mesh buffers");
    }
    for (size_t i = 0; i < mesh.vertices.size(); ++i)
      for (size_t c = 0; c < 3; ++c) vertices[3 * i + c] = float(mesh.vertices[i][c]);
    for (size_t i = 0; i < mesh.triangles.size(); ++i)
      for (size_t c = 0; c < 3; ++c) indices[3 * i + c] = mesh.triangles[i][c];
    rtcCommitGeometry(geometry);
    rtcAttachGeometry(s.scene, geometry);
    rtcReleaseGeometry(geometry);  // the scene holds it now
  }
  rtcCommitScene(s.scene);
  s.buildSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  checkDevice(s.device, "building the scene");
}

EmbreePeer::~EmbreePeer() {
  if (state_->scene) rtcReleaseScene(state_->scene);
  if (state_->device) rtcReleaseDevice(state_->device);
}

PeerResult EmbreePeer::tracePrimary(const CameraRays& camera, const WorldTransform& transform,
                                    int threads) const {
  const RTCScene scene = state_->scene;
  std::atomic<int> nextRow{0};
  std::atomic<uint64_t> hits{0};
  auto work = [&] {
    setEmbreeFloatMode();
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    uint64_t myHits = 0;
    for (int y; (y = nextRow.fetch_add(1)) < camera.height;) {
      for (int x = 0; x < camera.width; ++x) {
        RTCRayHit r = primaryRay(camera, transform, x, y);
        rtcIntersect1(scene, &context, &r);
        myHits += r.hit.geomID != RTC_INVALID_GEOMETRY_ID;
      }
    }
    hits += myHits;
  };
  PeerResult result;
  result.seconds = runTimed(threadCount(threads), work);
  result.rays = uint64_t(camera.width) * uint64_t(camera.height);
  result.hits = hits;
  result.buildSeconds = state_->buildSeconds;
  checkDevice(state_->device, "tracing primary rays");
  return result;
}

PeerResult EmbreePeer::traceShadow(const CameraRays& camera, const WorldTransform& transform,
                                   const Vec3& sun, int threads) const {
  const double sunLength = std::sqrt(sun[0] * sun[0] + sun[1] * sun[1] + sun[2] * sun[2]);
  if (!(sunLength > 0) || !std::isfinite(sunLength))
    throw Error(ErrorKind::Usage, "Embree peer: the sun direction must be finite and not zero");
  const Vec3 toSun = {sun[0] / sunLength, sun[1] / sunLength, sun[2] / sunLength};
  const RTCScene scene = state_->scene;
  const int nThreads = threadCount(threads);

  // Untimed: the primary hits, each as the start of its shadow ray. Like
  // the renderer, only a face that looks at the sun casts one (a face
  // turned away is in its own shadow, no ray needed).
  struct Start {
    float org[3];
    bool cast = false;
  };
  std::vector<Start> starts(size_t(camera.width) * size_t(camera.height));
  {
    std::atomic<int> nextRow{0};
    auto work = [&] {
      setEmbreeFloatMode();
      RTCIntersectContext context;
      rtcInitIntersectContext(&context);
      for (int y; (y = nextRow.fetch_add(1)) < camera.height;) {
        for (int x = 0; x < camera.width; ++x) {
          RTCRayHit r = primaryRay(camera, transform, x, y);
          rtcIntersect1(scene, &context, &r);
          if (r.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;
          // The geometric normal turned towards the camera: the side seen.
          Vec3 n = {r.hit.Ng_x, r.hit.Ng_y, r.hit.Ng_z};
          const double nLength = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
          if (!(nLength > 0)) continue;  // a degenerate triangle: no side to light
          const double facing = n[0] * r.ray.dir_x + n[1] * r.ray.dir_y + n[2] * r.ray.dir_z;
          const double flip = (facing > 0 ? -1.0 : 1.0) / nLength;
          for (double& c : n) c *= flip;
          if (n[0] * toSun[0] + n[1] * toSun[1] + n[2] * toSun[2] <= 0) continue;
          // Off the surface by a little more than float rounding at this
          // distance from the world origin (and at least 1e-4 voxel, the
          // renderer's offset), so the ray does not hit its own triangle.
          const double p[3] = {double(r.ray.org_x) + double(r.ray.tfar) * r.ray.dir_x,
                               double(r.ray.org_y) + double(r.ray.tfar) * r.ray.dir_y,
                               double(r.ray.org_z) + double(r.ray.tfar) * r.ray.dir_z};
          const double magnitude = std::max({std::abs(p[0]), std::abs(p[1]), std::abs(p[2])});
          const double offset = std::max(1e-4 * transform.voxelSize, 1e-6 * magnitude);
          Start& s = starts[size_t(y) * size_t(camera.width) + size_t(x)];
          for (int c = 0; c < 3; ++c) s.org[c] = float(p[c] + offset * n[size_t(c)]);
          s.cast = true;
        }
      }
    };
    runTimed(nThreads, work);
  }

  std::atomic<int> nextRow{0};
  std::atomic<uint64_t> rays{0}, occluded{0};
  auto work = [&] {
    setEmbreeFloatMode();
    RTCIntersectContext context;
    rtcInitIntersectContext(&context);
    uint64_t myRays = 0, myOccluded = 0;
    for (int y; (y = nextRow.fetch_add(1)) < camera.height;) {
      const Start* row = &starts[size_t(y) * size_t(camera.width)];
      for (int x = 0; x < camera.width; ++x) {
        if (!row[x].cast) continue;
        RTCRay r;
        r.org_x = row[x].org[0], r.org_y = row[x].org[1], r.org_z = row[x].org[2];
        r.dir_x = float(toSun[0]), r.dir_y = float(toSun[1]), r.dir_z = float(toSun[2]);
        r.tnear = 0;
        r.tfar = std::numeric_limits<float>::infinity();
        r.time = 0;
        r.mask = ~0u;
        r.id = 0;
        r.flags = 0;
        rtcOccluded1(scene, &context, &r);
        ++myRays;
        // rtcOccluded1 marks a blocked ray by setting tfar to -inf.
        myOccluded += r.tfar < 0;
      }
    }
    rays += myRays, occluded += myOccluded;
  };
  PeerResult result;
  result.seconds = runTimed(nThreads, work);
  result.rays = rays;
  result.hits = occluded;
  result.buildSeconds = state_->buildSeconds;
  checkDevice(state_->device, "tracing shadow rays");
  return result;
}

}  // namespace svodag::bench
