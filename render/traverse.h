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
//   uint32_t mask(int level, Ref node) const;  // bits 0-7; any above are the tree's own
//                                         // (it may return a wider unsigned type)
//   Ref child(int level, Ref node, uint32_t mask, int octant) const;  // set bits only
//   Ref childNoting(level, node, mask, octant, Mask* notes) const;  // optional: child(), free to
//                                         // change the tree's own bits of *notes, the node's
//                                         // mask on the walk's stack
//   uint64_t brick(Ref node) const;       // optional: the brick a level depth-2 Ref names
//                                         // (without it, the Ref is the brick's mask)
//   static uint32_t slab(Ref child);      // optional: the slab of a child 8 or more wide
//   (render/slab.h)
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
#include <immintrin.h>
#include <limits>
#include <utility>

#include "core/voxel_set.h"
#include "render/lanes.h"
#include "render/slab.h"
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

// One ray's walk, a step at a time: traverse() runs one to its end,
// traverseMany() interleaves several so that one's cache misses and long
// chains of arithmetic overlap another's.
//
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
// is one count of leading zeros. Every choice that depends on the ray's
// data (which axis is crossed next, which half of a node it is in, how far
// up it goes) is a selection, not a branch; the branches left are whether
// a child is there, and the ends.
template <class Tree>
class RayWalk {
 public:
  using Ref = typename Tree::Ref;
  using Mask = decltype(std::declval<const Tree&>().mask(0, std::declval<Ref>()));
  struct Node {
    Ref ref;
    Mask mask;
  };
  // stack[s]: the node on the path whose children are 2^s wide. Kept apart
  // from the walk, whose few scalars then stay in registers.
  using Stack = std::array<Node, kMaxDepth>;
  explicit RayWalk(Stack& stack) : stack_(stack) {}

  // A node where rays of one batch start (sharedStart() finds it): its real
  // corner (it is 2^(shift+1) wide), and the path from the root to it, path[s] for every
  // s >= shift being the node on it whose children are 2^s wide (the node
  // itself is path[shift]). shift < 0: none.
  struct SharedStart {
    int shift = -1;
    std::array<int64_t, 3> lo{};
    Stack path;
  };

