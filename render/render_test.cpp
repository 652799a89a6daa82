// Pictures of voxelized boxes checked pixel by pixel against geometry worked
// out by hand (slabs): every pixel that must hit does, at the right depth,
// from axis-aligned, 45 degree and diagonal views; shadows and ambient
// occlusion where they must be and nowhere else; only the effects a scene
// lists are traced; scene files are checked key by key.
#include "render/image_file.h"
#include "render/render.h"

#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <filesystem>
#include <optional>

#include "core/error.h"
#include "core/morton.h"
#include "core/svo.h"
#include "core/voxel_set.h"
#include "core/reduce.h"
#include "render/shading.h"

namespace svodag {

namespace {

struct Solid {
  std::array<int64_t, 3> lo, hi;  // voxels [lo, hi)
};

Dag dagOf(int depth, const std::vector<Solid>& solids) {
  std::vector<uint64_t> keys;
  for (const Solid& s : solids)
    for (int64_t x = s.lo[0]; x < s.hi[0]; ++x)
      for (int64_t y = s.lo[1]; y < s.hi[1]; ++y)
        for (int64_t z = s.lo[2]; z < s.hi[2]; ++z)
          keys.push_back(mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)}));
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  return reduceToDag(buildSvo(voxelSetFromKeys(depth, keys)));
}

// Where the ray o + t d (t >= 0) is inside the box [lo, hi] grown by
// `grow` on every side: [t0, t1], or nothing.
std::optional<std::pair<double, double>> slabs(const Vec3& o, const Vec3& d,
                                               const std::array<int64_t, 3>& lo,
                                               const std::array<int64_t, 3>& hi, double grow) {
  double t0 = 0, t1 = INFINITY;
  for (size_t a = 0; a < 3; ++a) {
    const double l = double(lo[a]) - grow, h = double(hi[a]) + grow;
    if (d[a] == 0) {
      if (!(o[a] > l && o[a] < h)) return std::nullopt;
      continue;
    }
    double ta = (l - o[a]) / d[a], tb = (h - o[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta), t1 = std::min(t1, tb);
  }
  if (t0 > t1) return std::nullopt;
  return std::make_pair(t0, t1);
}

// `count` single voxels at places of a 128³ grid drawn from `seed` (the
// same every run).
void addScatteredVoxels(std::vector<Solid>& solids, uint64_t seed, int count) {
  for (int i = 0; i < count; ++i) {
    std::array<int64_t, 3> v;
    for (auto& c : v)
      seed = seed * 6364136223846793005ull + 1442695040888963407ull, c = int64_t(seed >> 57);
    solids.push_back({v, {v[0] + 1, v[1] + 1, v[2] + 1}});
  }
}

Scene lookAt(const Vec3& position, const Vec3& target, const Vec3& up, int size) {
  Scene scene;
  scene.camera.fit = false;
  scene.camera.position = position, scene.camera.target = target, scene.camera.up = up;
  scene.width = scene.height = size;
  return scene;
}

// Another tracer's rays one at a time (the default traceMany: each ray from
// the root), its bricks, and no colours of its own.
struct Forwarding : Tracer {
  const Tracer& inner;
  explicit Forwarding(const Tracer& t) : inner(t) {}
  int depth() const override { return inner.depth(); }
  RayHit trace(const std::array<double, 3>& o, const std::array<double, 3>& d, double tMax,
               double cone, double tMin) const override {
    return inner.trace(o, d, tMax, cone, tMin);
  }
  double beamStart(const std::array<double, 3>& o, const std::array<std::array<double, 3>, 4>& c,
                   int64_t cell) const override {
    return inner.beamStart(o, c, cell);
  }
  std::optional<std::array<uint64_t, 8>> bricksAt(
      const std::array<int64_t, 3>& corner) const override {
    return inner.bricksAt(corner);
  }
  uint64_t bytes() const override { return inner.bytes(); }
  const VoxelBox& bounds() const override { return inner.bounds(); }
  const VoxelBox& occupied() const override { return inner.occupied(); }
};

size_t pixelOf(const Image& image, int x, int y) {
  return size_t(y) * size_t(image.width) + size_t(x);
}

}  // namespace

TEST(Render, EveryPixelThatMustHitTheCubeDoesFromAxisAndDiagonalViews) {
  const Solid cube{{16, 16, 16}, {48, 48, 48}};
  const Dag dag = dagOf(6, {cube});
  const auto tracer = makeDagTracer(dag.view());
  const WorldTransform identity;
  const Box box = framingBox(*tracer);
  // Odd image sizes: the middle row and column are rays with exactly zero
  // components, parallel to the cube's faces.
  const std::vector<Scene> views = {
      lookAt({32, 32, 200}, {32, 32, 32}, {0, 1, 0}, 65),    // straight down -z
      lookAt({32, 200, 32}, {32, 32, 32}, {0, 0, 1}, 65),    // straight down -y
      lookAt({152, 32, 152}, {32, 32, 32}, {0, 1, 0}, 65),   // 45 degrees in xz
      lookAt({132, 132, 132}, {32, 32, 32}, {0, 1, 0}, 67),  // along the diagonal
      lookAt({-40, 10, 60}, {32, 32, 32}, {0, 1, 0}, 63),    // from below and behind
  };
  for (size_t v = 0; v < views.size(); ++v) {
    const Scene& scene = views[v];
    RenderStats stats;
    const Image image = render(*tracer, identity, scene, &stats);
    const CameraRays camera = cameraRays(scene, identity, box);
    uint64_t mustHit = 0, mustMiss = 0;
    for (int y = 0; y < scene.height; ++y)
      for (int x = 0; x < scene.width; ++x) {
        const Vec3 d = camera.direction(x, y);
        const size_t p = pixelOf(image, x, y);
        const auto inner = slabs(camera.eye, d, cube.lo, cube.hi, -1e-7);
        if (inner && inner->second - inner->first > 1e-7) {
          ++mustHit;
          ASSERT_EQ(image.alpha[p], 1) << "view " << v << " pixel " << x << "," << y;
          const auto exact = slabs(camera.eye, d, cube.lo, cube.hi, 0);
          EXPECT_NEAR(image.depth[p], exact->first, 1e-3)
              << "view " << v << " pixel " << x << "," << y;
          EXPECT_FALSE(std::isnan(image.rgb[p * 3]));
        } else if (!slabs(camera.eye, d, cube.lo, cube.hi, 1e-7)) {
          ++mustMiss;
          ASSERT_EQ(image.alpha[p], 0) << "view " << v << " pixel " << x << "," << y;
          EXPECT_TRUE(std::isinf(image.depth[p]));
        }
      }
    EXPECT_GT(mustHit, uint64_t(scene.width) * uint64_t(scene.height) / 10) << v;
    EXPECT_GT(mustMiss, 0u) << v;
    EXPECT_EQ(stats.shadowRays, 0u);
    EXPECT_EQ(stats.aoRays, 0u);
  }
}

