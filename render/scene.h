#pragma once
// What a picture calls for: the DAG, the camera, the image size and the
// effects, from a JSON scene file. Only the effects a scene names are
// traced (render/render.h).
#include <optional>
#include <string>

#include "core/vector.h"

namespace svodag {

enum class Shading { Lambert, Normal, Depth };

struct Camera {
  bool fit = true;                         // frame the occupied voxels from azimuth/elevation
  double azimuthDegrees = 35;              // around the vertical (y) axis, from +z
  double elevationDegrees = 20;            // above the horizontal plane
  Vec3 position{}, target{}, up{0, 1, 0};  // world units, when not fit
  double fovDegrees = 30;                  // vertical
};

struct AmbientOcclusion {
  int samples = 16;
  double radiusVoxels = 8;
};

struct Effects {
  Shading shading = Shading::Lambert;
  Vec3 light{0.3, 1.0, 0.5};      // direction towards the light, for Lambert
  std::optional<Vec3> shadowSun;  // hard shadows towards this direction (also the light)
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
Scene parseScene(const std::string& json, const std::string& name,
                 const std::string& baseDirectory);
Scene readScene(const std::string& path);

}  // namespace svodag