  // Sets the ray up; false when it is over before any step (it misses the
  // box of the set voxels, or is no ray).
  //
  // With `shared`, a ray whose start point lies inside the shared node (by
  // a margin far above the rounding of its plane times) begins there, with
  // the path above it copied: the walk from the root would reach it in the
  // same state (every node on the path is present, and the start is on
  // one side of each of their mid-planes, whatever the rounding), only
  // after one step per level. Its hit is the same; its steps are fewer.
  // (WideWalk::prepare, render/traverse_wide.h, sets rays up four at a time
  // through the same formulas, render/lanes.h; only the choices are its
  // own, lane masks for these branches.)
  bool start(const Tree& tree, const VoxelBox& bounds, const std::array<double, 3>& o,
             const std::array<double, 3>& d, double tMax, double coneSlope, double tMin,
             const SharedStart* shared = nullptr, bool slabs = true) {
    result_ = RayHit{};
    retrace_ = false;
    // Slabs are for exact voxels: a cone stops at cubes that hold voxels,
    // touched or not.
    slabs_ = kSlabs && slabs && coneSlope == 0;
    if (tree.empty() || bounds.empty()) return false;
    depth_ = tree.depth();
    gridSize_ = int64_t{1} << depth_;
    // No time past the largest double counts: a ray whose plane times
    // overflow (a direction component barely above the subnormals, from far
    // away) stops where they do, a miss, instead of stepping at t = inf
    // where no tie rule means anything.
    tMax_ = timeLimit(tMax), coneSlope_ = coneSlope;
    // The walk runs in a mirrored grid where no direction is negative: x ->
    // 2^depth - x on each axis the ray runs backwards along. A cube stays
    // a cube of the same grid, its octant bit on that axis flips, and the
    // tie rules map onto the real ones exactly (the near side stays the
    // near side), so no step tests the direction's sign.
    flip_ = 0;
    std::array<double, 3> mo, inv{};
    std::array<bool, 3> moving;
    std::array<int64_t, 3> lo, hi;
    for (int a = 0; a < 3; ++a)
      if (!std::isfinite(o[a]) || !std::isfinite(d[a])) return false;  // no ray
    for (int a = 0; a < 3; ++a) {
      // A component too small to invert (subnormal) counts as zero: the ray
      // is parallel to those planes for as far as a double can tell.
      moving[a] = std::abs(d[a]) >= std::numeric_limits<double>::min();
      if (moving[a] && d[a] < 0) {
        flip_ |= 1 << a;
        mo[a] = double(gridSize_) - o[a];
        lo[a] = gridSize_ - bounds.hi[a], hi[a] = gridSize_ - bounds.lo[a];
      } else {
        mo[a] = o[a];
        lo[a] = bounds.lo[a], hi[a] = bounds.hi[a];
      }
      if (moving[a]) inv[a] = 1.0 / std::abs(d[a]);
    }
    if (!moving[0] && !moving[1] && !moving[2]) return false;  // no direction: no ray
    allMoving_ = moving[0] && moving[1] && moving[2];

    // Enter the box of the set voxels (slabs; a zero component keeps the
    // ray inside or outside its slab for good, and in the plane x = hi it
    // belongs to the cells beyond the box). Nothing outside the box is set,
    // so the walk may start where the ray enters it.
    t_ = 0;
    double tExit = std::numeric_limits<double>::infinity();
    axis_ = -1;  // the axis of the last plane crossed; -1: none yet
    for (int a = 0; a < 3; ++a) {
      if (!moving[a]) {
        if (!(mo[a] >= double(lo[a]) && mo[a] < double(hi[a]))) return false;
        continue;
      }
      const double t0 = detail::planeTime(double(lo[a]), mo[a], inv[a]),
                   t1 = detail::planeTime(double(hi[a]), mo[a], inv[a]);
      if (t0 > t_) t_ = t0, axis_ = a;
      tExit = std::min(tExit, t1);
    }
    skipped_ = tMin > t_;  // starting past where the ray enters the box
    if (skipped_) t_ = tMin, axis_ = -1;
    if (!(t_ <= tExit) || t_ > tMax_) return false;

    // planeTime(a, k), the time the ray meets the plane x_a = k, is
    // (k - origin) / |d|; on an axis the ray does not move along, the
    // origin is taken as -infinity, so every plane is met at +infinity
    // (never NaN, no 1/0), and the ray stays in the cells of its own
    // coordinate there.
    for (int a = 0; a < 3; ++a) {
      base_[a] = moving[a] ? mo[a] : -std::numeric_limits<double>::infinity();
      scale_[a] = moving[a] ? inv[a] : 1.0;
      fixedCell_[a] = moving[a] ? 0 : int64_t(std::floor(mo[a]));
      if constexpr (kSlabs) {
        origin_[a] = mo[a];
        speed_[a] = moving[a] ? std::abs(d[a]) : 0.0;
      }
    }
    if constexpr (kSlabs)
      slabMargin_ = detail::slabMargin(largestMagnitude(o), double(gridSize_)),
      reach_ = largestMagnitude(speed_);
    c_ = {0, 0, 0};
    shift_ = depth_ - 1;
    starting_ = true;
    stack_[size_t(shift_)] = {tree.root(), tree.mask(0, tree.root())};
    if (shared && shared->shift >= 0 && shared->shift < depth_ - 1) {
      const int64_t size = int64_t{2} << shared->shift;
      // Every level above the node is a child no smaller than it: no cone
      // may stop there, or the walk from the root would have.
      bool inside = !(coneSlope > 0 && double(size) <= coneSlope * t_);
      const double margin =
          detail::startMargin(largestMagnitude(o), t_, largestMagnitude(d), double(gridSize_));
      for (int a = 0; a < 3; ++a) {
        const double p = moving[a]
                             ? o[a] + t_ * d[a]
                             : o[a];  // where the walk has it (a subnormal component counts as 0)
        inside = inside && p >= double(shared->lo[a]) + margin &&
                 p <= double(shared->lo[a] + size) - margin;
      }
      if (inside) {
        for (int s = shared->shift; s < depth_; ++s) stack_[size_t(s)] = shared->path[size_t(s)];
        for (int a = 0; a < 3; ++a)
          c_[a] = flip_ >> a & 1 ? gridSize_ - size - shared->lo[a] : shared->lo[a];
        shift_ = shared->shift;
      }
    }
    // A ray crosses at most 3 * 2^depth voxels, each reached through at
    // most `depth` levels: the bound only guards against a rounding loop.
    maxSteps_ = stepLimit(depth_);
    if (allMoving_)
      pickChild<true>();
    else
      pickChild<false>();
    return true;
  }

  bool allMoving() const { return allMoving_; }

  static double largestMagnitude(const std::array<double, 3>& v) {
    return std::max({std::abs(v[0]), std::abs(v[1]), std::abs(v[2])});
  }
  // The limit on t that start() sets for every ray with limit tMax.
  static double timeLimit(double tMax) {
    return std::min(tMax, std::numeric_limits<double>::max());
  }
  // The bound on steps that start() sets for every ray in a grid of `depth`.
  static uint64_t stepLimit(int depth) {
    return uint64_t(3 * depth + 3) * uint64_t(3 * (int64_t{1} << depth) + 3);
  }

