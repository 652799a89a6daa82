#pragma once
// Stage 4 of the build: the minimal DAGs of the tiles into one minimal DAG,
// level by level from the leaves up, then the levels above the tiles.
//
// Each tile's levels are sorted and distinct. Its child references, mapped
// to the merged level below, keep that order (the map from a tile's nodes to
// the merged nodes is increasing, because both are sorted the same way), so
// every merged level is a k-way merge of sorted runs with equal nodes folded
// into one: the unique minimal DAG, the bytes of a build without tiles.
//
// Memory does not grow with the DAG: each level takes two passes over
// scratch files. Pass A, tile by tile on the threads, replaces each node's
// child references with the merged ones (read from the map of the level
// below, which it holds for one tile at a time). Pass B merges the remapped
// tiles through a small buffer each and writes the merged level, and each
// tile's map for the level above (tile reference -> merged reference).
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/interrupter.h"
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
  uint64_t bufferPerTile = 0;                    // the bytes of each of pass B's buffers

  // The levels in the order writeSvdagLevels takes them (views into topLevels).
  std::vector<LevelSource> levels() const;
};

struct MergeOptions {
  std::function<std::string(int)> levelPath;            // the file for merged global level g
  std::function<std::string(const std::string&)> scratchPath;  // a scratch file by name (removed when done)
  std::function<void(int)> onLevel;                     // after each level (progress, crash points)
  int threads = 1;                                      // for pass A
  // Pass B's buffers, every tile's read and map buffers together
  // (MemoryPlan::mergeBuffers); the output does not depend on it.
  uint64_t bufferBytes = uint64_t{16} << 20;
  // Checked at each level and each tile of pass A (Error Cancelled); none: never.
  const Interrupter* interrupter = nullptr;
};

MergedDag mergeTileDags(const TileGrid& grid, const std::vector<TileDagFile>& tiles, const MergeOptions& options);

}  // namespace svodag