TEST(Render, BeamsAndTheTracingLayoutChangeNoPixelFromAnyViewWithOrWithoutLod) {
  // Boxes of every size down to single voxels and one-voxel rods, some
  // touching only at edges and corners, and scattered voxels.
  std::vector<Solid> solids = {{{10, 10, 10}, {40, 30, 20}}, {{40, 30, 20}, {41, 31, 90}},
                               {{60, 5, 60}, {61, 100, 61}}, {{70, 70, 70}, {71, 71, 71}},
                               {{71, 71, 71}, {72, 72, 72}}, {{90, 20, 100}, {120, 50, 101}}};
  addScatteredVoxels(solids, 7, 300);
  const Dag dag = dagOf(7, solids);
  const auto tracer = makeDagTracer(dag.view());
  const auto copied = makeDagTracer(dag.view(), DagLayout::Tracing);
  const WorldTransform identity;
  std::vector<Scene> views = {lookAt({64, 64, 400}, {64, 64, 64}, {0, 1, 0}, 101),
                              lookAt({300, 250, 310}, {60, 50, 70}, {0, 1, 0}, 120),
                              lookAt({-90, 20, 40}, {64, 64, 64}, {0, 0, 1}, 97),
                              lookAt({64.5, 64.5, 64.5}, {0, 0, 0}, {0, 1, 0}, 64)};
  Scene fit;
  fit.width = 130, fit.height = 90;
  views.push_back(fit);
  for (size_t v = 0; v < views.size(); ++v)
    for (double lod : {0.0, 1.0, 3.0}) {
      Scene with = views[v], without = views[v];
      with.lodPixels = without.lodPixels = lod;
      without.beams = false;
      RenderStats beamed, plain;
      const Image a = render(*tracer, identity, with, &beamed),
                  b = render(*tracer, identity, without, &plain);
      const std::string what = "view " + std::to_string(v) + " lod " + std::to_string(lod);
      EXPECT_EQ(a.rgb, b.rgb) << what;
      EXPECT_EQ(a.depth, b.depth) << what;
      EXPECT_EQ(a.normal, b.normal) << what;
      EXPECT_EQ(a.alpha, b.alpha) << what;
      EXPECT_EQ(beamed.hits, plain.hits) << what;
      // The DAG copied for tracing: the same picture, in no more steps
      // (its slabs let rays pass by voxels they do not touch; not with LOD).
      RenderStats copiedStats;
      const Image c = render(*copied, identity, with, &copiedStats);
      EXPECT_EQ(c.rgb, a.rgb) << what;
      EXPECT_EQ(c.depth, a.depth) << what;
      EXPECT_EQ(c.normal, a.normal) << what;
      if (lod == 0)
        EXPECT_LE(copiedStats.steps, beamed.steps) << what;
      else
        EXPECT_EQ(copiedStats.steps, beamed.steps) << what;
      EXPECT_GT(beamed.hits, 0u) << what;
      EXPECT_GT(beamed.beams, 0u) << what;
      EXPECT_EQ(plain.beams, 0u) << what;
      EXPECT_LE(beamed.steps, plain.steps) << what;
      // View 3 starts inside the grid, amid the voxels; with a wide cone the
      // beams look at cubes too coarse to be empty.
      if (v != 3 && lod == 0) {
        EXPECT_GT(beamed.emptyBeams, 0u) << what;
      }
    }
}

// Pictures pinned to the bit: a change of how the renderer is built (its
// files, the walks in vector lanes) must not move a pixel or a step. The
// hashes are those of the renderer before it was split by concern; they
// hold on any processor (the vector lanes give the scalar bits) and change
// only with the arithmetic, the compiler's or the C library's.
namespace {
uint64_t fnv1a(uint64_t h, const void* data, size_t bytes) {
  for (size_t i = 0; i < bytes; ++i)
    h = (h ^ static_cast<const unsigned char*>(data)[i]) * 0x100000001b3ull;
  return h;
}
uint64_t pictureHash(const Image& image, const RenderStats& stats) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (const std::vector<float>* channel : {&image.rgb, &image.depth, &image.normal, &image.alpha})
    h = fnv1a(h, channel->data(), channel->size() * sizeof(float));
  for (uint64_t count : {stats.primaryRays, stats.shadowRays, stats.aoRays, stats.hits, stats.steps,
                         stats.beams, stats.emptyBeams})
    h = fnv1a(h, &count, sizeof(count));
  return h;
}
}  // namespace

TEST(Render, PicturesAndStepCountsKeepTheirBits) {
  std::vector<Solid> solids = {{{10, 10, 10}, {40, 30, 20}},
                               {{40, 30, 20}, {41, 31, 90}},
                               {{60, 5, 60}, {61, 100, 61}},
                               {{90, 20, 100}, {120, 50, 101}}};
  addScatteredVoxels(solids, 11, 200);
  const Dag dag = dagOf(7, solids);
  const auto inPlace = makeDagTracer(dag.view());
  const auto copied = makeDagTracer(dag.view(), DagLayout::Tracing);
  const WorldTransform transform{{1.5, -2, 0.25}, 0.5};
  Scene fit;
  fit.width = 83, fit.height = 61;
  fit.effects.shadowSun = Vec3{0.3, 1, 0.2};
  fit.effects.light = *fit.effects.shadowSun;
  fit.effects.ao = AmbientOcclusion{8, 6};
  Scene placed = lookAt({-20, 70, 90}, {30, 20, 30}, {0, 1, 0}, 57);
  placed.effects.shading = Shading::Normal;
  placed.effects.shadowSun = Vec3{-0.5, 0.8, 0.1};
  placed.lodPixels = 2;
  Scene depth = fit;
  depth.camera.azimuthDegrees = 200, depth.camera.elevationDegrees = -30;
  depth.effects = {};
  depth.effects.shading = Shading::Depth;
  depth.beams = false;
  Scene sampled = fit;
  sampled.samples = 4;
  const std::vector<std::pair<const char*, Scene>> scenes = {
      {"fit", fit}, {"placed", placed}, {"depth", depth}};
  auto hashesOf = [&](const std::vector<std::pair<const char*, Scene>>& scenes, Normals normals) {
    std::string hashes;
    for (auto [name, scene] : scenes)
      for (const Tracer* tracer : {inPlace.get(), copied.get()}) {
        scene.effects.normals = normals;
        RenderStats stats;
        const Image image = render(*tracer, transform, scene, &stats);
        char line[64];
        std::snprintf(line, sizeof line, "%s %s %016llx\n", name,
                      tracer == inPlace.get() ? "in-place" : "tracing",
                      static_cast<unsigned long long>(pictureHash(image, stats)));
        hashes += line;
      }
    return hashes;
  };
  // Smooth normals (the default) and four samples per pixel.
  EXPECT_EQ(hashesOf({{"fit", fit}, {"placed", placed}, {"depth", depth}, {"sampled", sampled}},
                     Normals::Smooth),
            "fit in-place df93469b82c3ed32\n"
            "fit tracing 3b7509f388d52157\n"
            "placed in-place 202f8c1e26719b15\n"  // a cone's cubes keep their face normals
            "placed tracing 95ba16070302dfd6\n"
            "depth in-place 89f3b28309d02208\n"  // the same grey, other normals in the image
            "depth tracing 4fcb1f597754e262\n"
            "sampled in-place 81db206d106257be\n"
            "sampled tracing 02cb8623aa9219cb\n");
  // Face normals at one sample give the pictures from before both.
  EXPECT_EQ(hashesOf(scenes, Normals::Face),
            "fit in-place bdf3714196668c39\n"
            "fit tracing 99f59b2de40f56e4\n"
            "placed in-place 202f8c1e26719b15\n"
            "placed tracing 95ba16070302dfd6\n"
            "depth in-place 646168b9d22e7496\n"
            "depth tracing 6d8c65d9b438ff70\n");
}