  // Every step to the walk's end, after a start() that returned true.
  [[gnu::always_inline]] void run(const Tree& tree) {
    if (allMoving_)
      while (step<true>(tree)) {
      }
    else
      while (step<false>(tree)) {
      }
  }
  // The walk hit before crossing any plane from tMin: tMin was no bound
  // for this ray after all (rounding of its plane times, for a ray grazing
  // the nearest cube), and it must be traced again from the start.
  bool retrace() const { return retrace_; }
  const RayHit& result() const { return result_; }
  // After a hit: the path to it, stack()[s] for s >= the hit cube's log2 size.
  const Stack& stack() const { return stack_; }

  // A hit on the cube `size` wide at mirrored corner c, entered through a
  // plane of `axis` (-1: none, the walk started in it) at time t, into
  // `hit` (its steps stay as counted).
  static void recordHit(RayHit& hit, const std::array<int64_t, 3>& c, int64_t size, int flip,
                        int axis, double t, int64_t gridSize) {
    hit.hit = true;
    hit.t = t;
    hit.cubeSize = size;
    for (int a = 0; a < 3; ++a)
      hit.voxel[size_t(a)] = flip >> a & 1 ? gridSize - size - c[size_t(a)] : c[size_t(a)];
    hit.axis = axis < 0 ? 0 : axis;
    hit.normalSign = axis < 0 ? 0 : (flip >> axis & 1 ? 1 : -1);
  }

  // One step: into a child, or past one. False when the walk is over.
  // kAllMoving: the ray moves along every axis (allMoving()).
  template <bool kAllMoving>
  [[gnu::always_inline]] bool step(
      const Tree& tree) {  // inlined into its loop, which then keeps the walk in registers
    if (result_.steps >= maxSteps_) return false;
    ++result_.steps;
    const int shift = shift_;
    const Node node = stack_[size_t(shift)];
    const int64_t c0 = c_[0], c1 = c_[1], c2 = c_[2];
    const int octant = int((c0 >> shift & 1) | (c1 >> shift & 1) << 1 | (c2 >> shift & 1) << 2) ^
                       flip_;  // real, not mirrored
    const int64_t half = int64_t{1} << shift;
    if (node.mask >> octant & 1) {
      // A voxel, or (with a cone) a non-empty cube no wider than the cone.
      if (shift == 0 || (coneSlope_ > 0 && double(half) <= coneSlope_ * t_)) {
        if (skipped_ && axis_ < 0) {
          retrace_ = true;
          return false;
        }
        recordHit(result_, c_, half, flip_, axis_, t_, gridSize_);
        return false;
      }
      const int level = depth_ - 1 - shift;
      Ref child;
      if constexpr (kNotes)
        child = tree.childNoting(level, node.ref, node.mask, octant, &stack_[size_t(shift)].mask);
      else
        child = tree.child(level, node.ref, node.mask, octant);
      if constexpr (kSlabs) {
        // A child 8 or more voxels wide whose voxels the ray passes by is
        // crossed like an empty one; where the ray meets their slab only
        // inside the child, the walk goes on from there (as from a tMin:
        // a hit before it crosses a plane is traced again without slabs,
        // which no conservative slab allows).
        if (shift >= kLeastSlabShift && slabs_) {
          const double from = slabEntry(Tree::slab(child), c0, c1, c2, half);
          if (!(from < kNoLimit)) return pass(c0, c1, c2, half);
          if (from > t_) t_ = from, axis_ = -1, skipped_ = true;
        }
      }
      shift_ = shift - 1;
      stack_[size_t(shift - 1)] = {child, tree.mask(level + 1, child)};
      pickChild<kAllMoving>();
      return true;
    }
    return pass(c0, c1, c2, half);
  }

 private:
  template <class>
  friend class WideWalk;  // render/traverse_wide.h: four walks in the lanes of vector registers

