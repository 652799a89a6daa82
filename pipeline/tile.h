#pragma once
// Stage 3 of the build: one tile from its bin to its minimal DAG on disk.
// The voxelizer runs over the whole grid's coordinates with the tile as its
// window, so each voxel is decided exactly as in a build without tiles; the
// tile's voxels are then keyed inside the tile and reduced to a DAG of depth
// tileDepth, written as a .svdag file (checksummed, atomic).
#include <cstdint>
#include <string>

#include "core/world.h"
#include "pipeline/cell_colours.h"
#include "pipeline/partition.h"
#include "pipeline/tiling.h"
#include "pipeline/voxelize.h"

namespace svodag {

struct TileOutcome {
  uint64_t voxels = 0;  // 0: the tile is empty and no file was written
  uint64_t svoNodes = 0;
  uint64_t fileBytes = 0;
  uint64_t headerChecksum = 0;  // the tile file's identity (SvdagContents::headerChecksum)
  VoxelizeStats voxelize;
  TileColours colours;  // a coloured tile's colour file (when it holds voxels)
};

// A coloured build's tiles: the textures the bins' colours index, and where
// the tile's colour file goes (cell_colours.h).
struct TileColourJob {
  const std::vector<Texture>* textures = nullptr;
  std::string path;
};

// memoryShare (0: none): the bytes this tile's voxels may take; a tile that
// needs more throws MemoryShareExceeded before it takes them.
TileOutcome buildTile(const TileGrid& grid, uint64_t tile, const TriangleBins& bins, uint64_t bin,
                      const WorldTransform& transform, VoxelMode mode, Fill fill,
                      const std::string& path, uint64_t memoryShare = 0,
                      const TileColourJob* colour = nullptr);

}  // namespace svodag
