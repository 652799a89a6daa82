#pragma once
// Voxels into an OpenVDB grid, brick by brick: a 4^3 brick lies inside one
// 8^3 leaf node, so its bits are set there directly. For .cpp files that use
// OpenVDB already (formats/vdb.cpp, bench/trace/vdb_peer.cpp): the header
// stays out of formats/vdb.h.
#include <openvdb/openvdb.h>

#include <bit>

#include "core/morton.h"
#include "core/voxel_set.h"

namespace svodag {

// Voxel (i, j, k) becomes the active voxel at index coordinate (i, j, k).
template <class GridT>
void activateVoxels(GridT& grid, const VoxelSet& voxels) {
  auto accessor = grid.getAccessor();
  for (const Brick& b : voxels.bricks) {
    const VoxelCoord base = mortonDecode(b.key);
    const openvdb::Coord origin(int(base.x) * 4, int(base.y) * 4, int(base.z) * 4);
    auto* leaf = accessor.touchLeaf(origin);
    for (uint64_t m = b.mask; m; m &= m - 1) {
      const VoxelCoord local = mortonDecode(static_cast<uint64_t>(std::countr_zero(m)));
      const openvdb::Coord c = origin.offsetBy(int(local.x), int(local.y), int(local.z));
      leaf->setValueOn(GridT::TreeType::LeafNodeType::coordToOffset(c));
    }
  }
}

}  // namespace svodag
