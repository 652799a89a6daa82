#include "render/trace.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>

#include "core/morton.h"

namespace svodag {

namespace {

// The deepest node on the way from the root to voxel `v`: either the voxel
// is set (hit), or the cube of the first missing child is returned (its
// corner and edge, in voxels). The path of the last lookup is kept, so the
// next one descends only from the deepest node both voxels share: the ray
// moves to a neighbour, and most steps start a level or two up.
struct Lookup {
  bool set = false;
  std::array<int64_t, 3> cubeMin{};
  int64_t cubeSize = 1;
};

class PathCache {
 public:
  explicit PathCache(const DagView& dag) : dag_(dag) {}

  Lookup lookup(const std::array<int64_t, 3>& v) {
    const int depth = dag_.depth;
    const int interiorLevels = depth - 2;
    // Levels whose node both the last voxel and this one lie in.
    int level = 0;
    if (valid_ > 0) {
      const uint64_t diff = uint64_t(v[0] ^ last_[0]) | uint64_t(v[1] ^ last_[1]) | uint64_t(v[2] ^ last_[2]);
      const int shared = diff == 0 ? depth : depth - int(std::bit_width(diff));
      level = std::min(valid_, shared);
    }
    last_ = v;
    uint32_t ref = refs_[size_t(level)];
    for (int l = level; l < interiorLevels; ++l) {
      const int shift = depth - 1 - l;  // the bit of each coordinate that picks the child
      const int octant = int((v[0] >> shift) & 1) | int((v[1] >> shift) & 1) << 1 | int((v[2] >> shift) & 1) << 2;
      const std::span<const uint32_t> words = dag_.interior[size_t(l)];
      const uint32_t mask = childMaskOf(words[ref]);
      if (!(mask >> octant & 1)) {
        valid_ = l;  // refs_[0..l] hold the path
        Lookup out;
        out.cubeSize = int64_t{1} << shift;
        for (int a = 0; a < 3; ++a) out.cubeMin[a] = v[a] & ~(out.cubeSize - 1);
        return out;
      }
      ref = words[ref + 1 + uint32_t(std::popcount(mask & ((1u << octant) - 1)))];
      refs_[size_t(l) + 1] = ref;
    }
    valid_ = interiorLevels;
    const uint64_t brick = dag_.leaves[ref];
    const int bit = int(mortonEncode({uint32_t(v[0] & 3), uint32_t(v[1] & 3), uint32_t(v[2] & 3)}));
    Lookup out;
    out.set = brick >> bit & 1;
    out.cubeMin = v;
    return out;
  }

 private:
  const DagView& dag_;
  std::array<uint32_t, kMaxDepth> refs_{};  // refs_[l]: the node at level l on the last path (refs_[0] = root = 0)
  int valid_ = 0;               // refs_[0..valid_] are the last path's
  std::array<int64_t, 3> last_{};
};

}  // namespace

RayHit traceRay(const DagView& dag, const std::array<double, 3>& o, const std::array<double, 3>& d) {
  RayHit out;
  if (dag.interior.empty() || dag.interior[0].empty()) return out;
  const double size = std::ldexp(1.0, dag.depth);
  // Enter the grid's box [0, size]^3 (slabs; a zero component keeps the
  // ray inside or outside its slab for good).
  double tEnter = 0, tExit = std::numeric_limits<double>::infinity();
  int enterAxis = -1;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0) {
      if (!(o[a] >= 0 && o[a] <= size)) return out;
      continue;
    }
    double t0 = (0 - o[a]) / d[a], t1 = (size - o[a]) / d[a];
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > tEnter) tEnter = t0, enterAxis = a;
    tExit = std::min(tExit, t1);
  }
  if (!(tEnter <= tExit)) return out;
  const int64_t last = (int64_t{1} << dag.depth) - 1;
  std::array<int64_t, 3> v{};
  for (int a = 0; a < 3; ++a) {
    double p = o[a] + d[a] * tEnter;
    if (a == enterAxis) p = d[a] > 0 ? 0 : size;  // exactly on the face it enters
    // On a cell boundary, the cell the ray goes into.
    int64_t c = int64_t(std::floor(p));
    if (double(c) == p && d[a] < 0) --c;
    v[a] = std::clamp<int64_t>(c, 0, last);
  }
  int axis = enterAxis;
  double t = tEnter;
  PathCache path(dag);
  // Each step moves one coordinate on by at least one cube: a ray crosses at
  // most 3 * 2^depth cubes; the bound only guards against a rounding loop.
  const uint64_t maxSteps = 4 * 3 * (uint64_t{1} << dag.depth);
  while (out.steps < maxSteps) {
    ++out.steps;
    const Lookup cell = path.lookup(v);
    if (cell.set) {
      out.hit = true;
      out.t = t;
      out.voxel = v;
      out.axis = axis < 0 ? 0 : axis;
      out.normalSign = axis < 0 ? 0 : (d[axis] > 0 ? -1 : 1);
      return out;
    }
    // Leave the empty cube through the face the ray meets first.
    double tNext = std::numeric_limits<double>::infinity();
    int exitAxis = -1;
    for (int a = 0; a < 3; ++a) {
      if (d[a] == 0) continue;
      const double boundary = double(d[a] > 0 ? cell.cubeMin[a] + cell.cubeSize : cell.cubeMin[a]);
      const double ta = (boundary - o[a]) / d[a];
      if (ta < tNext) tNext = ta, exitAxis = a;
    }
    if (exitAxis < 0) return out;
    const int64_t next = d[exitAxis] > 0 ? cell.cubeMin[exitAxis] + cell.cubeSize : cell.cubeMin[exitAxis] - 1;
    if (next < 0 || next > last) return out;  // out of the grid
    t = std::max(t, tNext);
    // The other coordinates: where the ray is now, kept inside the cube it
    // leaves, so the step is always to a face neighbour.
    for (int a = 0; a < 3; ++a) {
      if (a == exitAxis) continue;
      int64_t c = int64_t(std::floor(o[a] + d[a] * t));
      if (double(c) == o[a] + d[a] * t && d[a] < 0) --c;
      v[a] = std::clamp<int64_t>(c, cell.cubeMin[a], cell.cubeMin[a] + cell.cubeSize - 1);
    }
    v[exitAxis] = next;
    axis = exitAxis;
  }
  return out;
}

}  // namespace svodag
