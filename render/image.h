#pragma once
// A rendered picture in memory: colour for people, depth, normal and
// coverage for tools. writeImage (render/image_file.h) puts it in a file.
#include <vector>

namespace svodag {

struct Image {
  int width = 0, height = 0;
  std::vector<float> rgb;     // display values in [0, 1], row-major, top row first
  std::vector<float> depth;   // distance from the camera in world units; +inf where no voxel
  std::vector<float> normal;  // world-space face normal (x, y, z); 0 where no voxel
  std::vector<float> alpha;   // 1 where a voxel was hit, else 0
};

}  // namespace svodag
