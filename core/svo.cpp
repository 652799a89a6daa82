#include "core/svo.h"

#include <bit>

#include "core/error.h"

namespace svodag {

Svo buildSvo(const VoxelSet& set) {
  checkCanonical(set, "octree input");
  Svo svo;
  svo.depth = set.depth;
  const int interiorLevels = set.depth - kBrickLog2;
  svo.interior.resize(interiorLevels);
  svo.leaves.reserve(set.bricks.size());
  std::vector<uint64_t> keys;
  keys.reserve(set.bricks.size());
  for (const Brick& b : set.bricks) {
    svo.leaves.push_back(b.mask);
    keys.push_back(b.key);
  }
  // Each pass groups the sorted keys of one level by parent (key >> 3).
  for (int l = interiorLevels - 1; l >= 0; --l) {
    std::vector<SvoNode>& level = svo.interior[l];
    std::vector<uint64_t> parentKeys;
    for (size_t i = 0; i < keys.size(); ++i) {
      const uint64_t parent = keys[i] >> 3;
      if (parentKeys.empty() || parentKeys.back() != parent) {
        if (i > UINT32_MAX)
          throw Error(ErrorKind::Usage,
                      "octree level " + std::to_string(l + 1) + " exceeds 2^32 nodes");
        if (level.size() == UINT32_MAX)
          throw Error(ErrorKind::Usage,
                      "octree level " + std::to_string(l) + " exceeds 2^32 nodes");
        parentKeys.push_back(parent);
        level.push_back({static_cast<uint32_t>(i), 0});
      }
      level.back().childMask |= uint8_t(1u << (keys[i] & 7));
    }
    keys = std::move(parentKeys);
  }
  return svo;
}

namespace {

void collect(const Svo& svo, int level, size_t index, uint64_t key, std::vector<Brick>& out) {
  if (level == svo.levelCount() - 1) {
    out.push_back({key, svo.leaves[index]});
    return;
  }
  const SvoNode& node = svo.interior[level][index];
  size_t child = node.firstChild;
  for (int octant = 0; octant < 8; ++octant)
    if (node.childMask >> octant & 1) collect(svo, level + 1, child++, key << 3 | octant, out);
}

}  // namespace

VoxelSet svoVoxels(const Svo& svo) {
  VoxelSet set;
  set.depth = svo.depth;
  if (!svo.interior.empty() && !svo.interior[0].empty()) collect(svo, 0, 0, 0, set.bricks);
  return set;
}

}  // namespace svodag
