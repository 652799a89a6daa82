#pragma once
// Voxel sets for tests: random ones with the repetition real surfaces have
// (so that reduction merges something), and tiny hand-made ones.
#include <cmath>
#include <random>
#include <vector>

#include "core/voxel_set.h"

namespace svodag::testing {

// The voxels of `spheres` random sphere shells plus some scattered voxels,
// in a 2^depth grid; deterministic for a given seed.
inline VoxelSet randomSurfaceVoxels(int depth, uint64_t seed, int spheres = 3, int scattered = 50) {
  std::mt19937_64 rng(seed);
  const double size = double(uint64_t{1} << depth);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<uint64_t> keys;
  for (int s = 0; s < spheres; ++s) {
    const double cx = unit(rng) * size, cy = unit(rng) * size, cz = unit(rng) * size;
    const double r = (0.05 + 0.3 * unit(rng)) * size;
    const int64_t lo[3] = {int64_t(cx - r - 1), int64_t(cy - r - 1), int64_t(cz - r - 1)};
    for (int64_t x = std::max<int64_t>(0, lo[0]);
         x <= std::min<int64_t>(int64_t(size) - 1, int64_t(cx + r + 1)); ++x)
      for (int64_t y = std::max<int64_t>(0, lo[1]);
           y <= std::min<int64_t>(int64_t(size) - 1, int64_t(cy + r + 1)); ++y)
        for (int64_t z = std::max<int64_t>(0, lo[2]);
             z <= std::min<int64_t>(int64_t(size) - 1, int64_t(cz + r + 1)); ++z) {
          const double d =
              std::sqrt((x + 0.5 - cx) * (x + 0.5 - cx) + (y + 0.5 - cy) * (y + 0.5 - cy) +
                        (z + 0.5 - cz) * (z + 0.5 - cz));
          if (std::abs(d - r) < 0.87)
            keys.push_back(mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)}));
        }
  }
  const uint64_t cells = uint64_t{1} << (3 * depth);
  for (int i = 0; i < scattered; ++i) keys.push_back(rng() % cells);
  return voxelSetFromKeys(depth, std::move(keys));
}

inline VoxelSet voxelsAt(int depth, std::initializer_list<VoxelCoord> coords) {
  std::vector<uint64_t> keys;
  for (const VoxelCoord& c : coords) keys.push_back(mortonEncode(c));
  return voxelSetFromKeys(depth, keys);
}

}  // namespace svodag::testing
