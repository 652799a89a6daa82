#pragma once
// Pictures of a DAG (or of any Tracer): a scene names the camera, the image
// and the effects it calls for, and only those are traced: a scene without
// shadows casts no shadow ray, one without ambient occlusion no AO ray; the
// counts in RenderStats say what was traced. Images go out through
// writeImage (render/image_file.h, OpenImageIO): PNG (or any 8-bit format)
// for people, EXR with depth, normal and coverage channels for tools.
//
// render() is the driver; each step has a file of its own: the scene
// (scene.h), the camera and its rays (camera.h), the primary rays in tiles
// and beams (primary_rays.h), the shading with its shadow and AO rays
// (shading.h), the picture (image.h).
#include <cstdint>

#include "core/world.h"
#include "render/camera.h"
#include "render/image.h"
#include "render/primary_rays.h"
#include "render/scene.h"
#include "render/trace.h"

namespace svodag {

struct RenderStats {
  uint64_t primaryRays = 0, shadowRays = 0, aoRays = 0;
  uint64_t beams = 0,
           emptyBeams = 0;  // primary beams, and those that found nothing (their rays take no step)
  uint64_t hits = 0;        // primary rays that hit
  uint64_t steps = 0;       // traversal steps of all rays
  double seconds = 0;
  uint64_t rays() const { return primaryRays + shadowRays + aoRays; }
};

Image render(const Tracer& tracer, const WorldTransform& transform, const Scene& scene,
             RenderStats* stats = nullptr);

}  // namespace svodag
