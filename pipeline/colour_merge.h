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
  CellColourSum root;     // from the tile's journal record
  uint64_t checksum = 0;  // of the file, likewise
};

// What the merge does with each global level g (0 = the root .. depth =
// the voxels) of `cells` cells.
struct ColourMergeLevels {
  // Its file.
  std::function<std::string(int g)> path;
  // Called before it is made.
  std::function<void(int g)> before;
  // Whether an earlier run finished it for these tiles (its file is whole):
  // then it is not made again.
  std::function<bool(int g, uint64_t cells)> finished;
  // It is made: its file's bytes and XXH3-64.
  std::function<void(int g, uint64_t cells, uint64_t bytes, uint64_t checksum)> made;
};

// A digest of the tiles (their indices, colour files' checksums and root
// sums): an earlier run's levels are those of these tiles when it agrees.
uint64_t tileColoursDigest(const std::vector<TileColourFile>& tiles);

// Returns the levels as the writer takes them (WriteOptions::colourLevels),
// each in its file (`levels.path`, kept or made).
std::vector<ColourLevelSource> mergeTileColours(const TileGrid& grid,
                                                const std::vector<TileColourFile>& tiles,
                                                const ColourMergeLevels& levels);

}  // namespace svodag
