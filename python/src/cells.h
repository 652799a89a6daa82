#pragma once
// The occupied cells of a DAG at a level of detail: the cells of the
// 2^level grid (level = the DAG's depth: its voxels) that hold a voxel,
// found by walking the levels above without expanding the rest.
// Level L <= depth-2 reads interior levels 0 .. L-1 (the child masks of
// level L-1); depth-1 and depth read the bricks.
#include <array>
#include <cstdint>
#include <vector>

#include "core/dag.h"

namespace svodag::python {

// Cells [lo, hi) per axis at one level.
struct CellBox {
  std::array<int64_t, 3> lo{}, hi{};
};

// The DAG levels that level `level` needs (1 <= level <= depth).
inline int levelsFor(int level, int depth) { return level <= depth - 2 ? level : depth - 1; }

// Appends x, y, z of every occupied cell in `box`, in Morton order.
void appendCells(const DagView& dag, int level, const CellBox& box, std::vector<int32_t>& xyz);
// Sets dense[((x-lo.x) * ny + (y-lo.y)) * nz + (z-lo.z)] = 1 for every occupied cell in `box`.
void markCells(const DagView& dag, int level, const CellBox& box, uint8_t* dense);
// Whether the cell (x, y, z) of `level` is occupied; false outside the grid.
bool cellOccupied(const DagView& dag, int level, int64_t x, int64_t y, int64_t z);

}  // namespace svodag::python
