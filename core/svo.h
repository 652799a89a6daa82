#pragma once
// The sparse voxel octree, built bottom-up from a voxel set. Every level is in
// Morton order and the children of a node lie contiguously in the next level,
// so a node is its child mask and the index of its first child. Level order
// is also breadth-first order.
#include <cstdint>
#include <vector>

#include "core/voxel_set.h"

namespace svodag {

struct SvoNode {
  uint32_t firstChild = 0;  // index in the next level
  uint8_t childMask = 0;
  friend bool operator==(const SvoNode&, const SvoNode&) = default;
};

struct Svo {
  int depth = kMinDepth;
  std::vector<std::vector<SvoNode>>
      interior;                  // depth-2 levels, root first; all empty for no voxels
  std::vector<uint64_t> leaves;  // brick masks, Morton order

  int levelCount() const { return static_cast<int>(interior.size()) + 1; }
};

Svo buildSvo(const VoxelSet& set);

// The voxels back, in canonical form.
VoxelSet svoVoxels(const Svo& svo);

}  // namespace svodag
