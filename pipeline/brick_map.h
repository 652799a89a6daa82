#pragma once
// Voxels collected into bricks while a stage writes them in any order. Writes
// go to a small direct-mapped cache of whole bricks (64 KiB, stays in L2);
// a brick leaves it, when another brick needs its line, by being appended to
// one of up to 4096 buckets, chosen by the brick key's top bits. Evicted
// bricks are spatially close, so the appends touch few buckets at a time and
// never wait on a random memory access. At the end each bucket is sorted on
// its own (small: it stays in cache) and its duplicates merged; the buckets
// in order are then the sorted bricks. When the buckets together have grown
// to twice what the last compaction left, they are compacted the same way,
// which bounds the memory where the same brick is evicted many times.
#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

#include "core/error.h"
#include "core/morton.h"
#include "core/voxel_set.h"

namespace svodag {

// A stage's voxels outgrew the memory it was given (BrickMap::setLimit,
// Voxelizer::setMemoryLimit): the caller names the tile and the budget.
class MemoryShareExceeded : public Error {
 public:
  explicit MemoryShareExceeded(const std::string& what) : Error(ErrorKind::Usage, what) {}
};

// Sorts bricks whose keys agree above the low `bits` bits, in passes of at
// most 11 bits, least significant first; `scratch` is resized to match.
void radixSortBricks(std::vector<Brick>& bricks, int bits, std::vector<Brick>& scratch);

class BrickMap {
 public:
  // Brick keys of a grid of 2^depth voxels per axis have 3 * (depth - 2) bits.
  explicit BrickMap(int depth);

  void set(int64_t x, int64_t y, int64_t z) {
    setKey(mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)}));
  }

  // The voxel with this Morton key. Inlined into the voxelizers' inner
  // loops (the compiler would not on its own); evicting is the cold path.
  [[gnu::always_inline]] void setKey(uint64_t key) {
    const uint64_t brick = brickKeyOfVoxel(key);
    // Low key bits interleave x, y and z: nearby bricks use different lines.
    Brick& line = cache_[brick & (kCacheLines - 1)];
    if (line.key != brick) {
      if (line.key != kEmpty) evict(line);
      line = {brick, 0};
    }
    line.mask |= uint64_t{1} << brickBitOfVoxel(key);
  }

  // At most this many distinct bricks: more throws MemoryShareExceeded at
  // the next compaction, which the limit brings forward, so the buckets
  // never hold more than about twice the limit.
  void setLimit(size_t bricks);

  // The bricks in canonical (sorted) order; the map is left empty.
  std::vector<Brick> takeSorted();

  // The union of several maps' bricks (ORed where keys repeat), sorted, on
  // `threads` threads: each takes a run of buckets from every map. The maps
  // must share a depth and are left empty.
  static std::vector<Brick> takeSortedUnion(std::vector<BrickMap*> maps, int threads);

 private:
  static constexpr uint64_t kEmpty = ~uint64_t{0};  // not a brick key: keys use at most 57 bits
  static constexpr size_t kCacheLines = 4096;
  static constexpr int kMaxBucketBits = 12;

  [[gnu::noinline, gnu::cold]] void evict(const Brick& brick);
  void flushCache();
  void compact();

  std::array<Brick, kCacheLines> cache_;
  int depth_;
  int bucketShift_;  // a brick's bucket is key >> bucketShift_
  std::vector<std::vector<Brick>> buckets_;
  size_t logged_ = 0;  // bricks in all buckets
  size_t nextCompaction_ = size_t{1} << 22;
  size_t limit_ = SIZE_MAX;
};

}  // namespace svodag
