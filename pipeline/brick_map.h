#pragma once
// Voxels collected into bricks while a stage writes them in any order. Writes
// go to a small direct-mapped cache of whole bricks (64 KiB, stays in L2);
// a brick leaves it, when another brick needs its line, by being appended to
// a log. Appends are sequential, so no write ever waits on a random memory
// access. The log is sorted by key (radix sort) and its duplicates merged
// when it has doubled since the last time, and at the end.
#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

#include "core/morton.h"
#include "core/voxel_set.h"

namespace svodag {

// Sorts bricks by key, least significant 11 bits first, in as many passes
// as the largest key needs; `scratch` is resized to match.
void radixSortBricks(std::vector<Brick>& bricks, std::vector<Brick>& scratch);

class BrickMap {
 public:
  BrickMap() { cache_.fill(Brick{kEmpty, 0}); }

  void set(int64_t x, int64_t y, int64_t z) { setKey(mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)})); }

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

  // The bricks in canonical (sorted) order; the map is left empty.
  std::vector<Brick> takeSorted() {
    for (Brick& line : cache_)
      if (line.key != kEmpty) log_.push_back(line), line = {kEmpty, 0};
    compact();
    std::vector<Brick> out = std::move(log_);
    *this = BrickMap();
    return out;
  }

 private:
  static constexpr uint64_t kEmpty = ~uint64_t{0};  // not a brick key: keys use at most 57 bits
  static constexpr size_t kCacheLines = 4096;

  [[gnu::noinline, gnu::cold]] void evict(const Brick& brick) {
    log_.push_back(brick);
    if (log_.size() >= nextCompaction_) {
      compact();
      nextCompaction_ = std::max<size_t>(size_t{1} << 20, 2 * log_.size());
    }
  }

  // Sorts only what was appended since the last compaction, then merges it
  // with the sorted part: the log is never sorted twice.
  void compact() {
    std::vector<Brick> tail(log_.begin() + std::ptrdiff_t(sorted_), log_.end());
    radixSortBricks(tail, scratch_);
    std::copy(tail.begin(), tail.end(), log_.begin() + std::ptrdiff_t(sorted_));
    std::inplace_merge(log_.begin(), log_.begin() + std::ptrdiff_t(sorted_), log_.end(),
                       [](const Brick& a, const Brick& b) { return a.key < b.key; });
    mergeEqualNeighbours(log_);
    sorted_ = log_.size();
    scratch_.clear();
    scratch_.shrink_to_fit();
  }

  std::array<Brick, kCacheLines> cache_;
  std::vector<Brick> log_, scratch_;
  size_t sorted_ = 0;  // log_[0, sorted_) is sorted and unique
  size_t nextCompaction_ = size_t{1} << 20;
};

}  // namespace svodag
