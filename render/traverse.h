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
#include <bit>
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

// With tMin > 0 the walk starts at t = tMin, in the cells the ray goes into
// there. That gives the same hits as from t = 0 when no set voxel lies
// within tMin of the origin (beamStart below gives such a bound): the only
// cells a ray visits differently are those it would touch exactly at tMin
// and leave at once, and a set voxel there would lie within tMin.
//
// The walk's state is the (mirrored) integer corner of the cube it is in
// and that cube's size, plus the nodes above it. Every time is computed
// from the corner when it is needed (planeTime is the one formula), so the
// nodes on the stack keep only their reference and mask; moving on is a
// few additions, and going up to the node whose mid-plane the exit plane is
// is one count of leading zeros, without a branch.
template <class Tree>
RayHit traverse(const Tree& tree, const VoxelBox& bounds, const std::array<double, 3>& o, const std::array<double, 3>& d, double tMax,
                double coneSlope, double tMin = 0) {
  using Ref = typename Tree::Ref;
  RayHit out;
  if (tree.empty() || bounds.empty()) return out;
  const int depth = tree.depth();
  const int64_t gridSize = int64_t{1} << depth;
  // The walk runs in a mirrored grid where no direction is negative: x ->
  // 2^depth - x on each axis the ray runs backwards along. A cube stays a
  // cube of the same grid, its octant bit on that axis flips, and the tie
  // rules below map onto the real ones exactly (the near side stays the
  // near side), so no step tests the direction's sign.
  int flip = 0;  // axes mirrored, as an octant mask
  std::array<double, 3> mo, inv{};
  std::array<bool, 3> moving;
  std::array<int64_t, 3> lo, hi;
  for (int a = 0; a < 3; ++a)
    if (!std::isfinite(o[a]) || !std::isfinite(d[a])) return out;  // no ray
  for (int a = 0; a < 3; ++a) {
    // A component too small to invert (subnormal) counts as zero: the ray
    // is parallel to those planes for as far as a double can tell.
    moving[a] = std::abs(d[a]) >= std::numeric_limits<double>::min();
    if (moving[a] && d[a] < 0) {
      flip |= 1 << a;
      mo[a] = double(gridSize) - o[a];
      lo[a] = gridSize - bounds.hi[a], hi[a] = gridSize - bounds.lo[a];
    } else {
      mo[a] = o[a];
      lo[a] = bounds.lo[a], hi[a] = bounds.hi[a];
    }
    if (moving[a]) inv[a] = 1.0 / std::abs(d[a]);
  }
  if (!moving[0] && !moving[1] && !moving[2]) return out;  // no direction: no ray

  // Enter the box of the set voxels (slabs; a zero component keeps the ray
  // inside or outside its slab for good, and in the plane x = hi it belongs
  // to the cells beyond the box). Nothing outside the box is set, so the
  // walk may start where the ray enters it.
  double t = 0, tExit = std::numeric_limits<double>::infinity();
  int axis = -1;  // the axis of the last plane crossed; -1: none yet
  for (int a = 0; a < 3; ++a) {
    if (!moving[a]) {
      if (!(mo[a] >= double(lo[a]) && mo[a] < double(hi[a]))) return out;
      continue;
    }
    const double t0 = (double(lo[a]) - mo[a]) * inv[a], t1 = (double(hi[a]) - mo[a]) * inv[a];
    if (t0 > t) t = t0, axis = a;
    tExit = std::min(tExit, t1);
  }
  const bool skipped = tMin > t;  // starting past where the ray enters the box
  if (skipped) t = tMin, axis = -1;
  if (!(t <= tExit) || t > tMax) return out;

  // planeTime(a, k), the time the ray meets the plane x_a = k, is
  // (k - origin) / |d|; on an axis the ray does not move along, the origin
  // is taken as -infinity, so every plane is met at +infinity (never NaN,
  // no 1/0), and the ray stays in the cells of its own coordinate there.
  std::array<double, 3> base, scale;
  std::array<int64_t, 3> fixedCell;
  for (int a = 0; a < 3; ++a) {
    base[a] = moving[a] ? mo[a] : -std::numeric_limits<double>::infinity();
    scale[a] = moving[a] ? inv[a] : 1.0;
    fixedCell[a] = moving[a] ? 0 : int64_t(std::floor(mo[a]));
  }

  // The walk, compiled twice: rays that move along every axis (nearly all)
  // need no fixed coordinates. Everything in the loop is a scalar, so it
  // stays in registers, and every choice that depends on the ray's data
  // (which axis is crossed next, which half of a node it is in, how far up
  // it goes) is a selection, not a branch; the branches left are whether a
  // child is there, and the ends.
  auto walk = [&]<bool kAllMoving>() -> RayHit {
    const double b0 = base[0], b1 = base[1], b2 = base[2], s0 = scale[0], s1 = scale[1], s2 = scale[2];
    auto planeTime = [](int64_t k, double b, double s) { return (double(k) - b) * s; };
    // The cube the ray is in: its mirrored corner (c0, c1, c2) and size
    // 2^shift, in the node stack[shift] (at level depth - 1 - shift).
    int64_t c0 = 0, c1 = 0, c2 = 0;
    int shift = depth - 1;
    bool starting = true;  // no plane crossed yet
    // Into the child of the node with corner c whose children are 2^shift
    // wide, chosen by the node's mid-planes: on a mid-plane at the start the
    // ray is in the upper half, where it goes; later in the lower half,
    // where it comes from (and it crosses the plane next).
    auto pickChild = [&] {
      const int64_t half = int64_t{1} << shift;
      const double m0 = planeTime(c0 + half, b0, s0), m1 = planeTime(c1 + half, b1, s1), m2 = planeTime(c2 + half, b2, s2);
      bool u0 = (m0 < t) | (starting & (m0 == t)), u1 = (m1 < t) | (starting & (m1 == t)), u2 = (m2 < t) | (starting & (m2 == t));
      if constexpr (!kAllMoving) {
        u0 |= bool(fixedCell[0] >> shift & 1), u1 |= bool(fixedCell[1] >> shift & 1), u2 |= bool(fixedCell[2] >> shift & 1);
      }
      c0 += int64_t(u0) << shift, c1 += int64_t(u1) << shift, c2 += int64_t(u2) << shift;
    };
    struct Node {
      Ref ref;
      uint32_t mask;
    };
    std::array<Node, kMaxDepth> stack;
    stack[size_t(shift)] = {tree.root(), tree.mask(0, tree.root())};
    pickChild();
    RayHit result;
    // Each iteration enters a child or moves past one; the bound only
    // guards against a rounding loop (a ray crosses at most 3 * 2^depth
    // voxels, and each is reached through at most `depth` levels).
    const uint64_t maxSteps = uint64_t(3 * depth + 3) * uint64_t(3 * gridSize + 3);
    while (result.steps < maxSteps) {
      ++result.steps;
      const Node node = stack[size_t(shift)];
      const int octant = int((c0 >> shift & 1) | (c1 >> shift & 1) << 1 | (c2 >> shift & 1) << 2) ^ flip;  // real, not mirrored
      const int64_t half = int64_t{1} << shift;
      if (node.mask >> octant & 1) {
        // A voxel, or (with a cone) a non-empty cube no wider than the cone.
        if (shift == 0 || (coneSlope > 0 && double(half) <= coneSlope * t)) {
          // A hit before any plane is crossed from tMin means tMin was no
          // bound for this ray after all (rounding of its plane times, for
          // a ray grazing the nearest cube): trace it again from the start.
          if (skipped && axis < 0) return traverse(tree, bounds, o, d, tMax, coneSlope, 0);
          result.hit = true;
          result.t = t;
          result.cubeSize = half;
          const std::array<int64_t, 3> c = {c0, c1, c2};
          for (int a = 0; a < 3; ++a) result.voxel[a] = flip >> a & 1 ? gridSize - half - c[a] : c[a];
          result.axis = axis < 0 ? 0 : axis;
          result.normalSign = axis < 0 ? 0 : (flip >> axis & 1 ? 1 : -1);
          return result;
        }
        const int level = depth - 1 - shift;
        const Ref child = tree.child(level, node.ref, node.mask, octant);
        --shift;
        stack[size_t(shift)] = {child, tree.mask(level + 1, child)};
        pickChild();
        continue;
      }
      // Past the empty cube: through its exit plane met first (ties: the
      // lowest axis first, so every step is to a face neighbour).
      const double e0 = planeTime(c0 + half, b0, s0), e1 = planeTime(c1 + half, b1, s1), e2 = planeTime(c2 + half, b2, s2);
      const bool yFirst = e1 < e0;
      const double tNearXY = yFirst ? e1 : e0;
      const bool zFirst = e2 < tNearXY;
      const double tNext = zFirst ? e2 : tNearXY;
      if (!(tNext <= tMax)) return result;  // beyond the limit (or nowhere: no axis moves)
      const bool onX = !zFirst & !yFirst, onY = !zFirst & yFirst;
      const int64_t n0 = c0 + (onX ? half : 0), n1 = c1 + (onY ? half : 0), n2 = c2 + (zFirst ? half : 0);
      if ((n0 | n1 | n2) >> depth) return result;  // out of the grid
      t = std::max(t, tNext);
      axis = zFirst ? 2 : int(yFirst);
      starting = false;
      // The next cube is as wide as the highest bit in which its coordinate
      // and the empty cube's differ: the plane crossed is the mid-plane of
      // the node of that level (a node's own faces are its ancestors'
      // mid-planes), and the same plane is the nearest exit of every node
      // in between (their other exits are no nearer).
      shift = 63 - std::countl_zero(uint64_t((c0 ^ n0) | (c1 ^ n1) | (c2 ^ n2)));
      const int64_t align = -(int64_t{1} << shift);
      c0 = n0 & align, c1 = n1 & align, c2 = n2 & align;
    }
    return result;
  };
  return moving[0] && moving[1] && moving[2] ? walk.template operator()<true>() : walk.template operator()<false>();
}

