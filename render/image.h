#pragma once
// A rendered picture in memory: colour for people, depth, normal and
// coverage for tools. writeImage (render/image_file.h) puts it in a file.
#include <array>
#include <vector>

namespace svodag {

// What the PNG shows where no voxel is (the EXR's colour is 0 there).
inline constexpr std::array<float, 3> kBackground = {0.11f, 0.118f, 0.141f};

struct Image {
  int width = 0, height = 0;
  std::vector<float> rgb;    // display values in [0, 1], row-major, top row first; the samples'
                             // mean, over the background where they missed
  std::vector<float> depth;  // distance from the camera in world units; +inf where no voxel
  std::vector<float>
      normal;  // world-space shading normal (x, y, z) of the nearest sample; 0 where no voxel
  std::vector<float> alpha;  // the share of the pixel's samples that hit a voxel
};

}  // namespace svodag
