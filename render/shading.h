#pragma once
// The colour of each pixel from its primary hit, tracing the shadow and AO
// rays the scene calls for, into the image. A beam's shadow rays are traced
// as one batch (they leave points near each other, in one direction: the
// tracer walks them in vector lanes), and so are each pixel's AO rays (they
// leave one point, and start in the node beside it, found once for all of
// them).
#include <cstdint>
#include <span>
#include <vector>

#include "core/vector.h"
#include "core/world.h"
#include "render/camera.h"
#include "render/image.h"
#include "render/primary_rays.h"
#include "render/scene.h"
#include "render/trace.h"

namespace svodag {

class Shader final : public PixelSink {
 public:
  struct alignas(64) Counts {  // one cache line per worker
    uint64_t steps = 0, shadowRays = 0, aoRays = 0;
  };
  Shader(const Tracer& tracer, const WorldTransform& transform, const Scene& scene,
         const CameraRays& camera, const Box& box, int threads, Image& image);

  void beam(int worker, int x0, int y0, int x1, int y1, std::span<const Vec3> directions,
            std::span<const RayHit> hits) override;

  // What each worker traced beyond the primary rays.
  const std::vector<Counts>& counts() const { return counts_; }

 private:
  // Per worker, reused from beam to beam.
  struct alignas(64) Scratch {
    std::vector<Vec3> normal, from, shadowFrom, aoDirections;
    std::vector<double> sunVisible;
    std::vector<size_t> shadowPixel;
    std::vector<RayHit> shadowHits, aoHits;
  };

  void shade(Counts& mine, Scratch& work, int x, int y, const RayHit& h, const Vec3& n,
             const Vec3& from, double sunVisible);

  const Tracer& tracer_;
  const WorldTransform& transform_;
  const Effects& fx_;
  const CameraRays& camera_;
  int width_;
  Image& image_;
  Vec3 light_;
  double nearT_ = 0, farT_ = 1;  // depth shading spans these distances from the eye
  std::vector<Counts> counts_;
  std::vector<Scratch> scratch_;
};

}  // namespace svodag
