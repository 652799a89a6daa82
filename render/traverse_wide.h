#pragma once
// Four ray walks at once in the lanes of AVX2 registers (internal to
// render/; only trace.cpp includes this, and calls it where the processor
// has AVX2).
//
// The walk is RayWalk's, step for step: the same plane times (the same
// subtraction and multiplication, in the same order, never fused), the same
// tie rules, the same count of steps, so every hit is the scalar walk's to
// the bit. What changes is how a step is taken: each lane's step is
// computed both ways, into the child and past it, and the lane keeps the
// one its mask bit asks for. The scalar walk branches on that bit, which is
// as good as random, and pays a mispredicted branch on many of its steps;
// here there is no branch on it, and four rays share the instructions.
//
// What is shared and what is not. The set-up (prepare) computes through
// render/lanes.h's templates, the scalar walk's own formulas over __m256d.
// The step and its slab test (step, slabEntry) are written out in
// intrinsics, the formulas of lanes.h's planeTime, minOf, slabPlanes and
// slabSpan operation for operation: through the templates GCC made this
// loop 5% larger and the walk 12-15% slower in CPU time (docs/tracing.md,
// "One definition of the walks' arithmetic"). trace_test and slab_test
// hold the two walks to the same hits and steps; lanes_test the templates
// to the same bits in lanes as alone. The step functions themselves stay
// two: RayWalk walks any tree (every encoding, cones, rays parallel to an
// axis) a ray at a time in registers; this one reads the tracing layout's
// blocks directly and keeps its lanes' stacks in memory.
//
// The tree is the tracing layout's (TracingDagTree in trace.cpp): Ref is
// the child's block index shifted over its 8-bit mask, a level above the
// bricks the brick itself, and below that the 2x2x2 group's byte; entries()
// gives the blocks. Rays with a cone are not walked here (the caller sees
// to it). Rays are set up four at a time (prepare(): RayWalk::start's
// formulas, in the node the batch shares where it can); the rare ray that
// does not move along all three axes is walked alone by RayWalk.
#include <immintrin.h>

#include <array>
#include <cstdint>

#include "render/lanes.h"
#include "render/traverse.h"

namespace svodag::detail {

#define SVODAG_AVX2 [[gnu::target("avx2")]]

template <class Tree>
class WideWalk {
 public:
  static constexpr int kLanes = 4;
  static constexpr int kGroups = 4;  // groups of lanes stepped in turns, so that one's loads overlap the others' work
  static constexpr size_t kRaysInFlight = kLanes * kGroups;

  // The rays of a batch (no cone) into hits[i], exactly as traverseMany
  // gives them.
  SVODAG_AVX2 static void run(const Tree& tree, const VoxelBox& bounds, const RayBatch& rays, double tMax, double tMin, RayHit* hits) {
    WideWalk walk(tree, bounds, rays, tMax, tMin, hits);
    walk.loop();
  }

 private:
  WideWalk(const Tree& tree, const VoxelBox& bounds, const RayBatch& rays, double tMax, double tMin, RayHit* hits)
      : tree_(tree), bounds_(bounds), rays_(rays), tMax_(tMax), tMin_(tMin), hits_(hits), shared_(sharedStart(tree, rays, tMin)),
        timeLimit_(RayWalk<Tree>::timeLimit(tMax)), stepLimit_(int64_t(RayWalk<Tree>::stepLimit(tree.depth()))),
        scalar_(scalarStack_) {}

  // The state of a group's four walks: loaded into vectors for each step
  // and stored back, so that the groups can take turns. (The limits on t
  // and on steps are the batch's, the same in every lane.)
  struct Lanes {
    alignas(32) int64_t c[3][kLanes];
    alignas(32) int64_t shift[kLanes], ref[kLanes], mask[kLanes], flip[kLanes], steps[kLanes], axis[kLanes];
    alignas(32) int64_t starting[kLanes], skipped[kLanes], busy[kLanes], hit[kLanes];
    alignas(32) double t[kLanes], base[3][kLanes], scale[3][kLanes];
    // For the slabs (whose mirrored origin is base): |d|, and -1 on the axes
    // the ray runs backwards along (flip's bits as a factor, once per ray
    // rather than derived on every step).
    alignas(32) double speed[3][kLanes], sign[3][kLanes];
    alignas(32) double slabMargin[kLanes], reach[kLanes];
  };
  // The stacks, lane k's node whose children are 2^s wide at s * kLanes + k;
  // a spare row takes the writes of lanes that do not go down, and is what
  // lanes that do not go up read.
  static constexpr int kSpareRow = kMaxDepth;
  struct Stacks {
    alignas(32) int64_t ref[(kMaxDepth + 1) * kLanes];
    alignas(32) int64_t mask[(kMaxDepth + 1) * kLanes];
  };

  // Four rays of the batch set up at once (prepare()), as RayWalk::start
  // sets each up, for the lanes to take one at a time.
  enum Kind : int64_t { kMisses = 0, kInLanes = 1, kAlone = 2 };
  struct Prepared {
    alignas(32) int64_t c[3][kLanes];
    alignas(32) int64_t shift[kLanes], flip[kLanes], axis[kLanes], skipped[kLanes], shared[kLanes], kind[kLanes];
    alignas(32) double t[kLanes], base[3][kLanes], scale[3][kLanes], speed[3][kLanes], sign[3][kLanes];
    alignas(32) double slabMargin[kLanes], reach[kLanes];
    size_t first = 0;      // the ray in lane 0
    int count = 0, taken = 0;
  };

