// Rays through a voxelized cube: every ray that must hit does, at the right
// voxel, face and distance, including rays along axes, along voxel faces
// and edges, from inside the grid and at 45 degrees; and pictures.
#include "render/trace.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "core/voxel_set.h"
#include "pipeline/reduce.h"
#include "core/svo.h"
#include "render/render.h"

namespace svodag {

namespace {

// A solid cube of voxels [lo, hi) in a grid of 2^depth.
Dag cubeDag(int depth, int64_t lo, int64_t hi) {
  std::vector<uint64_t> keys;
  for (int64_t x = lo; x < hi; ++x)
    for (int64_t y = lo; y < hi; ++y)
      for (int64_t z = lo; z < hi; ++z) keys.push_back(mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)}));
  return reduceToDag(buildSvo(voxelSetFromKeys(depth, keys)));
}

}  // namespace

TEST(Trace, AxisAlignedRaysHitTheCubeFaceEverywhere) {
  const Dag dag = cubeDag(6, 16, 48);
  const DagView view = dag.view();
  // Along -z from above, through every voxel centre, voxel face and voxel
  // edge over the cube's top face (x, y in [16, 48), steps of 1/2; a ray on
  // a plane x = k belongs to the cells [k, k+1), so x = 48 is outside).
  for (int i = 32; i < 96; ++i)
    for (int j = 32; j < 96; ++j) {
      const double x = i / 2.0, y = j / 2.0;
      const RayHit h = traceRay(view, {x, y, 100.0}, {0, 0, -1});
      ASSERT_TRUE(h.hit) << x << "," << y;
      EXPECT_EQ(h.voxel[2], 47);
      EXPECT_EQ(h.axis, 2);
      EXPECT_EQ(h.normalSign, 1);
      EXPECT_DOUBLE_EQ(h.t, 100.0 - 48.0);
      EXPECT_FALSE(std::isnan(h.t));
    }
  // Just outside the cube: a miss. Along +x from the far side.
  EXPECT_FALSE(traceRay(view, {15.999, 30, 100}, {0, 0, -1}).hit);
  EXPECT_FALSE(traceRay(view, {30, 48.001, 100}, {0, 0, -1}).hit);
  EXPECT_FALSE(traceRay(view, {30, 48, 100}, {0, 0, -1}).hit);
  EXPECT_TRUE(traceRay(view, {30, 16, 100}, {0, 0, -1}).hit);
  const RayHit side = traceRay(view, {-5, 20.5, 47.5}, {1, 0, 0});
  ASSERT_TRUE(side.hit);
  EXPECT_EQ(side.voxel[0], 16);
  EXPECT_EQ(side.normalSign, -1);
}

TEST(Trace, DiagonalRaysAndRaysFromInside) {
  const Dag dag = cubeDag(7, 40, 88);
  const DagView view = dag.view();
  // 45 degrees in the xz plane and through the cube's corner diagonal.
  for (int k = 0; k < 200; ++k) {
    const double s = 40 + 48.0 * k / 200;
    // Meets the top face z = 88 at x = s + 12: inside it for s < 76, past
    // its edge after.
    const RayHit a = traceRay(view, {s - 100, 60, 200}, {1, 0, -1});
    ASSERT_EQ(a.hit, s < 76) << s;
    if (a.hit) EXPECT_EQ(a.voxel[2], 87);
    const RayHit b = traceRay(view, {s - 128, s - 128, s - 128}, {1, 1, 1});
    ASSERT_TRUE(b.hit) << s;
    EXPECT_EQ(b.voxel, (std::array<int64_t, 3>{40, 40, 40}));
  }
  // From inside a set voxel: hit at once, no face.
  const RayHit inside = traceRay(view, {50.5, 50.5, 50.5}, {0.3, -0.2, 1});
  EXPECT_TRUE(inside.hit);
  EXPECT_EQ(inside.t, 0);
  EXPECT_EQ(inside.normalSign, 0);
  // Away from the cube from inside the grid, and along a grid edge: misses.
  EXPECT_FALSE(traceRay(view, {10, 10, 10}, {-1, 0, 0}).hit);
  EXPECT_FALSE(traceRay(view, {0, 0, -5}, {0, 0, 1}).hit);
  EXPECT_FALSE(traceRay(view, {-1, -1, -1}, {-1, 0, 0}).hit);
}

TEST(Trace, DeepGridsAndAFramedPicture) {
  // Depth 20: a single 4^3 brick deep in a 2^20 grid, found by every ray
  // aimed at its face.
  std::vector<uint64_t> keys;
  const int64_t base = 777216;
  for (int x = 0; x < 4; ++x)
    for (int y = 0; y < 4; ++y)
      for (int z = 0; z < 4; ++z) keys.push_back(mortonEncode({uint32_t(base + x), uint32_t(base + y), uint32_t(base + z)}));
  const Dag deep = reduceToDag(buildSvo(voxelSetFromKeys(20, keys)));
  for (int i = 0; i <= 8; ++i) {
    const RayHit h = traceRay(deep.view(), {double(base) + i / 2.0, double(base) + 2, -10}, {0, 0, 1});
    ASSERT_EQ(h.hit, i < 8) << i;  // x = base + 4 is the brick's far face: outside
    if (!h.hit) continue;
    EXPECT_EQ(h.voxel[2], base);
  }
  // A picture of a cube: the centre pixel hits, the corners do not, and
  // only primary rays were traced.
  const Dag cube = cubeDag(6, 16, 48);
  RenderOptions o;
  o.width = o.height = 64;
  RenderStats stats;
  const Image image = renderDag(cube.view(), o, &stats);
  EXPECT_EQ(stats.primaryRays, 64u * 64u);
  EXPECT_GT(stats.hits, 64u * 64u / 8);
  EXPECT_LT(stats.hits, 64u * 64u);
  const auto pixel = [&](int x, int y) { return image.rgb[(size_t(y) * 64 + size_t(x)) * 3]; };
  EXPECT_NE(pixel(32, 32), 28);
  EXPECT_EQ(pixel(0, 0), 28);
  const std::string png = (std::filesystem::temp_directory_path() / ("svodag-trace-" + std::to_string(::getpid()) + ".png")).string();
  writeImage(image, png);
  EXPECT_GT(std::filesystem::file_size(png), 100u);
  std::filesystem::remove(png);
}

}  // namespace svodag
