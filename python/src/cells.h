#pragma once
// The occupied cells of a DAG at a level of detail: the cells of the
// 2^level grid (level = the DAG's depth: its voxels) that hold a voxel,
// found by walking the levels above without expanding the rest, in a
// version-1 file's plain levels or a version-2 file's compact ones (each
// reference's transform composed along the path, render/compact_tree.h).
// Level L <= depth-2 reads interior levels 0 .. L-1 (the child masks of
// level L-1); depth-1 and depth read the bricks.
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "core/dag.h"

namespace svodag::python {

// Cells [lo, hi) per axis at one level.
struct CellBox {
  std::array<int64_t, 3> lo{}, hi{};
};

// The levels loaded (validated, formats/svdag_prefix.h), root first: the
// plain ones, or, where `compact` is not empty, a version-2 file's sections.
struct LoadedLevels {
  int depth = 0;
  const DagView* plain = nullptr;
  std::span<const std::span<const uint8_t>> compact;
};

// The DAG levels that level `level` needs (1 <= level <= depth).
inline int levelsFor(int level, int depth) { return level <= depth - 2 ? level : depth - 1; }

// Appends x, y, z of every occupied cell in `box`, in Morton order.
void appendCells(const LoadedLevels& dag, int level, const CellBox& box, std::vector<int32_t>& xyz);
// The number of cells appendCells gives, found without listing them: a
// subtree wholly inside `box` is counted once per distinct node, so a small
// DAG of many voxels is counted in the time of its nodes. Stops once the
// count passes `limit` (a box cutting through many nodes costs their number).
uint64_t countCells(const LoadedLevels& dag, int level, const CellBox& box, uint64_t limit);
// Sets dense[((x-lo.x) * ny + (y-lo.y)) * nz + (z-lo.z)] = 1 for every occupied cell in `box`.
void markCells(const LoadedLevels& dag, int level, const CellBox& box, uint8_t* dense);
// out[i]: whether cell cells[i] of `level` is occupied; false outside the grid.
void cellsOccupied(const LoadedLevels& dag, int level,
                   std::span<const std::array<int64_t, 3>> cells, bool* out);

}  // namespace svodag::python
