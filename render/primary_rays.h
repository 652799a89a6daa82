#pragma once
// The primary rays, as render() traces them: in tiles and beams
// (Scene::beams), on `threads` threads, each beam's rays and hits handed to
// the sink on the thread that traced them (`worker` in [0, threads)). The
// benchmark traces the peers' way with this: rays and hits, no shading.
#include <cstdint>
#include <span>

#include "core/vector.h"
#include "render/camera.h"
#include "render/trace.h"

namespace svodag {

struct PrimaryRays {
  double lodPixels = 0;
  bool beams = true;
  int threads = 0;  // 0: one per core
  // Each hit's cell rank, for colourAt (Tracer::traceManyRanked): where
  // the hits are shaded with colours.
  bool ranks = false;
};
class PixelSink {
 public:
  virtual ~PixelSink() = default;
  // The pixels [x0, x1) x [y0, y1), row by row: their rays' directions and
  // hits. A beam at a time, so that a sink can trace the rays its pixels
  // call for together (their origins are near each other).
  virtual void beam(int worker, int x0, int y0, int x1, int y1, std::span<const Vec3> directions,
                    std::span<const RayHit> hits) = 0;
};
struct PrimaryStats {
  uint64_t rays = 0, hits = 0, steps = 0, beams = 0, emptyBeams = 0;
};
void tracePrimaryRays(const Tracer& tracer, const CameraRays& camera, const PrimaryRays& options,
                      PixelSink& sink, PrimaryStats* stats = nullptr);

}  // namespace svodag
