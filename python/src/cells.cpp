#include "cells.h"

#include <algorithm>
#include <array>
#include <bit>
#include <map>
#include <unordered_map>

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

// kBrickBitsAt[a][s]: the bits of a brick whose offset on axis a is in the set s (bit i: offset i).
constexpr auto kBrickBitsAt = [] {
  std::array<std::array<uint64_t, 16>, 3> bits{};
  for (int a = 0; a < 3; ++a)
    for (unsigned set = 0; set < 16; ++set)
      for (int b = 0; b < 64; ++b) {
        const int offset = a == 0 ? brickX(b) : a == 1 ? brickY(b) : brickZ(b);
        if (set >> offset & 1) bits[size_t(a)][set] |= uint64_t{1} << b;
      }
  return bits;
}();

// The cells of `level` below tree nodes, each distinct node counted once,
// and once per part of it a box takes: a box's faces cut the nodes along
// them in a few ways, so a plane through 2^40 nodes costs a few per level.
template <class Tree>
class CellCounter {
 public:
  CellCounter(const Tree& tree, int depth, int level, uint64_t limit)
      : tree_(tree),
        depth_(depth),
        level_(level),
        limit_(limit),
        whole_(size_t(level)),
        part_(size_t(level)) {}

  // The cells of `level` below `node` of tree level l inside `part`, the
  // box in the node's own cells (clipped to them, not empty); once past the
  // limit, some number past it.
  uint64_t inBox(int l, typename Tree::Ref node, const CellBox& part) {
    const int64_t size = int64_t{1} << (level_ - l);
    bool whole = true;
    for (int a = 0; a < 3; ++a) whole = whole && part.lo[a] == 0 && part.hi[a] == size;
    if (whole) return below(l, node);
    if (l == depth_ - 2 && level_ == depth_) {  // a brick's voxels: its bits inside the part
      uint64_t inside = ~uint64_t{0};
      for (int a = 0; a < 3; ++a) {
        unsigned offsets = 0;  // bit i: offset i is inside
        for (int i = 0; i < 4; ++i) offsets |= unsigned(i >= part.lo[a] && i < part.hi[a]) << i;
        inside &= kBrickBitsAt[size_t(a)][offsets];
      }
      return uint64_t(std::popcount(uint64_t(node) & inside));
    }
    // The corners are within the node's cells (0 .. size), never negative.
    const PartKey key{uint64_t(node),       uint64_t(part.lo[0]), uint64_t(part.lo[1]),
                      uint64_t(part.lo[2]), uint64_t(part.hi[0]), uint64_t(part.hi[1]),
                      uint64_t(part.hi[2])};
    if (auto it = part_[size_t(l)].find(key); it != part_[size_t(l)].end()) return it->second;
    const uint32_t mask = tree_.mask(l, node);
    const int64_t half = size / 2;
    uint64_t n = 0;
    for (int o = 0; o < 8 && n <= limit_; ++o) {
      if (!(mask >> o & 1)) continue;
      const int64_t at[3] = {(o & 1) * half, (o >> 1 & 1) * half, (o >> 2 & 1) * half};
      CellBox child;
      bool empty = false;
      for (int a = 0; a < 3; ++a) {
        child.lo[a] = std::clamp<int64_t>(part.lo[a] - at[a], 0, half);
        child.hi[a] = std::clamp<int64_t>(part.hi[a] - at[a], 0, half);
        empty = empty || child.lo[a] >= child.hi[a];
      }
      if (empty) continue;
      n += l + 1 == level_ ? 1 : inBox(l + 1, tree_.child(l, node, mask, o), child);
    }
    if (n <= limit_) part_[size_t(l)].emplace(key, n);  // a count cut short is not kept
    return n;
  }

 private:
  uint64_t below(int l, typename Tree::Ref node) {
    const uint32_t mask = tree_.mask(l, node);
    if (l + 1 == level_) return uint64_t(std::popcount(mask));
    // Bricks and their bytes: at most 64 cells, counted as they come.
    const bool brick = l >= depth_ - 2;
    if (!brick)
      if (auto it = whole_[size_t(l)].find(node); it != whole_[size_t(l)].end()) return it->second;
    uint64_t n = 0;
    for (int o = 0; o < 8; ++o)
      if (mask >> o & 1) n += below(l + 1, tree_.child(l, node, mask, o));
    if (!brick) whole_[size_t(l)].emplace(node, n);
    return n;
  }

  using PartKey = std::array<uint64_t, 7>;  // the node, then its part's corners
  const Tree& tree_;
  int depth_, level_;
  uint64_t limit_;
  std::vector<std::unordered_map<typename Tree::Ref, uint64_t>> whole_;  // per tree level
  std::vector<std::map<PartKey, uint64_t>> part_;                        // per tree level
};

}  // namespace

uint64_t countCells(const LoadedLevels& dag, int level, const CellBox& box, uint64_t limit) {
  return onTree(dag, [&](const auto& tree) {
    const int64_t n = int64_t{1} << level;
    CellBox part;
    for (int a = 0; a < 3; ++a) {
      part.lo[a] = std::clamp<int64_t>(box.lo[a], 0, n);
      part.hi[a] = std::clamp<int64_t>(box.hi[a], 0, n);
      if (part.lo[a] >= part.hi[a]) return uint64_t{0};
    }
    return CellCounter(tree, dag.depth, level, limit).inBox(0, tree.root(), part);
  });
}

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