TEST(Render, BatchedShadowAndAoRaysGiveThePicturesOfRaysTracedOneAtATime) {
  // The renderer traces a beam's shadow rays and a pixel's AO rays as one
  // batch each (the tracing layout walks the larger ones in vector lanes);
  // a tracer that only knows trace() (the default traceMany, one ray at a
  // time from the root) must give the same pixels, to the bit.
  using OneAtATime = Forwarding;
  std::vector<Solid> solids = {
      {{0, 0, 0}, {128, 3, 128}}, {{30, 3, 30}, {60, 40, 50}}, {{80, 3, 70}, {84, 90, 74}}};
  addScatteredVoxels(solids, 11, 200);
  const Dag dag = dagOf(7, solids);
  const WorldTransform identity;
  Scene scene = lookAt({200, 150, 230}, {64, 20, 64}, {0, 1, 0}, 96);
  scene.effects.shadowSun = Vec3{0.4, 1, 0.3};
  scene.effects.light = *scene.effects.shadowSun;
  scene.effects.ao = AmbientOcclusion{12, 6};
  for (DagLayout layout : {DagLayout::InPlace, DagLayout::Tracing}) {
    const auto tracer = makeDagTracer(dag.view(), layout);
    const OneAtATime alone(*tracer);
    RenderStats batched, single;
    const Image a = render(*tracer, identity, scene, &batched),
                b = render(alone, identity, scene, &single);
    EXPECT_EQ(a.rgb, b.rgb);
    EXPECT_EQ(a.depth, b.depth);
    EXPECT_EQ(batched.shadowRays, single.shadowRays);
    EXPECT_EQ(batched.aoRays, single.aoRays);
    EXPECT_GT(batched.shadowRays, 1000u);
    EXPECT_LT(batched.steps, single.steps);  // the batches start in the node their rays share
    const size_t dark =
        size_t(std::count_if(a.rgb.begin(), a.rgb.end(), [](float c) { return c < 0.3f; }));
    EXPECT_GT(dark, 1000u);  // shadows and occlusion are in the picture
  }
}

TEST(Render, ABeamsDirectionsAreEachPixelsToTheBit) {
  // The lanes' arithmetic is the scalar one's template (camera.cpp):
  // beams at the image's edge (fewer than 8 or 4 pixels across), odd
  // sizes, wide and narrow fields of view, a tilted camera.
  const WorldTransform identity;
  for (const double fov : {30.0, 100.0, 170.0})
    for (const int width : {1, 3, 13, 64}) {
      Scene scene = lookAt({-20.5, 70.25, 130}, {32, 31, 30}, {0.2, 1, 0.1}, width);
      scene.height = width + 5;
      scene.camera.fovDegrees = fov;
      const CameraRays camera = cameraRays(scene, identity, Box{{0, 0, 0}, {64, 64, 64}});
      for (int y0 = 0; y0 < scene.height; y0 += 8)
        for (int x0 = 0; x0 < width; x0 += 8) {
          const int x1 = std::min(x0 + 8, width), y1 = std::min(y0 + 8, scene.height);
          std::array<Vec3, 64> beam;
          beam.fill({NAN, NAN, NAN});
          camera.directions(x0, y0, x1, y1, beam.data());
          size_t i = 0;
          for (int y = y0; y < y1; ++y)
            for (int x = x0; x < x1; ++x, ++i) {
              const Vec3 one = camera.direction(x, y);
              for (size_t a = 0; a < 3; ++a)
                ASSERT_EQ(std::bit_cast<uint64_t>(beam[i][a]), std::bit_cast<uint64_t>(one[a]))
                    << fov << " " << x << " " << y;
            }
          for (; i < beam.size(); ++i)
            EXPECT_TRUE(std::isnan(beam[i][0])) << "written past the beam";
        }
    }
}

TEST(Render, FarCamerasAndWideConesStillFinish) {
  // The beams' cells grow with the cone and the distance, up to the grid.
  const Dag dag = dagOf(6, {{{16, 16, 16}, {48, 48, 48}}});
  const auto tracer = makeDagTracer(dag.view());
  const WorldTransform identity;
  for (const double distance : {1e6, 1e22, 1e300}) {
    Scene scene = lookAt({distance, 0, 0}, {32, 32, 32}, {0, 1, 0}, 3);
    scene.height = 1;
    scene.camera.fovDegrees = 170;
    scene.lodPixels = 64;
    RenderStats stats;
    const Image image = render(*tracer, identity, scene, &stats);
    EXPECT_EQ(stats.primaryRays, 3u) << distance;
    for (const float d : image.depth) EXPECT_FALSE(std::isnan(d)) << distance;
  }
}

