#pragma once
// The colour of each pixel from its primary hit, tracing the shadow and AO
// rays the scene calls for, into the image: shaded with a smooth normal
// (Normals::Smooth: a plane fit to the 5x5x5 voxels around the hit voxel,
// read from the tracer's bricks) or the face normal, and the
// voxel's colour where the tracer has one. A beam's shadow rays are traced
// as one batch (they leave points near each other, in one direction: the
// tracer walks them in vector lanes), and so are each pixel's AO rays (they
// leave one point, and start in the node beside it, found once for all of
// them).
#include <cstdint>
#include <optional>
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

// The normal at voxel `v` from the set voxels of the 5x5x5 around it
// (Tracer::bricksAt): the direction their Gaussian-weighted (sigma 1.5
// voxels) positions spread least in, a plane fit that holds for solids and
// for shells one voxel thin alike, on the side of `towards` (the renderer
// gives the face normal plus the direction back to the eye). The moments are sums of integers, so a
// flat axis-aligned face gives its axis exactly. Nothing where the tracer has no bricks or the
// voxels around lie near no plane (a lone voxel, a rod, an edge).
std::optional<Vec3> occupancyNormal(const Tracer& tracer, const std::array<int64_t, 3>& v,
                                    const Vec3& towards);

// The 8x8x8 blocks of bricks (Tracer::bricksAt) last read, by corner: the
// hits of a beam are neighbours, and most of them read a block a hit
// before read (a corner is a multiple of 4 on each axis, so four voxels in
// a row share it). Each of its 64 places holds one block, the last read of
// those whose corners share the low two bits of x / 4, y / 4 and z / 4;
// the bricks are the tracer's, as bricksAt gives them.
class BrickBlocks {
 public:
  using Bricks = std::optional<std::array<uint64_t, 8>>;
  const Bricks& at(const Tracer& tracer, const std::array<int64_t, 3>& corner);

 private:
  struct Block {
    bool read = false;
    std::array<int64_t, 3> corner{};
    Bricks bricks;
  };
  std::array<Block, 64> blocks_{};
};

// occupancyNormal, its bricks from `blocks`.
std::optional<Vec3> occupancyNormal(const Tracer& tracer, BrickBlocks& blocks,
                                    const std::array<int64_t, 3>& v, const Vec3& towards);

class Shader final : public PixelSink {
 public:
  struct alignas(64) Counts {  // one cache line per worker
    uint64_t steps = 0, shadowRays = 0, aoRays = 0;
  };
  Shader(const Tracer& tracer, const WorldTransform& transform, const Scene& scene,
         const CameraRays& camera, const Box& box, int threads, Image& image);

  void beam(int worker, int x0, int y0, int x1, int y1, std::span<const Vec3> directions,
            std::span<const RayHit> hits) override;

  // Which of the scene's samples per pixel the next beams are (0 first):
  // each adds its share to the pixels (render() averages them at the end).
  void setSample(int sample) { sample_ = sample; }

  // What each worker traced beyond the primary rays.
  const std::vector<Counts>& counts() const { return counts_; }

 private:
  // Per worker, reused from beam to beam.
  struct alignas(64) Scratch {
    std::vector<Vec3> normal, face, from, shadowFrom, aoDirections;  // normal: the one shaded with
    std::vector<double> sunVisible;
    std::vector<size_t> shadowPixel;
    std::vector<RayHit> shadowHits, aoHits;
    BrickBlocks blocks;  // for smooth normals, kept from beam to beam
  };

  void shade(Counts& mine, Scratch& work, int x, int y, const RayHit& h, const Vec3& n,
             const Vec3& face, const Vec3& from, double sunVisible);

  const Tracer& tracer_;
  const WorldTransform& transform_;
  const Effects& fx_;
  const CameraRays& camera_;
  int width_;
  int sample_ = 0;
  Image& image_;
  Vec3 light_;
  double nearT_ = 0, farT_ = 1;  // depth shading spans these distances from the eye
  std::vector<Counts> counts_;
  std::vector<Scratch> scratch_;
};

}  // namespace svodag