  // Past the cube `half` wide at mirrored corner c (empty, or its voxels
  // passed by). False when the walk is over.
  [[gnu::always_inline]] bool pass(int64_t c0, int64_t c1, int64_t c2, int64_t half) {
    // Past the empty cube: through its exit plane met first (ties: the
    // lowest axis first, so every step is to a face neighbour).
    const double e0 = planeTime(0, c0 + half), e1 = planeTime(1, c1 + half),
                 e2 = planeTime(2, c2 + half);
    // Chosen by arithmetic, not branches (the compiler branches on the
    // ternary form): which plane comes first is as good as random, and a
    // mispredicted branch costs more than the rest of the step.
    const double tNearXY = minOf(e0, e1);  // e1 < e0 ? e1 : e0
    const double tNext = minOf(tNearXY, e2);
    if (!(tNext <= tMax_)) return false;  // beyond the limit (or nowhere: no axis moves)
    const int64_t onZ = int64_t(e2 < tNearXY), onY = int64_t(e1 < e0) & (onZ ^ 1),
                  onX = (onZ | onY) ^ 1;
    const int64_t n0 = c0 + (half & -onX), n1 = c1 + (half & -onY), n2 = c2 + (half & -onZ);
    if ((n0 | n1 | n2) >> depth_) return false;  // out of the grid
    t_ = std::max(t_, tNext);
    axis_ = int(onY + 2 * onZ);
    starting_ = false;
    // The next cube is as wide as the highest bit in which its coordinate
    // and the empty cube's differ: the plane crossed is the mid-plane of
    // the node of that level (a node's own faces are its ancestors'
    // mid-planes), and the same plane is the nearest exit of every node in
    // between (their other exits are no nearer).
    const int up = 63 - std::countl_zero(uint64_t((c0 ^ n0) | (c1 ^ n1) | (c2 ^ n2)));
    const int64_t align = -(int64_t{1} << up);
    shift_ = up;
    c_ = {n0 & align, n1 & align, n2 & align};
    return true;
  }

  double planeTime(int a, int64_t k) const {
    return detail::planeTime(double(k), base_[size_t(a)], scale_[size_t(a)]);
  }

  // Trees whose nodes carry slabs (render/slab.h): Tree::slab(child).
  static constexpr bool kSlabs = requires(Ref ref) { Tree::slab(ref); };
  // Trees that note in a node's mask on the stack what finding a child
  // resolved, for its siblings (render/compact_tree.h): Tree::childNoting.
  static constexpr bool kNotes = requires(const Tree& tree, Ref ref, Mask mask) {
    tree.childNoting(0, ref, mask, 0, &mask);
  };

  // Where the ray, from t_ to where it leaves the cube `size` wide at
  // mirrored corner c, first comes within the margin of the slab `bits`
  // of that cube: t_ when it starts there, a time a little before it meets
  // the slab, or kNoLimit when it stays on one side (then it touches none
  // of the cube's voxels). The arithmetic is slabSpan's (render/lanes.h),
  // WideWalk's too.
  [[gnu::always_inline]] double slabEntry(uint32_t bits, int64_t c0, int64_t c1, int64_t c2,
                                          int64_t size) const {
    if (bits == kNoSlab) return t_;
    const Slab slab = decodeSlab(bits);
    const double tExit =
        minOf(minOf(planeTime(0, c0 + size), planeTime(1, c1 + size)), planeTime(2, c2 + size));
    const int64_t halfSize = size >> 1;
    const double centre[3] = {double(c0 + halfSize), double(c1 + halfSize), double(c2 + halfSize)};
    double mirrored[3];
    for (int a = 0; a < 3; ++a)
      mirrored[a] = flip_ >> a & 1 ? -slab.n[size_t(a)] : slab.n[size_t(a)];
    const double lift = (slab.n[0] + slab.n[1] + slab.n[2]) * 0.5;
    const SlabSpan<double> span = slabSpan(mirrored, lift, slab.lo, slab.hi, origin_, centre,
                                           speed_, double(size), t_, tExit, slabMargin_, reach_);
    if ((span.atEntry < span.lo && span.atExit < span.lo) ||
        (span.atEntry > span.hi && span.atExit > span.hi))
      return kNoLimit;
    if (!(span.atEntry < span.lo || span.atEntry > span.hi)) return t_;  // also NaN
    // It meets the nearer bound this long after t_, and no later than it
    // leaves the cube.
    const double ahead = slabAhead(span, span.atEntry < span.lo ? span.lo : span.hi);
    return ahead > 0 ? minOf(t_ + ahead, tExit) : t_;
  }

  // Into the child of the node with corner c whose children are 2^shift
  // wide, chosen by the node's mid-planes: on a mid-plane at the start the
  // ray is in the upper half, where it goes; later in the lower half, where
  // it comes from (and it crosses the plane next).
  template <bool kAllMoving>
  [[gnu::always_inline]] void pickChild() {
    const int shift = shift_;
    const int64_t half = int64_t{1} << shift;
    const double m0 = planeTime(0, c_[0] + half), m1 = planeTime(1, c_[1] + half),
                 m2 = planeTime(2, c_[2] + half);
    const double t = t_;
    const bool starting = starting_;
    bool u0 = (m0 < t) | (starting & (m0 == t)), u1 = (m1 < t) | (starting & (m1 == t)),
         u2 = (m2 < t) | (starting & (m2 == t));
    if constexpr (!kAllMoving) {
      u0 |= bool(fixedCell_[0] >> shift & 1), u1 |= bool(fixedCell_[1] >> shift & 1),
          u2 |= bool(fixedCell_[2] >> shift & 1);
    }
    c_[0] += int64_t(u0) << shift, c_[1] += int64_t(u1) << shift, c_[2] += int64_t(u2) << shift;
  }

