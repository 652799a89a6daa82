#include "core/voxel_set.h"

#include <algorithm>
#include <bit>

#include "core/error.h"

namespace svodag {

uint64_t VoxelSet::voxelCount() const {
  uint64_t count = 0;
  for (const Brick& b : bricks) count += std::popcount(b.mask);
  return count;
}

void checkCanonical(const VoxelSet& set, const std::string& what) {
  if (set.depth < kMinDepth || set.depth > kMaxDepth)
    throw Error(ErrorKind::Internal, what + ": depth " + std::to_string(set.depth) + " outside [" +
                                         std::to_string(kMinDepth) + ", " + std::to_string(kMaxDepth) + "]");
  const uint64_t keyLimit = uint64_t{1} << (3 * (set.depth - kBrickLog2));
  for (size_t i = 0; i < set.bricks.size(); ++i) {
    const Brick& b = set.bricks[i];
    if (b.mask == 0 || b.key >= keyLimit || (i > 0 && set.bricks[i - 1].key >= b.key))
      throw Error(ErrorKind::Internal, what + ": brick " + std::to_string(i) +
                                           " breaks the canonical form (sorted, unique, non-empty, in the grid)");
  }
}

void mergeEqualNeighbours(std::vector<Brick>& bricks) {
  size_t out = 0;
  for (size_t i = 0; i < bricks.size(); ++i) {
    if (out > 0 && bricks[out - 1].key == bricks[i].key) {
      bricks[out - 1].mask |= bricks[i].mask;
    } else if (bricks[i].mask != 0) {
      bricks[out++] = bricks[i];
    }
  }
  bricks.resize(out);
}

VoxelSet voxelSetFromKeys(int depth, std::vector<uint64_t> keys) {
  std::sort(keys.begin(), keys.end());
  VoxelSet set;
  set.depth = depth;
  for (uint64_t k : keys) {
    const uint64_t brick = brickKeyOfVoxel(k);
    if (set.bricks.empty() || set.bricks.back().key != brick) set.bricks.push_back({brick, 0});
    set.bricks.back().mask |= uint64_t{1} << brickBitOfVoxel(k);
  }
  return set;
}

std::vector<uint64_t> voxelKeys(const VoxelSet& set) {
  std::vector<uint64_t> keys;
  keys.reserve(set.voxelCount());
  for (const Brick& b : set.bricks)
    for (uint64_t m = b.mask; m; m &= m - 1) keys.push_back(b.key << 6 | std::countr_zero(m));
  return keys;
}

}  // namespace svodag