// A lower bound on the distance from `o` to every set voxel in the pyramid
// with apex `o` spanned by the four directions `corner` (in order around
// it): the least distance to a non-empty cube of `cellSize` voxels (a power
// of two) that meets the pyramid, or infinity when none does. The walk goes
// down only through non-empty nodes that meet the pyramid and are nearer
// than the best cube so far, nearest first.
//
// Rigour: a cube is dropped only when all of it lies outside one of the
// pyramid's side planes by more than a margin far above the rounding of the
// plane test, and the distance is rounded down (relative 1e-7 and 1e-3
// voxel); the caller widens the pyramid by half a pixel, far more than the
// rounding of its rays' directions. Should a ray's computed plane times
// still put a voxel before the bound (a ray grazing the nearest cube's edge
// at a pathological angle), traverse() sees it hit at its very start and
// traces that ray again from 0.
template <class Tree>
double beamStart(const Tree& tree, const VoxelBox& bounds, const std::array<double, 3>& o,
                 const std::array<std::array<double, 3>, 4>& corner, int64_t cellSize) {
  constexpr double kNone = std::numeric_limits<double>::infinity();
  if (tree.empty() || bounds.empty()) return kNone;
  using Ref = typename Tree::Ref;
  using V = std::array<double, 3>;
  auto cross = [](const V& a, const V& b) { return V{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]}; };
  const V axisDir = {corner[0][0] + corner[1][0] + corner[2][0] + corner[3][0], corner[0][1] + corner[1][1] + corner[2][1] + corner[3][1],
                     corner[0][2] + corner[1][2] + corner[2][2] + corner[3][2]};
  std::array<V, 4> normal;
  for (int i = 0; i < 4; ++i) {
    normal[size_t(i)] = cross(corner[size_t(i)], corner[size_t((i + 1) % 4)]);
    V& n = normal[size_t(i)];
    if (n[0] * axisDir[0] + n[1] * axisDir[1] + n[2] * axisDir[2] < 0) n = {-n[0], -n[1], -n[2]};
  }
  const int depth = tree.depth();
  const int64_t gridSize = int64_t{1} << depth;
  // The cube [lo, lo + size): outside the pyramid, or its distance from o.
  auto outside = [&](const std::array<int64_t, 3>& lo, int64_t size) {
    for (const V& n : normal) {
      double best = 0, scale = 0;  // n . (p - o) at the cube's corner farthest along n
      for (int a = 0; a < 3; ++a) {
        const double p = double(lo[size_t(a)] + (n[size_t(a)] > 0 ? size : 0)) - o[size_t(a)];
        best += n[size_t(a)] * p;
        scale += std::abs(n[size_t(a)]) * (std::abs(p) + 1);
      }
      if (best < -1e-9 * scale) return true;
    }
    return false;
  };
  auto distance = [&](const std::array<int64_t, 3>& lo, int64_t size) {
    double sum = 0;
    for (int a = 0; a < 3; ++a) {
      const double below = double(lo[size_t(a)]) - o[size_t(a)], above = o[size_t(a)] - double(lo[size_t(a)] + size);
      const double gap = std::max({below, above, 0.0});
      sum += gap * gap;
    }
    // Rounded down by far more than the rounding of the traversal's plane
    // times (a few ulps of the coordinates, divided by the direction).
    return std::max(0.0, std::sqrt(sum) * (1 - 1e-7) - 1e-3);
  };
  struct Node {
    Ref ref;
    int level;
    std::array<int64_t, 3> corner;
    double distance;
  };
  // Depth-first, nearest child last onto the stack; at most 7 waiting
  // siblings per level.
  std::array<Node, 8 * kMaxDepth> stack;
  size_t top = 0;
  const std::array<int64_t, 3> origin{0, 0, 0};
  if (outside(origin, gridSize)) return kNone;
  stack[top++] = {tree.root(), 0, origin, distance(origin, gridSize)};
  double best = kNone;
  while (top > 0) {
    const Node node = stack[--top];
    if (node.distance >= best) continue;
    const int64_t half = gridSize >> (node.level + 1);
    const uint32_t mask = tree.mask(node.level, node.ref);
    std::array<Node, 8> children;
    int count = 0;
    for (int octant = 0; octant < 8; ++octant) {
      if (!(mask >> octant & 1)) continue;
      std::array<int64_t, 3> c;
      for (int a = 0; a < 3; ++a) c[size_t(a)] = node.corner[size_t(a)] + (octant >> a & 1) * half;
      if (outside(c, half)) continue;
      const double dist = distance(c, half);
      if (dist >= best) continue;
      if (half <= cellSize || node.level + 1 == depth) {
        best = dist;
        continue;
      }
      children[size_t(count++)] = {tree.child(node.level, node.ref, mask, octant), node.level + 1, c, dist};
    }
    // Farthest first onto the stack, so the nearest is taken next (an
    // insertion sort: at most eight).
    for (int i = 1; i < count; ++i)
      for (int k = i; k > 0 && children[size_t(k - 1)].distance < children[size_t(k)].distance; --k)
        std::swap(children[size_t(k - 1)], children[size_t(k)]);
    for (int i = 0; i < count; ++i) stack[top++] = children[size_t(i)];
  }
  return best;
}

}  // namespace svodag::detail
