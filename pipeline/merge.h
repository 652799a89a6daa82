#pragma once
// Stage 4 of the build: the minimal DAGs of the tiles into one minimal DAG,
// level by level from the leaves up, then the levels above the tiles.
//
// Each tile's levels are sorted and distinct. Its child references, mapped
// to the merged level below, keep that order (the map from a tile's nodes to
// the merged nodes is increasing, because both are sorted the same way), so
// every merged level is a k-way merge of sorted runs with equal nodes folded
// into one: the unique minimal DAG, the bytes of a build without tiles. A
// tile's levels are read from its mapped file once, front to back; what the
// merge holds in memory is the map of each tile's nodes at the level below.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "formats/svdag.h"
#include "pipeline/tiling.h"

namespace svodag {

struct TileDagFile {
  uint64_t tile = 0;  // ascending, no repeats
  std::string path;
};

struct MergedDag {
  std::vector<std::vector<uint32_t>> topLevels;  // global levels 0 .. tileLevels-1, in memory
  std::vector<std::string> levelFiles;           // global levels tileLevels .. depth-2, raw bytes
  std::vector<uint64_t> nodesPerLevel;           // every level, root first

  // The levels in the order writeSvdagLevels takes them (views into topLevels).
  std::vector<LevelSource> levels() const;
};

// `levelPath(g)` names the file for global level g; `onLevel` runs after each
// level (progress, crash points).
MergedDag mergeTileDags(const TileGrid& grid, const std::vector<TileDagFile>& tiles,
                        const std::function<std::string(int)>& levelPath, const std::function<void(int)>& onLevel);

}  // namespace svodag