  // Finishes lane `lane`'s ray (when it has one) and starts the next ray
  // that needs steps in it; rays the lanes cannot take are walked alone.
  void refill(int g, int lane) {
    if (groups_[g].lanes.busy[lane]) finish(g, lane);
    groups_[g].lanes.busy[lane] = 0;
    for (;;) {
      if (prepared_.taken == prepared_.count) {
        if (nextToPrepare_ >= rays_.size()) return;
        prepare(nextToPrepare_);
        nextToPrepare_ += kLanes;
      }
      const int k = prepared_.taken++;
      const size_t i = prepared_.first + size_t(k);
      if (prepared_.kind[k] == kInLanes) {
        groups_[g].ray[size_t(lane)] = i;
        loadPrepared(g, lane, k);
        return;
      }
      if (prepared_.kind[k] == kMisses) {
        hits_[i] = RayHit{};
        continue;
      }
      const bool started = scalar_.start(tree_, bounds_, rays_.origin(i), rays_.direction(i), tMax_, 0, tMin_, &shared_);
      if (started) scalar_.run(tree_);
      hits_[i] = scalar_.retrace() ? fromTheOrigin(i) : scalar_.result();
    }
  }

  // RayWalk::start for rays first.. first + 3 of the batch (those there
  // are), through the same formulas (render/lanes.h), into prepared_: each ray's kind, and for
  // those the lanes take, the state the scalar walk would start in. A
  // ray that does not move along all three axes, or is no ray (a
  // coordinate not finite), goes through RayWalk::start itself (kAlone).
  SVODAG_AVX2 void prepare(size_t first) {
    Prepared& p = prepared_;
    p.first = first, p.taken = 0;
    p.count = int(std::min<size_t>(kLanes, rays_.size() - first));
    const int depth = tree_.depth();
    const int64_t gridSize = int64_t{1} << depth;
    if (tree_.empty() || bounds_.empty()) {
      for (int k = 0; k < kLanes; ++k) p.kind[k] = kMisses;
      return;
    }
    alignas(32) double o[3][kLanes], d[3][kLanes];
    for (int k = 0; k < kLanes; ++k) {
      const size_t i = first + size_t(std::min(k, p.count - 1));  // spare lanes repeat the last ray
      for (int a = 0; a < 3; ++a) o[a][k] = rays_.origin(i)[size_t(a)], d[a][k] = rays_.direction(i)[size_t(a)];
    }
    const __m256d zero = _mm256_setzero_pd(), unit = _mm256_set1_pd(1.0), grid = _mm256_set1_pd(double(gridSize));
    const __m256d noSign = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffff));
    __m256d origin[3], direction[3], speed[3], mirrored[3], inverse[3], negative[3];
    __m256d lanesTake = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
    for (int a = 0; a < 3; ++a) {
      origin[a] = _mm256_load_pd(o[a]), direction[a] = _mm256_load_pd(d[a]);
      // Finite: x - x is 0 (infinity and NaN give NaN). Moving: |d| no
      // smaller than the least normal double.
      lanesTake = _mm256_and_pd(lanesTake, _mm256_cmp_pd(_mm256_sub_pd(origin[a], origin[a]), zero, _CMP_EQ_OQ));
      lanesTake = _mm256_and_pd(lanesTake, _mm256_cmp_pd(_mm256_sub_pd(direction[a], direction[a]), zero, _CMP_EQ_OQ));
      speed[a] = _mm256_and_pd(direction[a], noSign);
      lanesTake = _mm256_and_pd(lanesTake, _mm256_cmp_pd(speed[a], _mm256_set1_pd(std::numeric_limits<double>::min()), _CMP_GE_OQ));
      negative[a] = _mm256_cmp_pd(direction[a], zero, _CMP_LT_OQ);
      mirrored[a] = _mm256_blendv_pd(origin[a], _mm256_sub_pd(grid, origin[a]), negative[a]);
      inverse[a] = _mm256_div_pd(unit, speed[a]);
    }
    // Into the box of the set voxels (mirrored on the axes the ray runs
    // backwards along).
    __m256d t = zero, tExit = _mm256_set1_pd(std::numeric_limits<double>::infinity());
    __m256i axis = _mm256_set1_epi64x(-1);
    for (int a = 0; a < 3; ++a) {
      const __m256d lo = _mm256_blendv_pd(_mm256_set1_pd(double(bounds_.lo[a])), _mm256_set1_pd(double(gridSize - bounds_.hi[a])), negative[a]);
      const __m256d hi = _mm256_blendv_pd(_mm256_set1_pd(double(bounds_.hi[a])), _mm256_set1_pd(double(gridSize - bounds_.lo[a])), negative[a]);
      const __m256d t0 = planeTime(lo, mirrored[a], inverse[a]), t1 = planeTime(hi, mirrored[a], inverse[a]);
      const __m256d later = _mm256_cmp_pd(t0, t, _CMP_GT_OQ);
      t = _mm256_blendv_pd(t, t0, later);
      axis = pick(axis, _mm256_set1_epi64x(a), asInts(later));
      tExit = minOf(tExit, t1);
    }
    const __m256d skipped = _mm256_cmp_pd(_mm256_set1_pd(tMin_), t, _CMP_GT_OQ);
    t = _mm256_blendv_pd(t, _mm256_set1_pd(tMin_), skipped);
    axis = pick(axis, _mm256_set1_epi64x(-1), asInts(skipped));
    const __m256d starts = _mm256_andnot_pd(_mm256_cmp_pd(t, _mm256_set1_pd(timeLimit_), _CMP_GT_OQ), _mm256_cmp_pd(t, tExit, _CMP_LE_OQ));
    const __m256d farthest = _mm256_max_pd(_mm256_max_pd(_mm256_and_pd(origin[0], noSign), _mm256_and_pd(origin[1], noSign)), _mm256_and_pd(origin[2], noSign));
    const __m256d reach = _mm256_max_pd(_mm256_max_pd(speed[0], speed[1]), speed[2]);
    _mm256_store_pd(p.slabMargin, slabMargin(farthest, grid));
    _mm256_store_pd(p.reach, reach);

