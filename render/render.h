#pragma once
// Pictures of a DAG: primary rays from a camera that frames the voxels,
// shaded by the face each ray hits (Lambert, one sun), written with
// OpenImageIO. The rendering issue adds scenes, shadows and ambient
// occlusion on top of this; only what is asked for is traced.
#include <cstdint>
#include <string>
#include <vector>

#include "core/dag.h"

namespace svodag {

struct RenderOptions {
  int width = 1024;
  int height = 1024;
  double azimuthDegrees = 35;    // around the vertical (y) axis, from +z
  double elevationDegrees = 20;  // above the horizontal plane
  double fovDegrees = 30;
  int threads = 0;  // 0: one per core
};

struct RenderStats {
  uint64_t primaryRays = 0;
  uint64_t hits = 0;
  uint64_t steps = 0;  // cubes visited by all rays
  double seconds = 0;
};

struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // row-major, top row first
};

Image renderDag(const DagView& dag, const RenderOptions& options, RenderStats* stats = nullptr);

// PNG, EXR, ... by the extension, through OpenImageIO; written to a
// temporary name and renamed, like every output.
void writeImage(const Image& image, const std::string& path);

}  // namespace svodag
