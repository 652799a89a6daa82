#pragma once
// The grid split into tiles: a tile is one node of the octree at level
// depth - tileDepth, a cube of 2^tileDepth voxels per axis, named by its
// Morton index among the tiles. A voxel's global Morton key is the tile's
// index followed by the voxel's key inside the tile, so tile DAGs stack into
// the global DAG without touching the voxels.
#include <array>
#include <cstdint>

#include "core/morton.h"

namespace svodag {

struct TileGrid {
  int depth = kMinDepth;      // the whole grid: 2^depth voxels per axis
  int tileDepth = kMinDepth;  // one tile: 2^tileDepth voxels per axis

  int tileLevels() const { return depth - tileDepth; }  // octree levels above the tiles
  int64_t tilesPerAxis() const { return int64_t{1} << tileLevels(); }
  uint64_t tileCount() const { return uint64_t{1} << (3 * tileLevels()); }
  int64_t tileEdge() const { return int64_t{1} << tileDepth; }

  VoxelCoord tileCoord(uint64_t tile) const { return mortonDecode(tile); }
  uint64_t tileIndex(int64_t tx, int64_t ty, int64_t tz) const {
    return mortonEncode({uint32_t(tx), uint32_t(ty), uint32_t(tz)});
  }
  // The tile's cells, bounds inclusive.
  std::array<int64_t, 3> firstCell(uint64_t tile) const {
    const VoxelCoord c = tileCoord(tile);
    return {int64_t(c.x) << tileDepth, int64_t(c.y) << tileDepth, int64_t(c.z) << tileDepth};
  }
  std::array<int64_t, 3> lastCell(uint64_t tile) const {
    auto last = firstCell(tile);
    for (int64_t& v : last) v += tileEdge() - 1;
    return last;
  }
  // Solid fill bins triangles by column of tiles (x, y): parity needs every
  // crossing below a voxel.
  uint64_t columnOf(uint64_t tile) const {
    const VoxelCoord c = tileCoord(tile);
    return uint64_t(c.x) * uint64_t(tilesPerAxis()) + c.y;
  }
};

}  // namespace svodag