    // In the batch's shared start node where the start point lies inside it
    // by the margin, else at the root.
    __m256i c[3] = {_mm256_setzero_si256(), _mm256_setzero_si256(), _mm256_setzero_si256()};
    __m256i shift = _mm256_set1_epi64x(depth - 1), inShared = _mm256_setzero_si256();
    if (shared_.shift >= 0 && shared_.shift < depth - 1) {
      const int64_t size = int64_t{2} << shared_.shift;
      const __m256d margin = startMargin(farthest, t, reach, grid);
      __m256d inside = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
      for (int a = 0; a < 3; ++a) {
        const __m256d at = _mm256_add_pd(origin[a], _mm256_mul_pd(t, direction[a]));
        inside = _mm256_and_pd(inside, _mm256_cmp_pd(at, _mm256_add_pd(_mm256_set1_pd(double(shared_.lo[a])), margin), _CMP_GE_OQ));
        inside = _mm256_and_pd(inside, _mm256_cmp_pd(at, _mm256_sub_pd(_mm256_set1_pd(double(shared_.lo[a] + size)), margin), _CMP_LE_OQ));
      }
      inShared = asInts(inside);
      for (int a = 0; a < 3; ++a)
        c[a] = pick(_mm256_setzero_si256(),
                    pick(_mm256_set1_epi64x(shared_.lo[a]), _mm256_set1_epi64x(gridSize - size - shared_.lo[a]), asInts(negative[a])), inShared);
      shift = pick(shift, _mm256_set1_epi64x(shared_.shift), inShared);
    }
    // RayWalk::pickChild, at the start: on a mid-plane, the upper half.
    const __m256i half = _mm256_sllv_epi64(_mm256_set1_epi64x(1), shift);
    for (int a = 0; a < 3; ++a) {
      const __m256d m = planeTime(toDouble(_mm256_add_epi64(c[a], half)), mirrored[a], inverse[a]);
      const __m256d upper = _mm256_or_pd(_mm256_cmp_pd(m, t, _CMP_LT_OQ), _mm256_cmp_pd(m, t, _CMP_EQ_OQ));
      c[a] = _mm256_add_epi64(c[a], _mm256_and_si256(half, asInts(upper)));
    }
    __m256i flip = _mm256_setzero_si256();
    for (int a = 0; a < 3; ++a) {
      storeI(p.c[a], c[a]);
      _mm256_store_pd(p.base[a], mirrored[a]);
      _mm256_store_pd(p.scale[a], inverse[a]);
      _mm256_store_pd(p.speed[a], speed[a]);
      _mm256_store_pd(p.sign[a], _mm256_blendv_pd(unit, _mm256_set1_pd(-1.0), negative[a]));
      flip = _mm256_or_si256(flip, _mm256_and_si256(asInts(negative[a]), _mm256_set1_epi64x(int64_t{1} << a)));
    }
    storeI(p.shift, shift), storeI(p.flip, flip), storeI(p.axis, axis), storeI(p.skipped, asInts(skipped)), storeI(p.shared, inShared);
    _mm256_store_pd(p.t, t);
    const __m256i kind = pick(_mm256_set1_epi64x(kAlone), _mm256_and_si256(asInts(starts), _mm256_set1_epi64x(kInLanes)), asInts(lanesTake));
    storeI(p.kind, kind);
  }

  // Prepared ray k into lane `lane`: the walk's state and its stack.
  void loadPrepared(int g, int lane, int k) {
    const Prepared& p = prepared_;
    Lanes& l = groups_[g].lanes;
    Stacks& stacks = groups_[g].stacks;
    for (int a = 0; a < 3; ++a) {
      l.c[a][lane] = p.c[a][k];
      l.base[a][lane] = p.base[a][k];
      l.scale[a][lane] = p.scale[a][k];
      l.speed[a][lane] = p.speed[a][k];
      l.sign[a][lane] = p.sign[a][k];
    }
    l.slabMargin[lane] = p.slabMargin[k];
    l.reach[lane] = p.reach[k];
    const int shift = int(p.shift[k]), depth = tree_.depth();
    if (p.shared[k]) {
      for (int s = shift; s < depth; ++s) {
        stacks.ref[s * kLanes + lane] = int64_t(shared_.path[size_t(s)].ref);
        stacks.mask[s * kLanes + lane] = int64_t(shared_.path[size_t(s)].mask);
      }
    } else {
      stacks.ref[(depth - 1) * kLanes + lane] = int64_t(tree_.root());
      stacks.mask[(depth - 1) * kLanes + lane] = int64_t(tree_.mask(0, tree_.root()));
    }
    l.shift[lane] = shift;
    l.ref[lane] = stacks.ref[shift * kLanes + lane];
    l.mask[lane] = stacks.mask[shift * kLanes + lane];
    l.flip[lane] = p.flip[k];
    l.steps[lane] = 0;
    l.axis[lane] = p.axis[k];
    l.starting[lane] = -1;
    l.skipped[lane] = p.skipped[k] ? -1 : 0;
    l.busy[lane] = -1;
    l.t[lane] = p.t[k];
  }

  // Ray i traced again from t = 0: its hit came before the batch's start
  // (RayWalk::retrace).
  RayHit fromTheOrigin(size_t i) const { return traverse(tree_, bounds_, rays_.origin(i), rays_.direction(i), tMax_, 0, 0, false); }

  // Lane `lane` with no ray, its state defined: the steps of the other
  // lanes compute (and throw away) a step of it too, and read its spare row.
  void park(int g, int lane) {
    Lanes& l = groups_[g].lanes;
    for (int a = 0; a < 3; ++a) l.c[a][lane] = 0, l.base[a][lane] = 0, l.scale[a][lane] = 0, l.speed[a][lane] = 0, l.sign[a][lane] = 0;
    l.slabMargin[lane] = l.reach[lane] = 0;
    l.shift[lane] = l.ref[lane] = l.mask[lane] = l.flip[lane] = l.steps[lane] = 0;
    l.axis[lane] = -1;
    l.starting[lane] = l.skipped[lane] = l.busy[lane] = l.hit[lane] = 0;
    l.t[lane] = 0;
    groups_[g].stacks.ref[kSpareRow * kLanes + lane] = groups_[g].stacks.mask[kSpareRow * kLanes + lane] = 0;
  }

  // Lane `lane` stopped: on a voxel (hit[lane]) or a miss.
  void finish(int g, int lane) {
    const Lanes& l = groups_[g].lanes;
    const size_t i = groups_[g].ray[size_t(lane)];
    RayHit hit;
    hit.steps = uint64_t(l.steps[lane]);
    if (l.hit[lane]) {
      const int axis = int(l.axis[lane]);
      if (l.skipped[lane] && axis < 0) {  // as RayWalk::retrace
        hits_[i] = fromTheOrigin(i);
        return;
      }
      RayWalk<Tree>::recordHit(hit, {l.c[0][lane], l.c[1][lane], l.c[2][lane]}, 1, int(l.flip[lane]), axis, l.t[lane],
                               int64_t{1} << tree_.depth());
    }
    hits_[i] = hit;
  }

  // x as a double, for 0 <= x < 2^52 (exactly: x goes into the mantissa).
  SVODAG_AVX2 static __m256d toDouble(__m256i x) {
    const __m256i bits = _mm256_set1_epi64x(0x4330000000000000);  // 2^52
    return _mm256_sub_pd(_mm256_castsi256_pd(_mm256_or_si256(x, bits)), _mm256_set1_pd(4503599627370496.0));
  }
  // The set bits of x < 256.
  SVODAG_AVX2 static __m256i bitCount8(__m256i x) {
    x = _mm256_sub_epi64(x, _mm256_and_si256(_mm256_srli_epi64(x, 1), _mm256_set1_epi64x(0x55)));
    x = _mm256_add_epi64(_mm256_and_si256(x, _mm256_set1_epi64x(0x33)), _mm256_and_si256(_mm256_srli_epi64(x, 2), _mm256_set1_epi64x(0x33)));
    return _mm256_and_si256(_mm256_add_epi64(x, _mm256_srli_epi64(x, 4)), _mm256_set1_epi64x(0x0f));
  }
  // nonZeroBytes() of each lane: a bit at 8k for each non-zero byte k,
  // moved to k by shifts of 7, 14 and 28 (the sums of which are every 7k;
  // the bits they move elsewhere land above the low byte).
  SVODAG_AVX2 static __m256i nonZeroBytes4(__m256i x) {
    __m256i t = _mm256_or_si256(x, _mm256_srli_epi64(x, 4));
    t = _mm256_or_si256(t, _mm256_srli_epi64(t, 2));
    t = _mm256_and_si256(_mm256_or_si256(t, _mm256_srli_epi64(t, 1)), _mm256_set1_epi64x(0x0101010101010101));
    t = _mm256_or_si256(t, _mm256_srli_epi64(t, 7));
    t = _mm256_or_si256(t, _mm256_srli_epi64(t, 14));
    t = _mm256_or_si256(t, _mm256_srli_epi64(t, 28));
    return _mm256_and_si256(t, _mm256_set1_epi64x(0xff));
  }
  SVODAG_AVX2 static __m256i pick(__m256i ifNot, __m256i ifSo, __m256i where) { return _mm256_blendv_epi8(ifNot, ifSo, where); }
  SVODAG_AVX2 static __m256i asInts(__m256d x) { return _mm256_castpd_si256(x); }
  SVODAG_AVX2 static __m256i loadI(const int64_t* p) { return _mm256_load_si256(reinterpret_cast<const __m256i*>(p)); }
  SVODAG_AVX2 static void storeI(int64_t* p, __m256i v) { _mm256_store_si256(reinterpret_cast<__m256i*>(p), v); }
  // Lane k of v, taken out by register moves: a vector stored and read
  // back a lane at a time waits for the store.
  template <int k>
  SVODAG_AVX2 static int64_t laneOf(__m256i v) {
    return _mm256_extract_epi64(v, k);
  }
  // base[index] in each lane, by four loads: this processor family's gather
  // instruction is slower than they are.
  SVODAG_AVX2 static __m256i load4(const int64_t* base, __m256i index) {
    return _mm256_setr_epi64x(base[laneOf<0>(index)], base[laneOf<1>(index)], base[laneOf<2>(index)], base[laneOf<3>(index)]);
  }
  // The child onto each lane's stack at `row`, its block (first and last
  // word) asked for.
  SVODAG_AVX2 static void push(Stacks& stacks, __m256i row, __m256i ref, __m256i mask, const int64_t* entries, __m256i first, __m256i last) {
    pushLane<0>(stacks, row, ref, mask, entries, first, last);
    pushLane<1>(stacks, row, ref, mask, entries, first, last);
    pushLane<2>(stacks, row, ref, mask, entries, first, last);
    pushLane<3>(stacks, row, ref, mask, entries, first, last);
  }
  template <int k>
  SVODAG_AVX2 static void pushLane(Stacks& stacks, __m256i row, __m256i ref, __m256i mask, const int64_t* entries, __m256i first,
                                   __m256i last) {
    const int64_t r = laneOf<k>(row);
    stacks.ref[r * kLanes + k] = laneOf<k>(ref);
    stacks.mask[r * kLanes + k] = laneOf<k>(mask);
    __builtin_prefetch(entries + laneOf<k>(first));
    __builtin_prefetch(entries + laneOf<k>(last));
  }

  // RayWalk::slabEntry in each lane of `slabbed`, operation for operation
  // (slabPlanes and slabSpan in render/lanes.h, written out: see the top),
  // for the cube `half` wide with centre `middle`, entered at t and left
  // at tNext (`base`: the lanes' mirrored origins): the lanes whose ray
  // passes by the slab (passBy), and the time each goes on from (from),
  // later than t in the lanes of `advance`.
  struct SlabStep {
    __m256i passBy, advance;
    __m256d from;
  };
  SVODAG_AVX2 static SlabStep slabEntry(const Lanes& l, const __m256d (&base)[3], __m256i slabBits, __m256i slabbed, const __m256d (&middle)[3],
                                        __m256i half, __m256d t, __m256d tNext) {
    const __m256i sixBits = _mm256_set1_epi64x(63);
    const __m256d thirtyOne = _mm256_set1_pd(31.0), overThirtyOne = _mm256_set1_pd(1.0 / 31.0), overSixtyThree = _mm256_set1_pd(1.0 / 63.0);
    const __m256d unit = _mm256_set1_pd(1.0), halfUnit = _mm256_set1_pd(0.5), noSign = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffff));
    const __m256d zeroD = _mm256_setzero_pd();
    const __m256d ca = _mm256_min_pd(_mm256_mul_pd(_mm256_sub_pd(toDouble(_mm256_and_si256(slabBits, sixBits)), thirtyOne), overThirtyOne), unit);
    const __m256d cb = _mm256_min_pd(
        _mm256_mul_pd(_mm256_sub_pd(toDouble(_mm256_and_si256(_mm256_srli_epi64(slabBits, 6), sixBits)), thirtyOne), overThirtyOne), unit);
    const __m256d normal[3] = {_mm256_mul_pd(_mm256_add_pd(ca, cb), halfUnit), _mm256_mul_pd(_mm256_sub_pd(ca, cb), halfUnit),
                               _mm256_sub_pd(unit, _mm256_max_pd(_mm256_and_pd(ca, noSign), _mm256_and_pd(cb, noSign)))};
    const __m256d least = _mm256_add_pd(_mm256_min_pd(normal[0], zeroD), _mm256_min_pd(normal[1], zeroD));
    const __m256d slabLo = _mm256_add_pd(least, _mm256_mul_pd(toDouble(_mm256_and_si256(_mm256_srli_epi64(slabBits, 12), sixBits)), overSixtyThree));
    const __m256d slabHi =
        _mm256_sub_pd(_mm256_add_pd(least, unit), _mm256_mul_pd(toDouble(_mm256_and_si256(_mm256_srli_epi64(slabBits, 18), sixBits)), overSixtyThree));
    __m256d along = zeroD, rate = zeroD;
    for (int a = 0; a < 3; ++a) {
      const __m256d n = _mm256_mul_pd(normal[a], _mm256_load_pd(l.sign[a]));
      along = _mm256_add_pd(along, _mm256_mul_pd(n, _mm256_sub_pd(base[a], middle[a])));
      rate = _mm256_add_pd(rate, _mm256_mul_pd(n, _mm256_load_pd(l.speed[a])));
    }
    const __m256d lift = _mm256_mul_pd(_mm256_add_pd(_mm256_add_pd(normal[0], normal[1]), normal[2]), halfUnit);
    const __m256d atEntry = _mm256_add_pd(along, _mm256_mul_pd(t, rate)), atExit = _mm256_add_pd(along, _mm256_mul_pd(tNext, rate));
    const __m256d width = toDouble(half);
    const __m256d margin =
        _mm256_add_pd(_mm256_load_pd(l.slabMargin), _mm256_mul_pd(_mm256_mul_pd(_mm256_set1_pd(1e-9), tNext), _mm256_load_pd(l.reach)));
    const __m256d lo = _mm256_sub_pd(_mm256_mul_pd(width, _mm256_sub_pd(slabLo, lift)), margin);
    const __m256d hi = _mm256_add_pd(_mm256_mul_pd(width, _mm256_sub_pd(slabHi, lift)), margin);
    const __m256d entryBelow = _mm256_cmp_pd(atEntry, lo, _CMP_LT_OQ), entryAbove = _mm256_cmp_pd(atEntry, hi, _CMP_GT_OQ);
    const __m256d misses = _mm256_or_pd(_mm256_and_pd(entryBelow, _mm256_cmp_pd(atExit, lo, _CMP_LT_OQ)),
                                        _mm256_and_pd(entryAbove, _mm256_cmp_pd(atExit, hi, _CMP_GT_OQ)));
    const __m256d ahead =
        _mm256_mul_pd(_mm256_div_pd(_mm256_sub_pd(_mm256_blendv_pd(hi, lo, entryBelow), atEntry), rate), _mm256_set1_pd(1 - 1e-9));
    const __m256d meets = _mm256_and_pd(_mm256_or_pd(entryBelow, entryAbove), _mm256_cmp_pd(ahead, zeroD, _CMP_GT_OQ));
    SlabStep step;
    step.from = _mm256_blendv_pd(t, _mm256_min_pd(_mm256_add_pd(t, ahead), tNext), meets);
    step.passBy = _mm256_and_si256(slabbed, asInts(misses));
    step.advance = _mm256_andnot_si256(step.passBy, _mm256_and_si256(slabbed, asInts(_mm256_cmp_pd(step.from, t, _CMP_GT_OQ))));
    return step;
  }

  SVODAG_AVX2 void loop() {
    for (int g = 0; g < kGroups; ++g)
      for (int lane = 0; lane < kLanes; ++lane) park(g, lane), refill(g, lane);
    for (;;) {
      bool any = false;
      for (int g = 0; g < kGroups; ++g) any = step(g) || any;
      if (!any) return;
    }
  }

  // One step in every lane of group g; false when none of them is busy.
  SVODAG_AVX2 bool step(int g) {
    Lanes& l = groups_[g].lanes;
    Stacks& stacks = groups_[g].stacks;
    int64_t* const busyFlags = l.busy;
    bool idle = true;
    for (int lane = 0; lane < kLanes; ++lane) idle = idle && !busyFlags[lane];
    if (idle) return false;
    const __m256i zero = _mm256_setzero_si256(), one = _mm256_set1_epi64x(1), two = _mm256_set1_epi64x(2);
    const __m256i all = _mm256_set1_epi64x(-1), low8 = _mm256_set1_epi64x(0xff);
    const __m256i laneIndex = _mm256_setr_epi64x(0, 1, 2, 3), spareRow = _mm256_set1_epi64x(kSpareRow);
    const __m128i depth = _mm_cvtsi32_si128(tree_.depth());
    const auto* entries = reinterpret_cast<const int64_t*>(tree_.entries());
    const int64_t* stackRefs = stacks.ref;
    const int64_t* stackMasks = stacks.mask;
    __m256i c[3] = {loadI(l.c[0]), loadI(l.c[1]), loadI(l.c[2])};
    __m256i shift = loadI(l.shift), ref = loadI(l.ref), mask = loadI(l.mask), steps = loadI(l.steps), axis = loadI(l.axis);
    __m256i starting = loadI(l.starting);
    const __m256i flip = loadI(l.flip), maxSteps = _mm256_set1_epi64x(stepLimit_), busy = loadI(l.busy);
    __m256d t = _mm256_load_pd(l.t);
    const __m256d tMax = _mm256_set1_pd(timeLimit_);
    const __m256d base[3] = {_mm256_load_pd(l.base[0]), _mm256_load_pd(l.base[1]), _mm256_load_pd(l.base[2])};
    const __m256d scale[3] = {_mm256_load_pd(l.scale[0]), _mm256_load_pd(l.scale[1]), _mm256_load_pd(l.scale[2])};
    // As RayWalk::step, in every lane at once.
    const __m256i over = _mm256_andnot_si256(_mm256_cmpgt_epi64(maxSteps, steps), all);
    const __m256i live = _mm256_andnot_si256(over, busy);
    steps = _mm256_add_epi64(steps, _mm256_and_si256(live, one));
    const __m256i low = _mm256_or_si256(
        _mm256_or_si256(_mm256_and_si256(_mm256_srlv_epi64(c[0], shift), one),
                        _mm256_slli_epi64(_mm256_and_si256(_mm256_srlv_epi64(c[1], shift), one), 1)),
        _mm256_slli_epi64(_mm256_and_si256(_mm256_srlv_epi64(c[2], shift), one), 2));
    const __m256i bit = _mm256_xor_si256(low, flip);
    const __m256i present = _mm256_cmpeq_epi64(_mm256_and_si256(_mm256_srlv_epi64(mask, bit), one), one);
    const __m256i atVoxel = _mm256_cmpeq_epi64(shift, zero);
    const __m256i half = _mm256_sllv_epi64(one, shift);
    const __m256i hitNow = _mm256_and_si256(_mm256_and_si256(present, atVoxel), live);
    const __m256i down = _mm256_andnot_si256(atVoxel, _mm256_and_si256(present, live));
    const __m256i pass = _mm256_andnot_si256(present, live);

    // Into the child: read from the blocks above the bricks, else a
    // byte of the brick.
    const __m256i interior = _mm256_cmpgt_epi64(shift, one);
    const __m256i below = bitCount8(_mm256_and_si256(mask, _mm256_sub_epi64(_mm256_sllv_epi64(one, bit), one)));
    const __m256i blockBits = _mm256_set1_epi64x(int64_t(Tree::kBlockBits));
    const __m256i index = _mm256_add_epi64(_mm256_and_si256(_mm256_srli_epi64(ref, Tree::kBlockShift), blockBits), below);
    const __m256i entry = load4(entries, pick(zero, index, _mm256_and_si256(down, interior)));  // lanes that read none read word 0
    const __m256i child = pick(_mm256_and_si256(_mm256_srlv_epi64(ref, _mm256_slli_epi64(bit, 3)), low8), entry, interior);
    const __m256i childMask = pick(_mm256_and_si256(child, low8), nonZeroBytes4(child), _mm256_cmpeq_epi64(shift, two));
    // The cube's mid-planes (for going down into it, and the centre for its
    // slab) and exit planes (for going past it, and for its slab).
    const __m256i halfDown = _mm256_srli_epi64(half, 1);
    __m256d middle[3];
    for (int a = 0; a < 3; ++a) middle[a] = toDouble(_mm256_add_epi64(c[a], halfDown));
    __m256d e[3];
    for (int a = 0; a < 3; ++a) e[a] = _mm256_mul_pd(_mm256_sub_pd(toDouble(_mm256_add_epi64(c[a], half)), base[a]), scale[a]);
    const __m256d tNearXY = _mm256_min_pd(e[1], e[0]);  // e1 < e0 ? e1 : e0
    const __m256d tNext = _mm256_min_pd(e[2], tNearXY);

    // The child's slab, as RayWalk::slabEntry: lanes whose ray passes by
    // its voxels go past it instead, lanes that meet the slab only inside
    // it go down and on from there.
    const __m256i slabBits = _mm256_srli_epi64(child, Tree::kSlabShift);
    const __m256i slabbed = _mm256_andnot_si256(
        _mm256_cmpeq_epi64(slabBits, zero), _mm256_and_si256(down, _mm256_cmpgt_epi64(shift, _mm256_set1_epi64x(kLeastSlabShift - 1))));
    SlabStep slab{zero, zero, t};
    if (!_mm256_testz_si256(slabbed, slabbed)) slab = slabEntry(l, base, slabBits, slabbed, middle, half, t, tNext);
    const __m256i passBy = slab.passBy, advance = slab.advance;
    const __m256d from = slab.from;
    const __m256i goesDown = _mm256_andnot_si256(passBy, down), goesPast = _mm256_or_si256(pass, passBy);
    const __m256d tDown = _mm256_blendv_pd(t, from, _mm256_castsi256_pd(advance));

    const __m256i shiftDown = _mm256_sub_epi64(shift, one);
    __m256i cDown[3];
    for (int a = 0; a < 3; ++a) {
      const __m256d m = _mm256_mul_pd(_mm256_sub_pd(middle[a], base[a]), scale[a]);
      const __m256i passed = _mm256_or_si256(asInts(_mm256_cmp_pd(m, tDown, _CMP_LT_OQ)),
                                             _mm256_and_si256(starting, asInts(_mm256_cmp_pd(m, tDown, _CMP_EQ_OQ))));
      cDown[a] = _mm256_add_epi64(c[a], _mm256_and_si256(halfDown, passed));
    }
    {
      // The child onto its lane's stack (lanes that stay write a spare
      // row), and its block asked for: its first and last entries, as
      // a block of up to eight words may straddle two cache lines.
      const __m256i readsBlock = _mm256_and_si256(goesDown, _mm256_cmpgt_epi64(shift, two));
      const __m256i block = pick(zero, _mm256_and_si256(_mm256_srli_epi64(child, Tree::kBlockShift), blockBits), readsBlock);
      push(stacks, pick(spareRow, shiftDown, goesDown), child, childMask, entries, block,
           _mm256_add_epi64(block, _mm256_and_si256(_mm256_sub_epi64(bitCount8(childMask), one), readsBlock)));
    }

    // Past the empty cube (or the cube whose voxels the ray passes by).
    const __m256i beyond = asInts(_mm256_cmp_pd(tNext, tMax, _CMP_NLE_UQ));
    const __m256i onZ = asInts(_mm256_cmp_pd(e[2], tNearXY, _CMP_LT_OQ));
    const __m256i onY = _mm256_andnot_si256(onZ, asInts(_mm256_cmp_pd(e[1], e[0], _CMP_LT_OQ)));
    const __m256i onX = _mm256_xor_si256(_mm256_or_si256(onZ, onY), all);
    const __m256i n[3] = {_mm256_add_epi64(c[0], _mm256_and_si256(half, onX)), _mm256_add_epi64(c[1], _mm256_and_si256(half, onY)),
                          _mm256_add_epi64(c[2], _mm256_and_si256(half, onZ))};
    const __m256i outside = _mm256_xor_si256(
        _mm256_cmpeq_epi64(_mm256_srl_epi64(_mm256_or_si256(_mm256_or_si256(n[0], n[1]), n[2]), depth), zero), all);
    const __m256i ended = _mm256_or_si256(beyond, outside);
    const __m256i passOn = _mm256_andnot_si256(ended, goesPast);
    const __m256i differ = _mm256_or_si256(_mm256_or_si256(_mm256_xor_si256(c[0], n[0]), _mm256_xor_si256(c[1], n[1])),
                                           _mm256_xor_si256(c[2], n[2]));
    // The highest bit that differs: the exponent of its double.
    const __m256i up = _mm256_sub_epi64(_mm256_srli_epi64(_mm256_castpd_si256(toDouble(differ)), 52), _mm256_set1_epi64x(1023));
    const __m256i align = _mm256_sub_epi64(zero, _mm256_sllv_epi64(one, up));
    const __m256i row = _mm256_add_epi64(_mm256_slli_epi64(up, 2), laneIndex);
    const __m256i at = pick(_mm256_add_epi64(_mm256_set1_epi64x(kLanes * kSpareRow), laneIndex), row, passOn);
    const __m256i refUp = load4(stackRefs, at), maskUp = load4(stackMasks, at);

    // Each lane keeps the step its bit asked for.
    for (int a = 0; a < 3; ++a) c[a] = pick(pick(c[a], cDown[a], goesDown), _mm256_and_si256(n[a], align), passOn);
    shift = pick(pick(shift, shiftDown, goesDown), up, passOn);
    ref = pick(pick(ref, child, goesDown), refUp, passOn);
    mask = pick(pick(mask, childMask, goesDown), maskUp, passOn);
    t = _mm256_blendv_pd(tDown, _mm256_max_pd(tNext, t), _mm256_castsi256_pd(passOn));  // std::max(t, tNext), or where the slab sends it
    axis = pick(pick(axis, all, advance), _mm256_or_si256(_mm256_and_si256(onY, one), _mm256_and_si256(onZ, two)), passOn);
    starting = _mm256_andnot_si256(passOn, starting);
    const __m256i skipped = _mm256_or_si256(loadI(l.skipped), advance);
    const __m256i stopped = _mm256_or_si256(_mm256_or_si256(hitNow, _mm256_and_si256(goesPast, ended)), _mm256_and_si256(over, busy));
    for (int a = 0; a < 3; ++a) storeI(l.c[a], c[a]);
    storeI(l.shift, shift), storeI(l.ref, ref), storeI(l.mask, mask), storeI(l.steps, steps), storeI(l.axis, axis);
    storeI(l.starting, starting), storeI(l.hit, hitNow), storeI(l.skipped, skipped);
    _mm256_store_pd(l.t, t);
    if (_mm256_testz_si256(stopped, stopped)) return true;
    alignas(32) int64_t stop[kLanes];
    storeI(stop, stopped);
    for (int lane = 0; lane < kLanes; ++lane)
      if (stop[lane]) refill(g, lane);
    return true;
  }

  const Tree& tree_;
  const VoxelBox& bounds_;
  const RayBatch& rays_;
  double tMax_, tMin_;
  RayHit* hits_;
  typename RayWalk<Tree>::SharedStart shared_;
  double timeLimit_;   // every ray's, as RayWalk::start sets it
  int64_t stepLimit_;
  typename RayWalk<Tree>::Stack scalarStack_;
  RayWalk<Tree> scalar_;
  struct Group {
    Lanes lanes;
    Stacks stacks;
    std::array<size_t, kLanes> ray{};
  };
  std::array<Group, kGroups> groups_;
  Prepared prepared_;
  size_t nextToPrepare_ = 0;
};

#undef SVODAG_AVX2

}  // namespace svodag::detail