  RayHit result_;
  bool retrace_ = false, skipped_ = false, starting_ = true, allMoving_ = true, slabs_ = false;
  int depth_ = 0, flip_ = 0, axis_ = -1, shift_ = 0;
  int64_t gridSize_ = 0;
  double t_ = 0, tMax_ = 0, coneSlope_ = 0;
  uint64_t maxSteps_ = 0;
  std::array<double, 3> base_{}, scale_{};
  // For the slabs: the mirrored origin, and |d| on the axes the ray moves
  // along (else 0).
  std::array<double, 3> origin_{}, speed_{};
  double slabMargin_ = 0, reach_ = 0;
  std::array<int64_t, 3> fixedCell_{},
      c_{};  // c_: the mirrored corner of the cube the walk is in, 2^shift_ wide
  Stack& stack_;
};

template <class Tree>
RayHit traverse(const Tree& tree, const VoxelBox& bounds, const std::array<double, 3>& o,
                const std::array<double, 3>& d, double tMax, double coneSlope, double tMin = 0,
                bool slabs = true) {
  typename RayWalk<Tree>::Stack stack;
  RayWalk<Tree> walk(stack);
  if (walk.start(tree, bounds, o, d, tMax, coneSlope, tMin, nullptr, slabs)) walk.run(tree);
  if (walk.retrace()) return traverse(tree, bounds, o, d, tMax, coneSlope, 0, false);
  return walk.result();
}

// The deepest node whose cube holds every point origin(i) + tMin *
// direction(i) (by the margin RayWalk::start asks for) and lies on a path of
// present nodes from the root: rays of a beam start near each other, and
// most of them can begin there instead of walking down to it. (A ray that
// starts elsewhere, where it enters the set voxels' box, is checked there
// and starts from the root.)
template <class Tree>
typename RayWalk<Tree>::SharedStart sharedStart(const Tree& tree, const RayBatch& rays,
                                                double tMin) {
  typename RayWalk<Tree>::SharedStart shared;
  if (tree.empty() || rays.size() == 0 || !(tMin >= 0) || !std::isfinite(tMin)) return shared;
  std::array<double, 3> lo, hi;
  lo.fill(std::numeric_limits<double>::infinity()),
      hi.fill(-std::numeric_limits<double>::infinity());
  double reach = 0,
         far = 0;  // the largest direction component and origin coordinate, for the margin
  for (size_t i = 0; i < rays.size(); ++i) {
    const std::array<double, 3>& o = rays.origin(i);
    const std::array<double, 3>& d = rays.direction(i);
    for (int a = 0; a < 3; ++a) {
      const double p = o[a] + tMin * d[a];
      lo[a] = std::min(lo[a], p), hi[a] = std::max(hi[a], p);
    }
    reach = std::max(reach, RayWalk<Tree>::largestMagnitude(d));
    far = std::max(far, RayWalk<Tree>::largestMagnitude(o));
  }
  const int depth = tree.depth();
  const int64_t gridSize = int64_t{1} << depth;
  // Twice the margin of RayWalk::start, so that a ray there passes its test.
  const double margin = 2 * startMargin(far, tMin, reach, double(gridSize));
  for (int a = 0; a < 3; ++a) {
    lo[a] -= margin, hi[a] += margin;
    if (!(lo[a] >= 0 && hi[a] < double(gridSize))) return shared;  // also: no finite start point
  }
  auto ref = tree.root();
  std::array<int64_t, 3> corner{0, 0, 0};
  for (int shift = depth - 1; shift >= 0; --shift) {
    const auto mask = tree.mask(depth - 1 - shift, ref);
    shared.path[size_t(shift)] = {ref, mask};
    shared.shift = shift;
    shared.lo = corner;
    if (shift == 0) break;
    // Into the child that holds the whole box, if one does and is there.
    int octant = 0;
    bool holds = true;
    for (int a = 0; a < 3; ++a) {
      const double mid = double(corner[a] + (int64_t{1} << shift));
      if (lo[a] >= mid)
        octant |= 1 << a;
      else
        holds = holds && hi[a] < mid;
    }
    if (!holds || !(mask >> octant & 1)) break;
    ref = tree.child(depth - 1 - shift, ref, mask, octant);
    for (int a = 0; a < 3; ++a) corner[a] += (octant >> a & 1) << shift;
  }
  return shared;
}

