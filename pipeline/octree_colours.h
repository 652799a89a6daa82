#pragma once
// A colour for every node of the octree (docs/colour.md): a voxel's is the
// mean of its pieces (voxel_colour.h); an interior node's, brick's or
// octant's is the mean, in linear light, of its voxels' colours. A voxel (or
// node) that no coloured surface reached takes the colour of the lowest
// node above it that has one. Held in the pre-order of core/octree_index.h,
// encoded as 8-bit sRGB.
#include <array>
#include <cstdint>
#include <vector>

#include "core/octree_index.h"
#include "core/voxel_set.h"
#include "formats/mesh/surface_colour.h"
#include "pipeline/voxel_colour.h"

namespace svodag {

// Each voxel's mean colour in the set's canonical (Morton) order, 16-bit
// linear; `known` 0 where no sum names the voxel. Sums of cells outside the
// set (a piece the rounding found beside the shape) are left out.
struct VoxelLinearColours {
  std::vector<std::array<uint16_t, 3>> rgb;
  std::vector<uint8_t> known;
};
VoxelLinearColours voxelColoursOf(const VoxelSet& set, const std::vector<ColourSum>& sums);

// A 16-bit linear channel as the octree's colours store it: 8-bit sRGB.
uint8_t linear16ToSrgb8(uint16_t value);
// The same codes as a table of 65536, for loops over many values (no call each).
const uint8_t* linear16ToSrgb8Table();

// Every octree node's colour, indexed as octreeNodeIndex() numbers them.
// `voxels` must be in the order of the DAG's voxels (decodeDag's).
std::vector<Srgb8> octreeColours(const DagView& dag, const OctreeNodeCounts& counts,
                                 const VoxelLinearColours& voxels);

}  // namespace svodag
