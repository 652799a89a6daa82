#include "cells.h"

#include <algorithm>
#include <bit>

#include "render/compact_tree.h"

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

// A version-1 file's levels as a tree of render/traverse.h's kind (the
// compact one is render/compact_tree.h's): a reference is a word offset in
// an interior level, then the leaf's mask, then one byte of it. The levels
// were validated and are a copy or a mapping of a file that is checked for
// changes afterwards, so references are followed as they are.
class PlainTree {
 public:
  using Ref = uint64_t;
  explicit PlainTree(const DagView& dag) : dag_(dag) {}
  Ref root() const { return 0; }
  uint32_t mask(int level, Ref node) const {
    if (level < dag_.depth - 2) return childMaskOf(dag_.interior[size_t(level)][node]);
    return level == dag_.depth - 2 ? detail::nonZeroBytes(node) : uint32_t(node);
  }
  Ref child(int level, Ref node, uint32_t mask, int octant) const {
    if (level >= dag_.depth - 2) return node >> (8 * octant) & 0xff;
    const uint32_t ref =
        dag_.interior[size_t(level)][node + 1 + std::popcount(mask & ((1u << octant) - 1))];
    return level + 1 < dag_.depth - 2 ? ref : dag_.leaves[ref];
  }

 private:
  const DagView& dag_;
};

// emit(x, y, z) for each occupied cell of `level` inside `box`, in Morton
// order: children in octant order, bricks bit by bit. Without Clip the box
// is the whole grid and is not looked at (a third faster on every voxel).
template <bool Clip, class Tree, class Emit>
void walkCells(const Tree& tree, int depth, int level, const CellBox& box, Emit&& emit) {
  // A brick's voxels, by their bits (the Ref of level depth-2 is the brick, moved into place).
  auto brick = [&](uint64_t mask, int64_t x, int64_t y, int64_t z) {
    for (; mask != 0; mask &= mask - 1) {
      const int b = __builtin_ctzll(mask);
      const int64_t cx = x + brickX(b), cy = y + brickY(b), cz = z + brickZ(b);
      if (!Clip || inside(box, cx, cy, cz)) emit(cx, cy, cz);
    }
  };
  auto visit = [&](auto& self, int l, typename Tree::Ref node, int64_t x, int64_t y,
                   int64_t z) -> void {
    const uint32_t mask = tree.mask(l, node);
    const int64_t half = int64_t{1} << (level - l - 1);  // a child's edge in cells
    for (int o = 0; o < 8; ++o) {
      if (!(mask >> o & 1)) continue;
      const int64_t cx = x + (o & 1) * half, cy = y + (o >> 1 & 1) * half,
                    cz = z + (o >> 2 & 1) * half;
      if (Clip && !overlaps(box, cx, cy, cz, half)) continue;
      if (l + 1 == level)
        emit(cx, cy, cz);
      else if (level == depth && l + 1 == depth - 2)
        brick(tree.child(l, node, mask, o), cx, cy, cz);
      else
        self(self, l + 1, tree.child(l, node, mask, o), cx, cy, cz);
    }
  };
  visit(visit, 0, tree.root(), 0, 0, 0);
}

template <class Tree>
bool occupied(const Tree& tree, int level, int64_t x, int64_t y, int64_t z) {
  typename Tree::Ref node = tree.root();
  for (int l = 0;; ++l) {
    const int shift = level - l - 1;  // the bit of the cell coordinate that picks the octant
    const int o = int(x >> shift & 1) | int(y >> shift & 1) << 1 | int(z >> shift & 1) << 2;
    const uint32_t mask = tree.mask(l, node);
    if (!(mask >> o & 1)) return false;
    if (l + 1 == level) return true;
    node = tree.child(l, node, mask, o);
  }
}

// f(tree) on the levels' tree: plain, or compact in place.
template <class F>
auto onTree(const LoadedLevels& dag, F&& f) {
  if (dag.compact.empty()) return f(PlainTree(*dag.plain));
  // The tree takes the leaves last: an empty span stands for leaves not
  // loaded, which a walk above the bricks never reads.
  std::vector<std::span<const uint8_t>> levels(dag.compact.begin(), dag.compact.end());
  if (int(levels.size()) < dag.depth - 1) levels.emplace_back();
  return f(detail::CompactTree(dag.depth, levels));
}

template <class Emit>
void walk(const LoadedLevels& dag, int level, const CellBox& box, Emit&& emit) {
  const int64_t n = int64_t{1} << level;
  bool whole = true;
  for (int a = 0; a < 3; ++a) whole = whole && box.lo[a] <= 0 && box.hi[a] >= n;
  onTree(dag, [&](const auto& tree) {
    if (whole)
      walkCells<false>(tree, dag.depth, level, box, emit);
    else
      walkCells<true>(tree, dag.depth, level, box, emit);
  });
}

}  // namespace

void appendCells(const LoadedLevels& dag, int level, const CellBox& box,
                 std::vector<int32_t>& xyz) {
  walk(dag, level, box, [&](int64_t x, int64_t y, int64_t z) {
    xyz.push_back(int32_t(x));
    xyz.push_back(int32_t(y));
    xyz.push_back(int32_t(z));
  });
}

void markCells(const LoadedLevels& dag, int level, const CellBox& box, uint8_t* dense) {
  const int64_t ny = box.hi[1] - box.lo[1], nz = box.hi[2] - box.lo[2];
  walk(dag, level, box, [&](int64_t x, int64_t y, int64_t z) {
    dense[((x - box.lo[0]) * ny + (y - box.lo[1])) * nz + (z - box.lo[2])] = 1;
  });
}

void cellsOccupied(const LoadedLevels& dag, int level,
                   std::span<const std::array<int64_t, 3>> cells, bool* out) {
  const int64_t n = int64_t{1} << level;
  onTree(dag, [&](const auto& tree) {
    for (size_t i = 0; i < cells.size(); ++i) {
      const auto [x, y, z] = cells[i];
      out[i] =
          x >= 0 && y >= 0 && z >= 0 && x < n && y < n && z < n && occupied(tree, level, x, y, z);
    }
  });
}

}  // namespace svodag::python
