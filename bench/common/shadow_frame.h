#pragma once
// A frame of shadow rays only, for timing them on their own: the batches
// render() traces from its primary hits (a beam's shadow rays, towards the
// sun), recorded once, then traced again by any tracer of the same voxels.
// Its time is that of the shadow rays alone, not the difference of two
// frames; its steps per ray tell a change of the walk from the load of a
// shared machine. (No instruction count: this machine's processor exposes
// no hardware counters, and callgrind cannot run code linked with CGAL.)
#include <time.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/error.h"
#include "render/camera.h"
#include "render/render.h"
#include "render/trace.h"

namespace svodag::bench {

// The process's processor time: on a shared, loaded machine it counts the
// frame's own work, where the wall clock also counts the other processes'.
inline double cpuSeconds() {
  timespec t{};
  ::clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

// One batch as Shader::beam traces it: many origins, the sun's direction.
struct ShadowBatch {
  std::vector<std::array<double, 3>> origins;
  std::array<double, 3> direction{};
};

// Passes everything to `inner`, keeping a copy of each batch of rays that
// does not leave the eye: with shadows and no AO those are the shadow rays.
class ShadowRecorder final : public Tracer {
 public:
  ShadowRecorder(const Tracer& inner, const Vec3& eye) : inner_(inner), eye_(eye) {}
  int depth() const override { return inner_.depth(); }
  RayHit trace(const std::array<double, 3>& origin, const std::array<double, 3>& direction,
               double tMax, double coneSlope, double tMin) const override {
    return inner_.trace(origin, direction, tMax, coneSlope, tMin);
  }
  void traceMany(const RayBatch& rays, double tMax, double coneSlope, double tMin,
                 std::span<RayHit> hits) const override {
    if (rays.size() > 0 && rays.origin(0) != eye_) {
      ShadowBatch batch;
      for (size_t i = 0; i < rays.size(); ++i) batch.origins.push_back(rays.origin(i));
      batch.direction = rays.direction(0);
      batches_.push_back(std::move(batch));
    }
    inner_.traceMany(rays, tMax, coneSlope, tMin, hits);
  }
  void traceManyRanked(const RayBatch& rays, double tMax, double coneSlope, double tMin,
                       std::span<RayHit> hits) const override {
    inner_.traceManyRanked(rays, tMax, coneSlope, tMin, hits);  // primary rays: not recorded
  }
  double beamStart(const std::array<double, 3>& origin,
                   const std::array<std::array<double, 3>, 4>& corners,
                   int64_t cellSize) const override {
    return inner_.beamStart(origin, corners, cellSize);
  }
  std::optional<std::array<uint64_t, 8>> bricksAt(
      const std::array<int64_t, 3>& corner) const override {
    return inner_.bricksAt(corner);
  }
  std::optional<std::array<float, 3>> colourAt(const RayHit& hit) const override {
    return inner_.colourAt(hit);
  }
  uint64_t bytes() const override { return inner_.bytes(); }
  const VoxelBox& bounds() const override { return inner_.bounds(); }
  const VoxelBox& occupied() const override { return inner_.occupied(); }
  std::vector<ShadowBatch> take() { return std::move(batches_); }

 private:
  const Tracer& inner_;
  Vec3 eye_;
  mutable std::vector<ShadowBatch> batches_;
};

// The shadow rays of `scene` (shadows on, AO off) rendered on one thread,
// so that the batches come in the renderer's order.
inline std::vector<ShadowBatch> recordShadowRays(const Tracer& tracer,
                                                 const WorldTransform& transform, Scene scene) {
  scene.threads = 1;
  const CameraRays camera = cameraRays(scene, transform, framingBox(tracer));
  ShadowRecorder recorder(tracer, camera.eye);
  RenderStats stats;
  render(recorder, transform, scene, &stats);
  std::vector<ShadowBatch> batches = recorder.take();
  uint64_t rays = 0;
  for (const ShadowBatch& b : batches) rays += b.origins.size();
  if (rays != stats.shadowRays)  // something else than shadow rays was recorded, or not all
    throw Error(ErrorKind::Internal, "recorded " + std::to_string(rays) + " of " +
                                         std::to_string(stats.shadowRays) + " shadow rays");
  return batches;
}

struct ShadowFrame {
  double seconds = 0;  // processor time
  uint64_t rays = 0, hits = 0, steps = 0;
  std::vector<uint8_t> hit;  // per ray, in order: whether it hit
};

// The batches traced by `tracer` as the shader traces them (no limit, no
// cone, from t = 0), timed as a whole.
inline ShadowFrame traceShadowFrame(const Tracer& tracer, const std::vector<ShadowBatch>& batches) {
  ShadowFrame frame;
  std::vector<RayHit> hits;
  size_t most = 0, total = 0;
  for (const ShadowBatch& b : batches)
    most = std::max(most, b.origins.size()), total += b.origins.size();
  hits.resize(most);
  frame.hit.reserve(total);
  const double start = cpuSeconds();
  for (size_t k = 0; k < batches.size(); ++k) {
    const ShadowBatch& b = batches[k];
    tracer.traceMany(RayBatch(b.origins, std::span(&b.direction, 1)), kNoLimit, 0, 0,
                     std::span(hits.data(), b.origins.size()));
    for (size_t i = 0; i < b.origins.size(); ++i) {
      frame.steps += hits[i].steps;
      frame.hit.push_back(uint8_t(hits[i].hit));
    }
  }
  frame.seconds = cpuSeconds() - start;
  frame.rays = frame.hit.size();
  for (const uint8_t h : frame.hit) frame.hits += h;
  return frame;
}

}  // namespace svodag::bench