// What traverseMany does with each hit and the walk's path to it: nothing.
struct NoHitHook {
  template <class Stack>
  void operator()(const Stack&, RayHit&) const {}
};

// The rays of a batch, all with the same tMax, cone and tMin, into
// hits[i]: the same hits as traverse() ray by ray (in fewer steps: those
// that start in sharedStart's node begin there), with kWays walks
// interleaved a step at a time. onHit(stack, hit) sees each hit with the
// path its walk took (not a ray traced again from the start: its walk's
// stack is gone).
template <class Tree, int kWays, class OnHit = NoHitHook>
void traverseMany(const Tree& tree, const VoxelBox& bounds, const RayBatch& rays, double tMax,
                  double coneSlope, double tMin, RayHit* hits, const OnHit& onHit = {}) {
  const auto shared = sharedStart(tree, rays, tMin);
  const size_t count = rays.size();
  std::array<typename RayWalk<Tree>::Stack, kWays> stacks;
  auto walks = [&]<size_t... w>(std::index_sequence<w...>) {
    return std::array<RayWalk<Tree>, kWays>{RayWalk<Tree>(stacks[w])...};
  }
  (std::make_index_sequence<kWays>{});
  auto finish = [&](RayWalk<Tree>& walk, size_t i) {
    if (walk.retrace()) {
      hits[i] =
          traverse(tree, bounds, rays.origin(i), rays.direction(i), tMax, coneSlope, 0, false);
      return;
    }
    hits[i] = walk.result();
    if (hits[i].hit) onHit(walk.stack(), hits[i]);
  };
  if constexpr (kWays == 1) {
    // One at a time: the walk's scalars stay in registers.
    RayWalk<Tree>& walk = walks[0];
    for (size_t i = 0; i < count; ++i) {
      if (walk.start(tree, bounds, rays.origin(i), rays.direction(i), tMax, coneSlope, tMin,
                     &shared))
        walk.run(tree);
      finish(walk, i);
    }
    return;
  }
  std::array<size_t, kWays> ray{};
  std::array<bool, kWays> busy{};
  size_t next = 0;
  // The next ray that needs steps into walk w; false when none is left.
  // Rays that stop parallel to an axis are rare: they are traced alone.
  auto begin = [&](int w) {
    RayWalk<Tree>& walk = walks[size_t(w)];
    while (next < count) {
      const size_t i = next++;
      ray[size_t(w)] = i;
      if (!walk.start(tree, bounds, rays.origin(i), rays.direction(i), tMax, coneSlope, tMin,
                      &shared)) {
        finish(walk, i);
      } else if (!walk.allMoving()) {
        walk.run(tree);
        finish(walk, i);
      } else {
        return true;
      }
    }
    return false;
  };
  int running = 0;
  for (int w = 0; w < kWays; ++w) running += busy[size_t(w)] = begin(w);
  while (running > 0) {
    for (int w = 0; w < kWays; ++w) {
      if (!busy[size_t(w)] || walks[size_t(w)].template step<true>(tree)) continue;
      finish(walks[size_t(w)], ray[size_t(w)]);
      if (!(busy[size_t(w)] = begin(w))) --running;
    }
  }
}

