#pragma once
// Pictures of a DAG (or of any Tracer): a scene names the camera, the image
// and the effects it calls for, and only those are traced: a scene without
// shadows casts no shadow ray, one without ambient occlusion no AO ray; the
// counts in RenderStats say what was traced. Images go out through
// writeImage (render/image_file.h, OpenImageIO): PNG (or any 8-bit format)
// for people, EXR with depth, normal and coverage channels for tools.
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/dag.h"
#include "core/vector.h"
#include "core/world.h"
#include "render/trace.h"

namespace svodag {

enum class Shading { Lambert, Normal, Depth };

struct Camera {
  bool fit = true;  // frame the occupied voxels from azimuth/elevation
  double azimuthDegrees = 35;    // around the vertical (y) axis, from +z
  double elevationDegrees = 20;  // above the horizontal plane
  Vec3 position{}, target{}, up{0, 1, 0};  // world units, when not fit
  double fovDegrees = 30;  // vertical
};

struct AmbientOcclusion {
  int samples = 16;
  double radiusVoxels = 8;
};

struct Effects {
  Shading shading = Shading::Lambert;
  Vec3 light{0.3, 1.0, 0.5};            // direction towards the light, for Lambert
  std::optional<Vec3> shadowSun;        // hard shadows towards this direction (also the light)
  std::optional<AmbientOcclusion> ao;
};

struct Scene {
  std::string dag;  // the .svdag file (a scene file's path is relative to the scene)
  Camera camera;
  int width = 1024, height = 1024;
  Effects effects;
  // Level of detail for primary rays: 0 traces every ray down to its voxel;
  // k > 0 stops at the first non-empty cube no wider than k pixels where
  // the ray meets it (a DAG deeper than the picture needs is then traced
  // only as deep as it shows). Shadow and AO rays are always exact.
  double lodPixels = 0;
  // Primary rays go out in beams of 8x8 pixels: each beam first finds how
  // far its pyramid is empty (Tracer::beamStart) and its rays start there.
  // The hits are the same either way; false traces every ray from the eye.
  bool beams = true;
  int threads = 0;  // 0: one per core
};

// A scene from JSON, e.g.
//   {"dag": "bunny.svdag", "camera": "fit", "width": 1024, "height": 1024,
//    "effects": {"shading": "lambert", "shadows": {"sun": [0.3, 1, 0.2]},
//                "ao": {"samples": 16, "radius": 8}}}
// "lod": pixels (Scene::lodPixels) and "beams": false are optional.
// `camera` is "fit", {"fit": true, "azimuth": .., "elevation": .., "fov": ..}
// or {"position": [..], "target": [..], "up": [..], "fov": ..} in world units.
// Unknown keys and values out of range are errors that name the file and
// the key (`scene.json: effects.ao.samples: ...`).
Scene parseScene(const std::string& json, const std::string& name, const std::string& baseDirectory);
Scene readScene(const std::string& path);

struct RenderStats {
  uint64_t primaryRays = 0, shadowRays = 0, aoRays = 0;
  uint64_t beams = 0, emptyBeams = 0;  // primary beams, and those that found nothing (their rays take no step)
  uint64_t hits = 0;   // primary rays that hit
  uint64_t steps = 0;  // traversal steps of all rays
  double seconds = 0;
  uint64_t rays() const { return primaryRays + shadowRays + aoRays; }
};

struct Image {
  int width = 0, height = 0;
  std::vector<float> rgb;     // display values in [0, 1], row-major, top row first
  std::vector<float> depth;   // distance from the camera in world units; +inf where no voxel
  std::vector<float> normal;  // world-space face normal (x, y, z); 0 where no voxel
  std::vector<float> alpha;   // 1 where a voxel was hit, else 0
};

// What "fit" frames, in voxels: the box of the set voxels (Tracer::occupied).
struct Box {
  Vec3 lo{0, 0, 0}, hi{0, 0, 0};
};
Box framingBox(const Tracer& tracer);

// The camera in voxel space: the ray through pixel (x, y) is eye +
// t * direction(x, y), with unit direction.
struct CameraRays {
  Vec3 eye, forward, right, up;
  double tanHalfFov = 0, aspect = 1;
  int width = 1, height = 1;
  Vec3 direction(int x, int y) const { return directionAt(x + 0.5, y + 0.5); }
  // Through any point of the image: pixel (x, y) spans [x, x + 1) x [y, y + 1).
  Vec3 directionAt(double x, double y) const;
  // direction(x, y) for the pixels x0 <= x < x1 (at most 8), y0 <= y < y1,
  // row by row into out: the same bits, four pixels at a time where the
  // processor has AVX2.
  void directions(int x0, int y0, int x1, int y1, Vec3* out) const;
};
CameraRays cameraRays(const Scene& scene, const WorldTransform& transform, const Box& occupied);

Image render(const Tracer& tracer, const WorldTransform& transform, const Scene& scene, RenderStats* stats = nullptr);

// The primary rays alone, as render() traces them: in tiles and beams
// (Scene::beams), on `threads` threads, each beam's rays and hits handed to
// the sink on the thread that traced them (`worker` in [0, threads)). The
// benchmark traces the peers' way with this: rays and hits, no shading.
struct PrimaryRays {
  double lodPixels = 0;
  bool beams = true;
  int threads = 0;  // 0: one per core
};
class PixelSink {
 public:
  virtual ~PixelSink() = default;
  // The pixels [x0, x1) x [y0, y1), row by row: their rays' directions and
  // hits. A beam at a time, so that a sink can trace the rays its pixels
  // call for together (their origins are near each other).
  virtual void beam(int worker, int x0, int y0, int x1, int y1, std::span<const Vec3> directions, std::span<const RayHit> hits) = 0;
};
struct PrimaryStats {
  uint64_t rays = 0, hits = 0, steps = 0, beams = 0, emptyBeams = 0;
};
void tracePrimaryRays(const Tracer& tracer, const CameraRays& camera, const PrimaryRays& options, PixelSink& sink,
                      PrimaryStats* stats = nullptr);

}  // namespace svodag
