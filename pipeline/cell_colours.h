#pragma once
// The colours of the octree's cells level by level (docs/colour.md), as the
// tiled build makes them: each tile's cells below its root into a tile
// colour file (the tile stage), and every level at and above the tiles from
// the tiles' roots (colour_merge.h). A cell's colour is the mean, in linear
// light, of its voxels' 16-bit colours (each known voxel once), or, when
// none of them is known, its parent's: what octreeColours gives, per level
// in Morton order instead of in pre-order.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/voxel_set.h"
#include "formats/mesh/surface_colour.h"
#include "pipeline/voxel_colour.h"

namespace svodag {

// The known voxels under one cell: their 16-bit linear colours summed.
// Sums, not means, so that a cell above is the mean of its voxels, not of
// its children's rounded means.
struct CellColourSum {
  uint64_t key = 0;  // Morton key on the cell's level
  uint64_t rgb[3] = {0, 0, 0};
  uint64_t known = 0;
};
using Linear16 = std::array<uint16_t, 3>;

// The parents' sums of one level's cells (sorted by key).
std::vector<CellColourSum> parentSums(const std::vector<CellColourSum>& cells);
// Each cell's colour: its mean, or its parent's colour when it has no known
// voxel; `parents` is the level above (parentSums) with their colours.
std::vector<Linear16> cellColours(const std::vector<CellColourSum>& cells,
                                  const std::vector<CellColourSum>& parents,
                                  const std::vector<Linear16>& parentColours);
// The mean of a cell with known voxels.
Linear16 meanOf(const CellColourSum& cell);
// A level's colours as raw sRGB triples, appended to `out`.
void appendSrgb(const std::vector<Linear16>& colours, std::vector<uint8_t>& out);

// A tile's colour file: magic, tile depth, whether any voxel is known, the
// cell count of each tile level 1 .. tileDepth, then (when one is known)
// each level's triples in Morton order. A tile none of whose voxels is known
// takes its root's colour from above everywhere, so its triples are left
// to the merge. The root (level 0) is in the journal, as its sums.
struct TileColours {
  CellColourSum root;     // the tile's, key = 0
  uint64_t bytes = 0;     // the file's
  uint64_t checksum = 0;  // XXH3-64 of the file
};
// `voxels` keyed in the whole grid (the tile's voxels), `sums` the tile
// voxelizer's, one per voxel in the set's order (Voxelizer::takeVoxelColourSums;
// empty: none known); writes `path` (unflushed, atomic).
TileColours writeTileColours(const VoxelSet& voxels, const std::vector<VoxelSums>& sums,
                             int tileDepth, const std::string& path);

struct TileColourLayout {
  bool known = false;
  std::vector<uint64_t> cells;    // per tile level 1 .. tileDepth (index l - 1)
  std::vector<uint64_t> offsets;  // of each level's triples in the file (when known)
};
// Reads and checks a tile colour file's header (Error Format naming it).
TileColourLayout readTileColourLayout(const std::string& path, int tileDepth);

}  // namespace svodag