TEST(Render, ASinkThatThrowsStopsThePrimaryRaysOnEveryThread) {
  const Dag dag = dagOf(6, {{{16, 16, 16}, {48, 48, 48}}});
  const auto tracer = makeDagTracer(dag.view());
  const Scene scene = lookAt({32, 32, 200}, {32, 32, 32}, {0, 1, 0}, 64);
  const CameraRays camera = cameraRays(scene, WorldTransform{}, framingBox(*tracer));
  struct Throwing final : PixelSink {
    void beam(int, int x0, int y0, int x1, int y1, std::span<const Vec3>,
              std::span<const RayHit>) override {
      if (x0 <= 40 && 40 < x1 && y0 <= 40 && 40 < y1)
        throw Error(ErrorKind::Internal, "sink failed");
    }
  } sink;
  for (int threads : {1, 2, 4})
    EXPECT_THROW(tracePrimaryRays(*tracer, camera, {0, true, threads}, sink), Error) << threads;
}

TEST(Render, ShadowsFallWhereTheSunIsBlockedAndOnlyWhenAskedFor) {
  // A floor slab with a tower on it; the sun low in +x casts the tower's
  // shadow towards -x. Seen from above, every floor pixel is checked.
  const Solid floor{{0, 0, 0}, {64, 2, 64}}, tower{{24, 2, 24}, {40, 18, 40}};
  const Dag dag = dagOf(6, {floor, tower});
  const auto tracer = makeDagTracer(dag.view());
  const WorldTransform identity;
  const Box box = framingBox(*tracer);
  Scene scene = lookAt({32.3, 150, 32.7}, {32.3, 0, 32.7}, {0, 0, -1}, 97);
  const Vec3 sun{1, 1, 0};
  scene.effects.shadowSun = sun;
  scene.effects.light = sun;
  RenderStats stats;
  const Image image = render(*tracer, identity, scene, &stats);
  const CameraRays camera = cameraRays(scene, identity, box);
  const double s = 1 / std::sqrt(2.0);
  const Vec3 toSun{s, s, 0};
  uint64_t floorPixels = 0, shadowed = 0, facingSun = 0;
  const float lit = float(0.86 * (0.22 + 0.78 * s)), dark = float(0.86 * 0.22);
  for (int y = 0; y < scene.height; ++y)
    for (int x = 0; x < scene.width; ++x) {
      const size_t p = pixelOf(image, x, y);
      if (image.alpha[p] == 0) continue;
      const Vec3 n{image.normal[p * 3], image.normal[p * 3 + 1], image.normal[p * 3 + 2]};
      if (n[0] * toSun[0] + n[1] * toSun[1] + n[2] * toSun[2] > 0) ++facingSun;
      const Vec3 d = camera.direction(x, y);
      const double t = image.depth[p];
      const Vec3 at{camera.eye[0] + d[0] * t, camera.eye[1] + d[1] * t, camera.eye[2] + d[2] * t};
      if (std::abs(at[1] - 2) > 1e-4 || n[1] != 1) continue;  // the floor's top (depth is a float)
      ++floorPixels;
      const auto blocked = slabs(at, toSun, tower.lo, tower.hi, -1e-3);
      const bool mustBeDark = blocked && blocked->second - blocked->first > 1e-3;
      const bool mustBeLit = !slabs(at, toSun, tower.lo, tower.hi, 1e-3);
      if (mustBeDark) {
        ++shadowed;
        EXPECT_NEAR(image.rgb[p * 3], dark, 1e-6) << x << "," << y;
      }
      if (mustBeLit) {
        EXPECT_NEAR(image.rgb[p * 3], lit, 1e-6) << x << "," << y;
      }
    }
  EXPECT_GT(floorPixels, 2000u);
  EXPECT_GT(shadowed, 200u);
  // One shadow ray per hit that faces the sun; none otherwise.
  EXPECT_EQ(stats.shadowRays, facingSun);
  EXPECT_EQ(stats.aoRays, 0u);
}

TEST(Render, AmbientOcclusionDarkensCornersOnlyAndIsTheSameOnAnyThreadCount) {
  const Solid floor{{0, 0, 0}, {64, 2, 64}}, tower{{24, 2, 24}, {40, 18, 40}};
  const Dag dag = dagOf(6, {floor, tower});
  const auto tracer = makeDagTracer(dag.view());
  const WorldTransform identity;
  const Box box = framingBox(*tracer);
  Scene scene = lookAt({32.3, 150, 32.7}, {32.3, 0, 32.7}, {0, 0, -1}, 161);
  scene.effects.shading = Shading::Normal;  // green = the sky seen by a floor pixel
  scene.effects.ao = AmbientOcclusion{16, 4};
  scene.effects.normals =
      Normals::Face;  // the floor's pixels are those with normal +y, up to the tower
  scene.threads = 1;
  RenderStats stats;
  const Image image = render(*tracer, identity, scene, &stats);
  const CameraRays camera = cameraRays(scene, identity, box);
  uint64_t open = 0, corner = 0;
  double nearSky = 0;
  for (int y = 0; y < scene.height; ++y)
    for (int x = 0; x < scene.width; ++x) {
      const size_t p = pixelOf(image, x, y);
      if (image.alpha[p] == 0 || image.normal[p * 3 + 1] != 1) continue;
      const Vec3 d = camera.direction(x, y);
      const double t = image.depth[p];
      const double px = camera.eye[0] + d[0] * t, py = camera.eye[1] + d[1] * t,
                   pz = camera.eye[2] + d[2] * t;
      if (std::abs(py - 2) > 1e-4) continue;
      // Distance from the tower's footprint, in the floor plane.
      const double dx = std::max({24 - px, 0.0, px - 40}), dz = std::max({24 - pz, 0.0, pz - 40});
      const double away = std::sqrt(dx * dx + dz * dz);
      if (away > 4.001) {
        ++open;
        EXPECT_EQ(image.rgb[p * 3 + 1], 1.0f) << x << "," << y;
      }
      if (away < 2) {  // nearer than about 1 voxel is hidden by the tower from up here
        ++corner;
        nearSky += image.rgb[p * 3 + 1];
      }
    }
  // Beside a wall 16 voxels high, a good part of the hemisphere within 4
  // voxels is blocked (each pixel has only 16 samples: the mean says it).
  EXPECT_LT(nearSky / double(corner), 0.9);
  EXPECT_GT(open, 1000u);
  EXPECT_GT(corner, 20u);
  EXPECT_EQ(stats.aoRays, 16 * stats.hits);
  EXPECT_EQ(stats.shadowRays, 0u);
  scene.threads = 2;
  const Image again = render(*tracer, identity, scene);
  EXPECT_EQ(again.rgb, image.rgb);
}

