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

// Each voxel (i, j, k) as (leaf node, offset) of index coordinate (i, j, k).
template <class GridT, class SetVoxel>
void forEachVoxelInLeaves(GridT& grid, const VoxelSet& voxels, SetVoxel set) {
  auto accessor = grid.getAccessor();
  for (const Brick& b : voxels.bricks) {
    const VoxelCoord base = mortonDecode(b.key);
    const openvdb::Coord origin(int(base.x) * 4, int(base.y) * 4, int(base.z) * 4);
    auto* leaf = accessor.touchLeaf(origin);
    for (uint64_t m = b.mask; m; m &= m - 1) {
      const VoxelCoord local = mortonDecode(static_cast<uint64_t>(std::countr_zero(m)));
      const openvdb::Coord c = origin.offsetBy(int(local.x), int(local.y), int(local.z));
      set(*leaf, GridT::TreeType::LeafNodeType::coordToOffset(c));
    }
  }
}

// Voxel (i, j, k) becomes the active voxel at index coordinate (i, j, k);
// values stay the background.
template <class GridT>
void activateVoxels(GridT& grid, const VoxelSet& voxels) {
  forEachVoxelInLeaves(grid, voxels,
                       [](auto& leaf, openvdb::Index offset) { leaf.setValueOn(offset); });
}

// The same, each active voxel holding `value` (a BoolGrid's readers look at
// values: true where the voxels are).
template <class GridT>
void activateVoxels(GridT& grid, const VoxelSet& voxels, const typename GridT::ValueType& value) {
  forEachVoxelInLeaves(grid, voxels,
                       [&](auto& leaf, openvdb::Index offset) { leaf.setValueOn(offset, value); });
}

}  // namespace svodag
