#include "cells.h"

#include <algorithm>
#include <bit>

namespace svodag::python {

namespace {

bool overlaps(const CellBox& box, int64_t x, int64_t y, int64_t z, int64_t size) {
  return x < box.hi[0] && y < box.hi[1] && z < box.hi[2] && x + size > box.lo[0] &&
         y + size > box.lo[1] && z + size > box.lo[2];
}
bool inside(const CellBox& box, int64_t x, int64_t y, int64_t z) {
  return overlaps(box, x, y, z, 1);
}

// Cell offsets of the voxel with bit index b in a 4x4x4 brick (docs/format.md, "Bricks").
constexpr int brickX(int b) { return (b & 1) | (b >> 3 & 1) << 1; }
constexpr int brickY(int b) { return (b >> 1 & 1) | (b >> 4 & 1) << 1; }
constexpr int brickZ(int b) { return (b >> 2 & 1) | (b >> 5 & 1) << 1; }

// emit(x, y, z) for each occupied cell of `level` inside `box`, in Morton
// order: children in octant order, bricks bit by bit. Without Clip the box
// is the whole grid and is not looked at (a third faster on every voxel).
template <bool Clip, class Emit>
void walkCells(const DagView& dag, int level, const CellBox& box, Emit&& emit) {
  const int depth = dag.depth;
  const int lastInterior =
      std::min(level, depth - 2) - 1;  // the child masks of this level are read last
  auto brick = [&](uint64_t mask, int64_t x, int64_t y, int64_t z) {
    if (level == depth) {
      for (; mask != 0; mask &= mask - 1) {
        const int b = __builtin_ctzll(mask);
        const int64_t cx = x + brickX(b), cy = y + brickY(b), cz = z + brickZ(b);
        if (!Clip || inside(box, cx, cy, cz)) emit(cx, cy, cz);
      }
    } else {  // depth - 1: a cell is one 2x2x2 octant of the brick, 8 bits of the mask
      for (int c = 0; c < 8; ++c) {
        const int64_t cx = x + (c & 1), cy = y + (c >> 1 & 1), cz = z + (c >> 2 & 1);
        if ((mask >> (8 * c) & 0xff) != 0 && (!Clip || inside(box, cx, cy, cz))) emit(cx, cy, cz);
      }
    }
  };
  auto visit = [&](auto& self, int l, uint32_t word, int64_t x, int64_t y, int64_t z) -> void {
    const uint32_t* node = dag.interior[l].data() + word;
    const int64_t half = int64_t{1} << (level - l - 1);  // a child's edge in cells
    const uint32_t mask = childMaskOf(node[0]);
    int ref = 1;
    for (int o = 0; o < 8; ++o) {
      if (!(mask >> o & 1)) continue;
      const uint32_t child = node[ref++];
      const int64_t cx = x + (o & 1) * half, cy = y + (o >> 1 & 1) * half,
                    cz = z + (o >> 2 & 1) * half;
      if (Clip && !overlaps(box, cx, cy, cz, half)) continue;
      if (l < lastInterior)
        self(self, l + 1, child, cx, cy, cz);
      else if (level <= depth - 2)
        emit(cx, cy, cz);
      else
        brick(dag.leaves[child], cx, cy, cz);
    }
  };
  visit(visit, 0, 0, 0, 0, 0);
}

template <class Emit>
void walk(const DagView& dag, int level, const CellBox& box, Emit&& emit) {
  const int64_t n = int64_t{1} << level;
  bool whole = true;
  for (int a = 0; a < 3; ++a) whole = whole && box.lo[a] <= 0 && box.hi[a] >= n;
  if (whole)
    walkCells<false>(dag, level, box, emit);
  else
    walkCells<true>(dag, level, box, emit);
}

}  // namespace

void appendCells(const DagView& dag, int level, const CellBox& box, std::vector<int32_t>& xyz) {
  walk(dag, level, box, [&](int64_t x, int64_t y, int64_t z) {
    xyz.push_back(int32_t(x));
    xyz.push_back(int32_t(y));
    xyz.push_back(int32_t(z));
  });
}

void markCells(const DagView& dag, int level, const CellBox& box, uint8_t* dense) {
  const int64_t ny = box.hi[1] - box.lo[1], nz = box.hi[2] - box.lo[2];
  walk(dag, level, box, [&](int64_t x, int64_t y, int64_t z) {
    dense[((x - box.lo[0]) * ny + (y - box.lo[1])) * nz + (z - box.lo[2])] = 1;
  });
}

bool cellOccupied(const DagView& dag, int level, int64_t x, int64_t y, int64_t z) {
  const int64_t n = int64_t{1} << level;
  if (x < 0 || y < 0 || z < 0 || x >= n || y >= n || z >= n) return false;
  const int depth = dag.depth;
  uint32_t word = 0;
  for (int l = 0;; ++l) {
    const uint32_t* node = dag.interior[l].data() + word;
    const int shift = level - l - 1;  // the bit of the cell coordinate that picks the octant
    const int o = int(x >> shift & 1) | int(y >> shift & 1) << 1 | int(z >> shift & 1) << 2;
    const uint32_t mask = childMaskOf(node[0]);
    if (!(mask >> o & 1)) return false;
    if (level <= depth - 2 && l == level - 1) return true;
    const uint32_t child = node[1 + std::popcount(mask & ((1u << o) - 1))];
    if (l + 1 < depth - 2) {
      word = child;
      continue;
    }
    const uint64_t leaf = dag.leaves[child];
    if (level == depth - 1)
      return (leaf >> (8 * (int(x & 1) | int(y & 1) << 1 | int(z & 1) << 2)) & 0xff) != 0;
    const int b = int(x & 1) | int(y & 1) << 1 | int(z & 1) << 2 | int(x >> 1 & 1) << 3 |
                  int(y >> 1 & 1) << 4 | int(z >> 1 & 1) << 5;
    return leaf >> b & 1;
  }
}

}  // namespace svodag::python