TEST(Render, ScenesAreReadKeyByKey) {
  const Scene s = parseScene(R"({"dag": "bunny.svdag", "camera": "fit", "width": 320, "height": 200,
      "effects": {"shading": "depth", "shadows": {"sun": [0.3, 1, 0.2]}, "ao": {"samples": 16, "radius": 8}}})",
                             "scene.json", "/data/scenes");
  EXPECT_EQ(s.dag, "/data/scenes/bunny.svdag");
  EXPECT_EQ(s.width, 320);
  EXPECT_EQ(s.height, 200);
  EXPECT_TRUE(s.camera.fit);
  EXPECT_EQ(s.effects.shading, Shading::Depth);
  ASSERT_TRUE(s.effects.shadowSun);
  EXPECT_EQ((*s.effects.shadowSun)[2], 0.2);
  ASSERT_TRUE(s.effects.ao);
  EXPECT_EQ(s.effects.ao->samples, 16);
  const Scene plain = parseScene(R"({"dag": "/abs/x.svdag"})", "scene.json", "/data");
  EXPECT_EQ(plain.dag, "/abs/x.svdag");
  EXPECT_FALSE(plain.effects.shadowSun);
  EXPECT_FALSE(plain.effects.ao);
  const Scene look = parseScene(
      R"({"dag": "x.svdag", "camera": {"position": [1, 2, 3], "target": [0, 0, 0], "fov": 45}})",
      "s.json", "");
  EXPECT_FALSE(look.camera.fit);
  EXPECT_EQ(look.camera.fovDegrees, 45);

  auto error = [](const std::string& json) {
    try {
      parseScene(json, "scene.json", "");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(error(R"({"dag": "a.svdag", "effects": {"glow": 1}})"),
            "scene.json: effects.glow: unknown key");
  EXPECT_EQ(error(R"({"dag": "a.svdag", "effects": {"ao": {"samples": 0}}})"),
            "scene.json: effects.ao.samples: must be in 1 .. 4096");
  EXPECT_EQ(error(R"({"dag": "a.svdag", "effects": {"shading": "phong"}})"),
            "scene.json: effects.shading: expected \"lambert\", \"normal\" or \"depth\"");
  EXPECT_EQ(error(R"({"dag": "a.svdag", "width": 0})"), "scene.json: width: must be in 1 .. 16384");
  EXPECT_EQ(error(R"({"dag": "a.svdag", "effects": {"shadows": {"sun": [0, 0, 0]}}})"),
            "scene.json: effects.shadows.sun: must not be zero");
  EXPECT_EQ(error(R"({"dag": "a.svdag", "camera": {"position": [0, 5, 0], "target": [0, 0, 0]}})"),
            "scene.json: camera.up: is parallel to the view direction");
  EXPECT_EQ(error(R"({"width": 10})"), "scene.json: dag: expected the path of a .svdag file");
  EXPECT_EQ(
      error(
          R"({"dag": "a.svdag", "camera": {"position": [1, 1, 1], "target": [0, 0, 0], "up": [0, 1, "x"]}})"),
      "scene.json: camera.up[2]: expected a number");
  EXPECT_NE(error(R"({"dag": "a.svdag",)").find("scene.json: not JSON: byte"), std::string::npos);
  // Normals, colours and samples per pixel.
  EXPECT_EQ(plain.effects.normals, Normals::Smooth);
  EXPECT_TRUE(plain.effects.colours);
  EXPECT_EQ(plain.samples, 1);
  const Scene chosen = parseScene(
      R"({"dag": "a.svdag", "samples": 16, "effects": {"normals": "face", "colours": false}})",
      "s.json", "");
  EXPECT_EQ(chosen.effects.normals, Normals::Face);
  EXPECT_FALSE(chosen.effects.colours);
  EXPECT_EQ(chosen.samples, 16);
  EXPECT_EQ(error(R"({"dag": "a.svdag", "samples": 3})"),
            "scene.json: samples: must be a square: 1, 4, 9, 16, 25, 36, 49 or 64");
  EXPECT_EQ(error(R"({"dag": "a.svdag", "samples": 81})"),
            "scene.json: samples: must be in 1 .. 64");
  EXPECT_EQ(error(R"({"dag": "a.svdag", "effects": {"normals": "vertex"}})"),
            "scene.json: effects.normals: expected \"smooth\" or \"face\"");
  EXPECT_EQ(error(R"({"dag": "a.svdag", "effects": {"colours": 1}})"),
            "scene.json: effects.colours: expected true or false");
}

TEST(Render, AFitCameraFramesOneBrickAlikeAtEveryDepth) {
  // One full 4^3 brick off the grid's centre: the fit camera frames the
  // voxels, not cubes of 1/128 of the grid (which left it a few pixels at
  // depth 12 and none from depth 16 on).
  std::vector<uint64_t> hits;
  for (const int depth : {8, 12, 16, 20}) {
    const int64_t quarter = int64_t{1} << (depth - 2);
    const Solid brick{{quarter + 4, 2 * quarter + 8, 12}, {quarter + 8, 2 * quarter + 12, 16}};
    const Dag dag = dagOf(depth, {brick});
    const auto tracer = makeDagTracer(dag.view());
    EXPECT_EQ(tracer->occupied().lo, brick.lo) << depth;
    EXPECT_EQ(tracer->occupied().hi, brick.hi) << depth;
    Scene scene;
    scene.width = scene.height = 64;
    RenderStats stats;
    const Image image = render(*tracer, WorldTransform{}, scene, &stats);
    EXPECT_EQ(uint64_t(std::count(image.alpha.begin(), image.alpha.end(), 1.0f)), stats.hits)
        << depth;
    hits.push_back(stats.hits);
  }
  // The brick fills about a third of the picture at every depth; the views
  // differ only in rounding (the same geometry, moved).
  for (size_t i = 0; i < hits.size(); ++i) {
    EXPECT_GT(hits[i], 64u * 64u / 4) << "depth " << 8 + 4 * i;
    EXPECT_NEAR(double(hits[i]), double(hits[0]), 0.01 * double(hits[0])) << "depth " << 8 + 4 * i;
  }
}

TEST(Render, ExrColourIsPremultipliedByCoverage) {
  // OpenEXR's colour is premultiplied: where A = 0 it must be 0, or
  // compositing the picture over a plate adds the background to it.
  const Dag dag = dagOf(5, {{{8, 8, 8}, {24, 24, 24}}});
  const auto tracer = makeDagTracer(dag.view());
  Scene scene;
  scene.width = scene.height = 32;
  const Image image = render(*tracer, WorldTransform{}, scene);
  const auto dir =
      std::filesystem::temp_directory_path() / ("svodag-exr-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "a.exr").string();
  writeImage(image, path);
  auto in = OIIO::ImageInput::open(path);
  ASSERT_TRUE(in) << OIIO::geterror();
  const OIIO::ImageSpec& spec = in->spec();
  ASSERT_EQ(spec.nchannels, 8);
  EXPECT_EQ(spec.alpha_channel, 3);
  std::vector<float> channels(size_t(spec.width) * size_t(spec.height) * 8);
  ASSERT_TRUE(in->read_image(0, 0, 0, 8, OIIO::TypeDesc::FLOAT, channels.data())) << in->geterror();
  in->close();
  std::filesystem::remove_all(dir);
  size_t covered = 0, empty = 0;
  for (size_t p = 0; p < size_t(image.width) * size_t(image.height); ++p) {
    const float* c = &channels[p * 8];
    ASSERT_EQ(c[3], image.alpha[p]) << p;
    for (int k = 0; k < 3; ++k)
      ASSERT_EQ(c[k], image.rgb[p * 3 + k] * image.alpha[p]) << "pixel " << p << " channel " << k;
    (image.alpha[p] == 1 ? covered : empty) += 1;
    if (image.alpha[p] == 0) {
      EXPECT_GT(image.rgb[p * 3], 0.0f) << "the PNG's background is kept in the Image";
    }
  }
  EXPECT_GT(covered, 0u);
  EXPECT_GT(empty, 0u);
  // With four samples, edge pixels are partly covered: the EXR over the
  // background is the PNG's picture.
  scene.samples = 4;
  const Image sampled = render(*tracer, WorldTransform{}, scene);
  std::filesystem::create_directories(dir);
  writeImage(sampled, path);
  in = OIIO::ImageInput::open(path);
  ASSERT_TRUE(in) << OIIO::geterror();
  ASSERT_TRUE(in->read_image(0, 0, 0, 8, OIIO::TypeDesc::FLOAT, channels.data())) << in->geterror();
  in->close();
  std::filesystem::remove_all(dir);
  size_t partly = 0;
  for (size_t p = 0; p < size_t(sampled.width) * size_t(sampled.height); ++p) {
    const float* c = &channels[p * 8];
    ASSERT_EQ(c[3], sampled.alpha[p]) << p;
    partly += c[3] > 0 && c[3] < 1;
    for (size_t k = 0; k < 3; ++k) {
      ASSERT_NEAR(c[k] + (1 - c[3]) * kBackground[k], sampled.rgb[p * 3 + k], 1e-6)
          << "pixel " << p;
      ASSERT_LE(c[k], c[3] + 1e-6f)
          << "pixel " << p;  // premultiplied: no brighter than its coverage
    }
  }
  EXPECT_GT(partly, 0u);
}

TEST(Render, ImagesAreWrittenAtomicallyAsPngAndExr) {
  const Dag dag = dagOf(5, {{{8, 8, 8}, {24, 24, 24}}});
  const auto tracer = makeDagTracer(dag.view());
  Scene scene;
  scene.width = scene.height = 32;
  const Image image = render(*tracer, WorldTransform{}, scene);
  const auto dir =
      std::filesystem::temp_directory_path() / ("svodag-render-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  for (const char* name : {"a.png", "a.exr"}) {
    writeImage(image, (dir / name).string());
    EXPECT_GT(std::filesystem::file_size(dir / name), 100u) << name;
  }
  EXPECT_THROW(writeImage(image, (dir / "a.unknown-format").string()), Error);
  EXPECT_THROW(writeImage(image, (dir / "missing" / "a.png").string()), Error);
  // Nothing but the two pictures: no temporary left behind.
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir),
                          std::filesystem::directory_iterator()),
            2);
  std::filesystem::remove_all(dir);
}

}  // namespace svodag

