#pragma once
// The one ray traversal, over any tree of 2x2x2 nodes (internal to render/).
//
// A `Tree` describes a node at level l (cube of 2^(depth-l) voxels; level 0
// is the root, level depth-1 the 2x2x2 voxel groups) by an 8-bit child mask
// and hands out the reference of a present child:
//
//   using Ref = ...;                      // cheap to copy
//   int depth() const;
//   bool empty() const;
//   Ref root() const;
//   uint32_t mask(int level, Ref node) const;
//   Ref child(int level, Ref node, uint32_t mask, int octant) const;  // set bits only
//
// The traversal is stack-based and visits children front to back: in each
// node, the child the ray is in is found from the node's three mid-planes,
// and the ray moves on to the sibling across the child's nearest exit
// plane, or pops to the parent when that plane is the node's own face. An
// empty child is crossed in one step, whatever its size.
//
// Numerics. Every plane x = k (k an integer voxel coordinate) is met at the
// one time t(k) = (k - o) * (1 / d), computed the same way wherever it is
// used, so a child's exit plane and its parent's mid-plane agree exactly and
// the walk never leaves a gap or crosses a plane twice. Ties are decided by
// rule, not by rounding:
//   - planes met at the same time are crossed one at a time (lowest axis
//     first), so every step is to a face neighbour: a ray through an edge or
//     a corner visits the cubes that touch it there, for no length;
//   - where the ray starts on a plane (its origin, or the point where it
//     enters the grid), it is in the cell it goes into; later, a ray that is
//     exactly on a plane when it enters a cube is on the side it came from,
//     and crosses the plane next (that is the rule above);
//   - a ray with zero direction on an axis never crosses that axis's planes;
//     in the plane x = k it belongs to the cells [k, k+1).
// Rays parallel to an axis, rays that start inside the grid, and rays that
// graze faces and edges therefore see every voxel they touch, at any depth
// up to kMaxDepth, and no NaN arises (1/0 is never used: zero components
// are never asked for a plane time).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>

#include "core/voxel_set.h"
#include "render/trace.h"

namespace svodag::detail {

// The 8-bit mask of the non-zero bytes of a 64-bit word: the 2x2x2 groups
// of a 4x4x4 brick that hold a voxel (bit k of byte k, gathered by one
// multiplication whose partial products never overlap).
inline uint32_t nonZeroBytes(uint64_t brick) {
  uint64_t t = brick | brick >> 4;
  t |= t >> 2;
  t |= t >> 1;
  return uint32_t(((t & 0x0101010101010101ull) * 0x0102040810204080ull) >> 56);
}

template <class Tree>
RayHit traverse(const Tree& tree, const std::array<double, 3>& o, const std::array<double, 3>& d, double tMax) {
  using Ref = typename Tree::Ref;
  RayHit out;
  if (tree.empty()) return out;
  const int depth = tree.depth();
  const int64_t gridSize = int64_t{1} << depth;
  std::array<double, 3> inv{};
  for (int a = 0; a < 3; ++a) inv[a] = d[a] != 0 ? 1.0 / d[a] : 0.0;
  auto planeTime = [&](int a, int64_t k) { return (double(k) - o[a]) * inv[a]; };

  // Enter the grid's box [0, 2^depth]^3 (slabs; a zero component keeps the
  // ray inside or outside its slab for good).
  double t = 0, tExit = std::numeric_limits<double>::infinity();
  int axis = -1;  // the axis of the last plane crossed; -1: none yet
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0) {
      if (!(o[a] >= 0 && o[a] <= double(gridSize))) return out;
      continue;
    }
    double t0 = planeTime(a, 0), t1 = planeTime(a, gridSize);
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > t) t = t0, axis = a;
    tExit = std::min(tExit, t1);
  }
  if (!(t <= tExit) || t > tMax) return out;
  // A ray in the plane x = 2^depth belongs to the cell beyond the grid.
  for (int a = 0; a < 3; ++a)
    if (d[a] == 0 && o[a] == double(gridSize)) return out;

  struct Frame {
    Ref node;
    uint32_t mask;
    int octant;
    std::array<int64_t, 3> corner;
  };
  std::array<Frame, kMaxDepth> stack;
  bool starting = true;  // no plane crossed yet: ties go to the cell the ray goes into

  // The octant of a node (corner c, half size h) that the ray is in at time t.
  auto octantAt = [&](const std::array<int64_t, 3>& c, int64_t h) {
    int octant = 0;
    for (int a = 0; a < 3; ++a) {
      bool upper;
      if (d[a] == 0) {
        upper = o[a] >= double(c[a] + h);
      } else {
        const double tm = planeTime(a, c[a] + h);
        upper = d[a] > 0 ? (starting ? tm <= t : tm < t) : (starting ? tm > t : tm >= t);
      }
      octant |= int(upper) << a;
    }
    return octant;
  };

  int level = 0;
  stack[0] = {tree.root(), tree.mask(0, tree.root()), 0, {0, 0, 0}};
  int octant = octantAt(stack[0].corner, gridSize >> 1);
  // Each iteration enters a child or moves past one; the bound only guards
  // against a rounding loop (a ray crosses at most 3 * 2^depth voxels, and
  // each is reached through at most `depth` levels).
  const uint64_t maxSteps = uint64_t(3 * depth + 3) * uint64_t(3 * gridSize + 3);
  while (out.steps < maxSteps) {
    ++out.steps;
    Frame& f = stack[size_t(level)];
    const int64_t half = gridSize >> (level + 1);
    std::array<int64_t, 3> childCorner;
    for (int a = 0; a < 3; ++a) childCorner[a] = f.corner[a] + (octant >> a & 1) * half;
    if (f.mask >> octant & 1) {
      if (level == depth - 1) {  // a voxel
        out.hit = true;
        out.t = t;
        out.voxel = childCorner;
        out.axis = axis < 0 ? 0 : axis;
        out.normalSign = axis < 0 ? 0 : (d[size_t(axis)] > 0 ? -1 : 1);
        return out;
      }
      f.octant = octant;
      const Ref child = tree.child(level, f.node, f.mask, octant);
      ++level;
      stack[size_t(level)] = {child, tree.mask(level, child), 0, childCorner};
      octant = octantAt(childCorner, half >> 1);
      continue;
    }
    // Past the empty child: through the exit plane met first.
    double tNext = std::numeric_limits<double>::infinity();
    int exitAxis = -1;
    for (int a = 0; a < 3; ++a) {
      if (d[a] == 0) continue;
      const double ta = planeTime(a, d[a] > 0 ? childCorner[a] + half : childCorner[a]);
      if (ta < tNext) tNext = ta, exitAxis = a;
    }
    if (exitAxis < 0 || tNext > tMax) return out;
    t = std::max(t, tNext);
    axis = exitAxis;
    starting = false;
    // Up while the plane is also the face of the node: the same plane is
    // the node's nearest exit too (its other exits are no nearer).
    const int forward = d[size_t(exitAxis)] > 0 ? 1 : 0;  // the bit the octant moves to
    while ((octant >> exitAxis & 1) == forward) {
      if (level == 0) return out;  // out of the grid
      --level;
      octant = stack[size_t(level)].octant;
    }
    octant ^= 1 << exitAxis;
  }
  return out;
}

}  // namespace svodag::detail