// beamStart's pyramid: its apex, and for each side plane i the offsets of
// the farthest corner of a child (octant) from its parent's corner along
// the plane's normal, per unit of the child's width, and the margin.
struct Pyramid {
  const std::array<double, 3>& apex;
  const std::array<std::array<double, 8>, 4>& offset;
  const std::array<double, 4>& margin;
};
// Squared distance from p to the cube [lo, lo + size) along one axis,
// added to sum: the one formula of beamStart, for one child or four
// (render/lanes.h).
template <class D>
[[gnu::always_inline]] inline D addGapSquared(D sum, D p, D lo, D hi) {
  const D gap = maxOf(maxOf(lo - p, p - hi), splat<D>(0.0));
  return sum + gap * gap;
}
// Whether a child `width` wide lies outside a side plane of the pyramid by
// more than the margin (its farthest corner's value below -margin), for
// one child or four: a bool, or a mask in each lane.
template <class D>
[[gnu::always_inline]] inline auto outsideSidePlane(D nodeValue, D width, D offset, D margin) {
  return nodeValue + width * offset < -margin;
}
// The children (a bit per octant) of the node with corner q, their cubes
// `half` wide, that are not outside a side plane of the pyramid
// (nodeValue[i]: plane i's value at q), and each one's squared distance
// from the apex.
inline uint32_t childrenInPyramid(const Pyramid& p, const std::array<double, 4>& nodeValue,
                                  const std::array<int64_t, 3>& q, int64_t half,
                                  std::array<double, 8>& distances) {
  uint32_t inside = 0;
  for (int octant = 0; octant < 8; ++octant) {
    bool out = false;
    for (int i = 0; i < 4; ++i)
      out |= outsideSidePlane(nodeValue[size_t(i)], double(half),
                              p.offset[size_t(i)][size_t(octant)], p.margin[size_t(i)]);
    inside |= uint32_t(!out) << octant;
    double sum = 0;
    for (int a = 0; a < 3; ++a) {
      const int64_t lo = q[size_t(a)] + (octant >> a & 1) * half;
      sum = addGapSquared(sum, p.apex[size_t(a)], double(lo), double(lo + half));
    }
    distances[size_t(octant)] = sum;
  }
  return inside;
}
// The same, for octants 0-3 and 4-7 in AVX2 lanes.
[[gnu::target("avx2")]] inline uint32_t childrenInPyramidInLanes(
    const Pyramid& p, const std::array<double, 4>& nodeValue, const std::array<int64_t, 3>& q,
    int64_t half, std::array<double, 8>& distances) {
  const __m256d width = _mm256_set1_pd(double(half)), zero = _mm256_setzero_pd();
  __m256i out[2] = {_mm256_setzero_si256(), _mm256_setzero_si256()};
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 2; ++k)
      out[k] |= __m256i(outsideSidePlane(_mm256_set1_pd(nodeValue[size_t(i)]), width,
                                         _mm256_loadu_pd(&p.offset[size_t(i)][size_t(4 * k)]),
                                         _mm256_set1_pd(p.margin[size_t(i)])));
  // Octant bits on x and y within each half; z is the half.
  const __m256d onX = _mm256_setr_pd(0, 1, 0, 1), onY = _mm256_setr_pd(0, 0, 1, 1);
  for (int k = 0; k < 2; ++k) {
    const __m256d bit[3] = {onX, onY, _mm256_set1_pd(double(k))};
    __m256d sum = zero;
    for (int a = 0; a < 3; ++a) {
      // lo = q + bit * half, exact in a double as in the int64 (both far
      // below 2^53).
      const __m256d lo =
          _mm256_add_pd(_mm256_set1_pd(double(q[size_t(a)])), _mm256_mul_pd(bit[a], width));
      const __m256d hi = _mm256_add_pd(lo, width);
      const __m256d apex = _mm256_set1_pd(p.apex[size_t(a)]);
      sum = addGapSquared(sum, apex, lo, hi);
    }
    _mm256_storeu_pd(&distances[size_t(4 * k)], sum);
  }
  return uint32_t(~(_mm256_movemask_pd(_mm256_castsi256_pd(out[0])) |
                    _mm256_movemask_pd(_mm256_castsi256_pd(out[1])) << 4)) &
         0xff;
}