namespace svodag {

namespace {

// The voxels of a ball: those whose centre lies within `radius` of `centre`.
std::vector<Solid> ballOf(const Vec3& centre, double radius) {
  std::vector<Solid> solids;
  for (int64_t x = 0; x < 128; ++x)
    for (int64_t y = 0; y < 128; ++y)
      for (int64_t z = 0; z < 128; ++z) {
        const Vec3 c = {x + 0.5, y + 0.5, z + 0.5};
        if (length(sub(c, centre)) <= radius) solids.push_back({{x, y, z}, {x + 1, y + 1, z + 1}});
      }
  return solids;
}

double degreesBetween(const Vec3& a, const Vec3& b) {
  return std::acos(std::clamp(dot(normalize(a), normalize(b)), -1.0, 1.0)) * 180 / M_PI;
}

}  // namespace

TEST(Render, SmoothNormalsAreTheAxisOnFlatFacesAndNearABallsOwn) {
  // A box: on every face, two voxels or more from its edges, the normal is
  // the face's axis to the bit.
  const Solid box{{16, 16, 16}, {48, 40, 44}};
  const Dag boxDag = dagOf(6, {box});
  const auto boxTracer = makeDagTracer(boxDag.view());
  int faces = 0;
  for (size_t a = 0; a < 3; ++a)
    for (const int side : {-1, 1}) {
      const size_t t1 = (a + 1) % 3, t2 = (a + 2) % 3;
      for (int64_t u = box.lo[t1] + 2; u < box.hi[t1] - 2; ++u)
        for (int64_t w = box.lo[t2] + 2; w < box.hi[t2] - 2; ++w) {
          std::array<int64_t, 3> v;
          v[a] = side < 0 ? box.lo[a] : box.hi[a] - 1, v[t1] = u, v[t2] = w;
          Vec3 axis{0, 0, 0};
          axis[a] = side;
          const auto n = occupancyNormal(*boxTracer, v, axis);
          ASSERT_TRUE(n);
          ASSERT_EQ(*n, axis) << "axis " << a << " side " << side << " at " << u << "," << w;
          ++faces;
        }
    }
  EXPECT_GT(faces, 2000);
  // A lone voxel has no gradient: the face normal stands in.
  const Dag lone = dagOf(6, {{{20, 20, 20}, {21, 21, 21}}});
  EXPECT_FALSE(occupancyNormal(*makeDagTracer(lone.view()), {20, 20, 20}, {0, 1, 0}));
  // A wall one voxel thin: the normal is its axis, on the side asked for.
  const Dag wall = dagOf(6, {{{8, 8, 30}, {56, 56, 31}}});
  EXPECT_EQ(occupancyNormal(*makeDagTracer(wall.view()), {30, 30, 30}, {0.1, 0, -1}),
            (Vec3{0, 0, -1}));
  EXPECT_EQ(occupancyNormal(*makeDagTracer(wall.view()), {30, 30, 30}, {0, 0, 1}), (Vec3{0, 0, 1}));

  // A ball of radius 25 off the grid's centres: every voxel on its surface
  // (with an empty face neighbour) against the normal of the sphere at the
  // voxel's centre.
  const Vec3 centre = {64.3, 63.83, 64.41};
  const Dag ball = dagOf(7, ballOf(centre, 25));
  const auto tracer = makeDagTracer(ball.view(), DagLayout::Tracing);
  auto inside = [&](int64_t x, int64_t y, int64_t z) {
    return length(sub(Vec3{x + 0.5, y + 0.5, z + 0.5}, centre)) <= 25;
  };
  double worst = 0, sum = 0;
  int surface = 0;
  for (int64_t x = 30; x < 100; ++x)
    for (int64_t y = 30; y < 100; ++y)
      for (int64_t z = 30; z < 100; ++z) {
        if (!inside(x, y, z) ||
            (inside(x + 1, y, z) && inside(x - 1, y, z) && inside(x, y + 1, z) &&
             inside(x, y - 1, z) && inside(x, y, z + 1) && inside(x, y, z - 1)))
          continue;
        // The face a ray would enter through: towards an empty neighbour.
        Vec3 outward{0, 0, 0};
        for (size_t a = 0; a < 3 && outward == Vec3{0, 0, 0}; ++a)
          for (const int side : {-1, 1}) {
            std::array<int64_t, 3> u = {x, y, z};
            u[a] += side;
            if (!inside(u[0], u[1], u[2])) {
              outward[a] = side;
              break;
            }
          }
        const auto n = occupancyNormal(*tracer, {x, y, z}, outward);
        ASSERT_TRUE(n) << x << "," << y << "," << z;
        const double off = degreesBetween(*n, sub(Vec3{x + 0.5, y + 0.5, z + 0.5}, centre));
        worst = std::max(worst, off), sum += off, ++surface;
      }
  EXPECT_GT(surface, 5000);
  EXPECT_LT(worst, 13.0);         // the bound stated in docs/rendering.md
  EXPECT_LT(sum / surface, 3.5);  // degrees, on average
}

TEST(Render, TheNormalChannelFollowsTheNormalsKey) {
  // A ball seen from the side: with smooth normals the pixels' normals are
  // near the sphere's where the ray hits, with face normals they are axes.
  const Vec3 centre = {64.3, 63.83, 64.41};
  const Dag ball = dagOf(7, ballOf(centre, 25));
  const auto tracer = makeDagTracer(ball.view());
  const WorldTransform identity;
  Scene scene = lookAt({150, 90, 170}, {64, 64, 64}, {0, 1, 0}, 96);
  const CameraRays camera = cameraRays(scene, identity, framingBox(*tracer));
  for (const Normals normals : {Normals::Smooth, Normals::Face}) {
    scene.effects.normals = normals;
    const Image image = render(*tracer, identity, scene);
    int hits = 0, axes = 0;
    double sum = 0, worst = 0;
    int far = 0;
    for (int y = 0; y < scene.height; ++y)
      for (int x = 0; x < scene.width; ++x) {
        const size_t p = pixelOf(image, x, y);
        if (image.alpha[p] == 0) continue;
        const Vec3 n = {image.normal[p * 3], image.normal[p * 3 + 1], image.normal[p * 3 + 2]};
        const Vec3 at = add(camera.eye, scale(camera.direction(x, y), image.depth[p]));
        const double off = degreesBetween(n, sub(at, centre));
        sum += off, worst = std::max(worst, off), ++hits;
        far += off > 20;
        axes += std::abs(n[0]) + std::abs(n[1]) + std::abs(n[2]) == 1;
      }
    ASSERT_GT(hits, 2000);
    if (normals == Normals::Smooth) {
      // Pixels do not fall back to a face normal where a step of the
      // staircase is entered from the side; a voxel past the silhouette,
      // hit from behind the sphere's horizon, may be turned either way.
      EXPECT_LE(far, hits / 1000);
      EXPECT_LT(sum / hits, 7.0);  // the hit point's normal, not the voxel centre's
      EXPECT_LT(axes, hits / 10);  // where the ball is flat around its poles
    } else {
      EXPECT_EQ(axes, hits);
      EXPECT_GT(sum / hits, 15.0);
    }
  }
}

TEST(Render, BrickBlocksGiveTheTracersBricksAndReadABlockOnceForItsNeighbours) {
  // Forwarding, counting the calls of bricksAt.
  struct Counting : Forwarding {
    using Forwarding::Forwarding;
    mutable uint64_t calls = 0;
    std::optional<std::array<uint64_t, 8>> bricksAt(
        const std::array<int64_t, 3>& corner) const override {
      ++calls;
      return inner.bricksAt(corner);
    }
  };
  const Vec3 centre = {64.3, 63.83, 64.41};
  const Dag ball = dagOf(7, ballOf(centre, 25));
  const auto tracer = makeDagTracer(ball.view());
  // Every block of the grid and past its edges, each right after the one 16
  // voxels before it on x, y or z (the same place of the 64), and again.
  Counting counting(*tracer);
  BrickBlocks blocks;
  uint64_t asked = 0;
  int differ = 0;
  for (int64_t z = -8; z < 136; z += 4)
    for (int64_t y = -8; y < 136; y += 4)
      for (int64_t x = -8; x < 136; x += 4)
        for (const std::array<int64_t, 3>& before :
             {std::array<int64_t, 3>{x - 16, y, z}, {x, y - 16, z}, {x, y, z - 16}}) {
          const std::array<int64_t, 3> corner = {x, y, z};
          ASSERT_EQ(blocks.at(counting, before), tracer->bricksAt(before));
          const uint64_t calls = counting.calls;
          ASSERT_EQ(blocks.at(counting, corner), tracer->bricksAt(corner))
              << x << "," << y << "," << z;
          EXPECT_EQ(counting.calls, calls + 1);  // the place held the block before
          ASSERT_EQ(blocks.at(counting, corner), tracer->bricksAt(corner));
          EXPECT_EQ(counting.calls, calls + 1);  // held now
          differ += tracer->bricksAt(before) != tracer->bricksAt(corner);
          asked += 3;
        }
  EXPECT_GT(differ, 1000);  // so a place read without its corner gives wrong bricks
  EXPECT_EQ(asked, 3u * 3 * 36 * 36 * 36);

  // A render with smooth normals reads a block once for the neighbouring
  // hits that share it, and shades as occupancyNormal from the tracer's
  // own bricks.
  const WorldTransform identity;
  Scene scene = lookAt({150, 90, 170}, {64, 64, 64}, {0, 1, 0}, 96);
  scene.threads = 1;
  scene.effects.normals = Normals::Smooth;
  const Counting rendering(*tracer);
  RenderStats stats;
  const Image image = render(rendering, identity, scene, &stats);
  const CameraRays camera = cameraRays(scene, identity, framingBox(rendering));
  int hits = 0, smooth = 0;
  for (int y = 0; y < scene.height; ++y)
    for (int x = 0; x < scene.width; ++x) {
      const size_t p = pixelOf(image, x, y);
      if (image.alpha[p] == 0) continue;
      ++hits;
      const RayHit h = tracer->trace(camera.eye, camera.direction(x, y));
      ASSERT_TRUE(h.hit);
      if (h.normalSign == 0) continue;
      Vec3 face{0, 0, 0};
      face[size_t(h.axis)] = double(h.normalSign);
      const std::optional<Vec3> n =
          occupancyNormal(*tracer, h.voxel, sub(face, camera.direction(x, y)));
      const Vec3 shaded = {image.normal[p * 3], image.normal[p * 3 + 1], image.normal[p * 3 + 2]};
      const Vec3 expected = n ? *n : face;
      for (size_t a = 0; a < 3; ++a) ASSERT_EQ(shaded[a], float(expected[a])) << x << "," << y;
      ++smooth;
    }
  ASSERT_GT(hits, 2000);
  EXPECT_GT(smooth, hits * 9 / 10);
  EXPECT_LT(rendering.calls, uint64_t(smooth) / 3);
}

TEST(Render, SamplesPerPixelSmoothEdgesAndGiveTheSameBytesOnAnyThreadCount) {
  std::vector<Solid> solids = {{{10, 10, 10}, {40, 30, 20}}, {{60, 5, 60}, {61, 100, 61}}};
  addScatteredVoxels(solids, 5, 300);
  const Dag dag = dagOf(7, solids);
  const auto tracer = makeDagTracer(dag.view(), DagLayout::Tracing);
  const WorldTransform identity;
  Scene scene;
  scene.width = 91, scene.height = 67;
  scene.samples = 4;
  scene.effects.shadowSun = Vec3{0.3, 1, 0.2};
  scene.effects.light = *scene.effects.shadowSun;
  scene.effects.ao = AmbientOcclusion{4, 6};
  scene.threads = 1;
  RenderStats stats;
  const Image one = render(*tracer, identity, scene, &stats);
  EXPECT_EQ(stats.primaryRays, 4u * 91 * 67);
  for (const int threads : {2, 3, 7}) {
    scene.threads = threads;
    const Image many = render(*tracer, identity, scene);
    EXPECT_EQ(many.rgb, one.rgb) << threads;
    EXPECT_EQ(many.alpha, one.alpha) << threads;
    EXPECT_EQ(many.depth, one.depth) << threads;
    EXPECT_EQ(many.normal, one.normal) << threads;
  }
  // Edge pixels are partly covered, in quarters.
  size_t partly = 0;
  for (const float a : one.alpha) {
    EXPECT_TRUE(a == 0 || a == 0.25f || a == 0.5f || a == 0.75f || a == 1) << a;
    partly += a > 0 && a < 1;
  }
  EXPECT_GT(partly, 100u);
  // The samples: one per cell of the n x n and per row and column of n^2.
  for (const int samples : {1, 4, 9, 16, 64}) {
    const int n = int(std::lround(std::sqrt(samples)));
    std::vector<int> columns(size_t(samples), 0), rows(size_t(samples), 0),
        cells(size_t(samples), 0);
    for (int i = 0; i < samples; ++i) {
      const auto [x, y] = samplePoint(i, samples);
      ASSERT_TRUE(x > 0 && x < 1 && y > 0 && y < 1);
      ++columns[size_t(x * samples)], ++rows[size_t(y * samples)],
          ++cells[size_t(int(y * n) * n + int(x * n))];
    }
    EXPECT_EQ(columns, std::vector<int>(size_t(samples), 1));
    EXPECT_EQ(rows, std::vector<int>(size_t(samples), 1));
    EXPECT_EQ(cells, std::vector<int>(size_t(samples), 1));
  }
  EXPECT_EQ(samplePoint(0, 1), std::make_pair(0.5, 0.5));
  scene.samples = 3;
  EXPECT_THROW(render(*tracer, identity, scene), Error);
}

TEST(Render, LambertTakesTheTracersColoursUnlessTheSceneTurnsThemOff) {
  // A tracer with colours: red voxels below x = 32, blue from there.
  struct Coloured final : Forwarding {
    using Forwarding::Forwarding;
    std::optional<std::array<float, 3>> colourAt(const RayHit& hit) const override {
      return hit.voxel[0] < 32 ? std::array<float, 3>{1, 0, 0} : std::array<float, 3>{0, 0, 1};
    }
  };
  const Dag dag = dagOf(6, {{{8, 8, 8}, {56, 40, 40}}});
  const auto plain = makeDagTracer(dag.view());
  const Coloured coloured(*plain);
  const WorldTransform identity;
  Scene scene = lookAt({32, 60, 100}, {32, 24, 24}, {0, 1, 0}, 64);
  const Image withColours = render(coloured, identity, scene);
  scene.effects.colours = false;
  const Image turnedOff = render(coloured, identity, scene);
  const Image none = render(*plain, identity, scene);
  EXPECT_EQ(turnedOff.rgb, none.rgb);
  const CameraRays camera = cameraRays(scene, identity, framingBox(*plain));
  int red = 0, blue = 0;
  for (int y = 0; y < scene.height; ++y)
    for (int x = 0; x < scene.width; ++x) {
      const size_t p = pixelOf(withColours, x, y);
      if (withColours.alpha[p] == 0) continue;
      const float* c = &withColours.rgb[p * 3];
      const float* d = &none.rgb[p * 3];
      EXPECT_EQ(c[1], 0.0f);
      const Vec3 at = add(camera.eye, scale(camera.direction(x, y), withColours.depth[p]));
      if (at[0] < 31.9) {  // red, as bright as the default's red channel over its albedo
        EXPECT_EQ(c[2], 0.0f);
        EXPECT_NEAR(c[0], d[0] / 0.86f, 1e-6) << x << "," << y;
        ++red;
      } else if (at[0] > 32.1) {
        EXPECT_EQ(c[0], 0.0f);
        EXPECT_NEAR(c[2], d[2] / 0.70f, 1e-6) << x << "," << y;
        ++blue;
      }
    }
  EXPECT_GT(red, 300);
  EXPECT_GT(blue, 300);
}

}  // namespace svodag
