#pragma once
// Stage 4's colours (docs/colour.md): every global level's colours, one
// file of raw sRGB triples per level in the level's Morton order, from the
// tiles' colour files (cell_colours.h). Below the tiles' level, each level
// is the tiles' own level files one after the other in tile (Morton)
// order; at and above it, the cells are the tiles' ancestors, coloured from
// the tiles' root sums, so that each is the mean of its voxels as
// octreeColours of the whole mesh has it. A tile with no known voxel takes
// its root's colour, from above, in every cell.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "formats/svdag.h"
#include "pipeline/cell_colours.h"
#include "pipeline/tiling.h"

namespace svodag {

struct TileColourFile {
  uint64_t tile = 0;  // ascending: the tiles that hold voxels
  std::string path;
  CellColourSum root;  // from the tile's journal record
};

// levelPath(g): the file for global level g (0 = the root .. depth = the
// voxels). Returns the levels as the writer takes them (WriteOptions::colourLevels).
std::vector<ColourLevelSource> mergeTileColours(const TileGrid& grid,
                                                const std::vector<TileColourFile>& tiles,
                                                const std::function<std::string(int)>& levelPath);

}  // namespace svodag