// A lower bound on the distance from `o` to every set voxel in the pyramid
// with apex `o` spanned by the four directions `corner` (in order around
// it): the least distance to a non-empty cube of `cellSize` voxels (a power
// of two) that meets the pyramid, or infinity when none does. The walk goes
// down only through non-empty nodes that meet the pyramid and are nearer
// than the best cube so far, nearest first. With `lanes` (the processor has
// AVX2) a node's eight children are tested in vector lanes, to the same
// bits.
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
                 const std::array<std::array<double, 3>, 4>& corner, int64_t cellSize,
                 bool lanes = false) {
  constexpr double kNone = std::numeric_limits<double>::infinity();
  if (tree.empty() || bounds.empty()) return kNone;
  using Ref = typename Tree::Ref;
  using V = std::array<double, 3>;
  auto cross = [](const V& a, const V& b) {
    return V{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
  };
  const V axisDir = {corner[0][0] + corner[1][0] + corner[2][0] + corner[3][0],
                     corner[0][1] + corner[1][1] + corner[2][1] + corner[3][1],
                     corner[0][2] + corner[1][2] + corner[2][2] + corner[3][2]};
  std::array<V, 4> normal;
  for (int i = 0; i < 4; ++i) {
    normal[size_t(i)] = cross(corner[size_t(i)], corner[size_t((i + 1) % 4)]);
    V& n = normal[size_t(i)];
    if (n[0] * axisDir[0] + n[1] * axisDir[1] + n[2] * axisDir[2] < 0) n = {-n[0], -n[1], -n[2]};
  }
  const int depth = tree.depth();
  const int64_t gridSize = int64_t{1} << depth;
  // A cube lies outside side plane i when n_i . (p - o) < 0 at its corner
  // p farthest along n_i. For the children (2^s wide) of a node with corner
  // q, that corner is q + 2^s (bit_a(octant) + [n_a > 0]) on each axis, so
  // the test is n_i . (q - o) + 2^s * offset[i][octant], with the offsets
  // worked out once per beam. The margin bounds the rounding of either form
  // far from above: 1e-9 of the largest term, where a double's rounding is
  // 1e-16 of it.
  std::array<std::array<double, 8>, 4> offset;
  std::array<double, 4> margin;
  const double extent =
      std::max({std::abs(o[0]), std::abs(o[1]), std::abs(o[2])}) + 2 * double(gridSize) + 1;
  for (int i = 0; i < 4; ++i) {
    const V& n = normal[size_t(i)];
    for (int octant = 0; octant < 8; ++octant) {
      double sum = 0;
      for (int a = 0; a < 3; ++a)
        sum += n[size_t(a)] * double((octant >> a & 1) + (n[size_t(a)] > 0 ? 1 : 0));
      offset[size_t(i)][size_t(octant)] = sum;
    }
    margin[size_t(i)] = 1e-9 * (std::abs(n[0]) + std::abs(n[1]) + std::abs(n[2])) * extent;
  }
  const Pyramid pyramid{o, offset, margin};
  auto planeValue = [&](int i, const std::array<int64_t, 3>& q) {
    const V& n = normal[size_t(i)];
    return n[0] * (double(q[0]) - o[0]) + n[1] * (double(q[1]) - o[1]) +
           n[2] * (double(q[2]) - o[2]);
  };
  // Squared distance from o to the cube [lo, lo + size).
  auto distanceSquared = [&](const std::array<int64_t, 3>& lo, int64_t size) {
    double sum = 0;
    for (int a = 0; a < 3; ++a)
      sum = addGapSquared(sum, o[size_t(a)], double(lo[size_t(a)]), double(lo[size_t(a)] + size));
    return sum;
  };
  struct Node {
    Ref ref;
    int level;
    std::array<int64_t, 3> corner;
    double distanceSquared;
  };
  // Depth-first, nearest child last onto the stack; at most 7 waiting
  // siblings per level.
  std::array<Node, 8 * kMaxDepth> stack;
  size_t top = 0;
  const std::array<int64_t, 3> origin{0, 0, 0};
  for (int i = 0; i < 4; ++i)  // the root: its far corner is as octant 0's at twice the size
    if (planeValue(i, origin) + double(gridSize) * offset[size_t(i)][0] < -margin[size_t(i)])
      return kNone;
  stack[top++] = {tree.root(), 0, origin, distanceSquared(origin, gridSize)};
  double best = kNone;  // squared
  while (top > 0) {
    const Node node = stack[--top];
    if (node.distanceSquared >= best) continue;
    const int64_t half = gridSize >> (node.level + 1);
    const uint32_t mask = tree.mask(node.level, node.ref);
    std::array<double, 4> nodeValue;
    for (int i = 0; i < 4; ++i) nodeValue[size_t(i)] = planeValue(i, node.corner);
    // The children inside the pyramid, and their distances.
    std::array<double, 8> distances;
    const uint32_t inside =
        lanes ? childrenInPyramidInLanes(pyramid, nodeValue, node.corner, half, distances)
              : childrenInPyramid(pyramid, nodeValue, node.corner, half, distances);
    std::array<Node, 8> children;
    int count = 0;
    for (uint32_t left = inside & mask; left != 0; left &= left - 1) {
      const int octant = std::countr_zero(left);
      std::array<int64_t, 3> c;
      for (int a = 0; a < 3; ++a) c[size_t(a)] = node.corner[size_t(a)] + (octant >> a & 1) * half;
      const double dist = distances[size_t(octant)];
      if (dist >= best) continue;
      if (half <= cellSize || node.level + 1 == depth) {
        best = dist;
        continue;
      }
      children[size_t(count++)] = {tree.child(node.level, node.ref, mask, octant), node.level + 1,
                                   c, dist};
    }
    // Farthest first onto the stack, so the nearest is taken next (an
    // insertion sort: at most eight).
    for (int i = 1; i < count; ++i)
      for (int k = i;
           k > 0 && children[size_t(k - 1)].distanceSquared < children[size_t(k)].distanceSquared;
           --k)
        std::swap(children[size_t(k - 1)], children[size_t(k)]);
    for (int i = 0; i < count; ++i) stack[top++] = children[size_t(i)];
  }
  // Rounded down by far more than the rounding of the traversal's plane
  // times (a few ulps of the coordinates, divided by the direction).
  return best == kNone ? kNone : std::max(0.0, std::sqrt(best) * (1 - 1e-7) - 1e-3);
}

}  // namespace svodag::detail
