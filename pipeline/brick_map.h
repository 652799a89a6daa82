#pragma once
// Voxels collected into bricks while a stage writes them in any order: an
// open-addressing hash map from brick key to 64-bit mask, behind a small
// direct-mapped cache of whole bricks. Writes that hit the cache touch only
// it (64 KiB, stays in L2); a brick reaches the big table once, when it is
// evicted. Neighbouring triangles and columns write the same few bricks, so
// most writes hit.
#include <array>
#include <cstdint>
#include <vector>

#include "core/morton.h"
#include "core/voxel_set.h"

namespace svodag {

class BrickMap {
 public:
  explicit BrickMap(size_t expectedBricks = 1024) {
    size_t capacity = 1024;
    while (capacity < expectedBricks * 2) capacity *= 2;
    slots_.assign(capacity, Brick{kEmpty, 0});
    cache_.fill(Brick{kEmpty, 0});
  }

  void set(int64_t x, int64_t y, int64_t z) { setKey(mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)})); }

  // The voxel with this Morton key.
  void setKey(uint64_t key) {
    const uint64_t brick = brickKeyOfVoxel(key);
    // Low key bits interleave x, y and z: nearby bricks use different lines.
    Brick& line = cache_[brick & (kCacheLines - 1)];
    if (line.key != brick) {
      if (line.key != kEmpty) store(line);
      line = {brick, 0};
    }
    line.mask |= uint64_t{1} << brickBitOfVoxel(key);
  }

  // The bricks in canonical (sorted) order; the map is left empty.
  std::vector<Brick> takeSorted() {
    for (Brick& line : cache_)
      if (line.key != kEmpty) store(line), line = {kEmpty, 0};
    std::vector<Brick> out;
    out.reserve(count_);
    for (const Brick& b : slots_)
      if (b.key != kEmpty) out.push_back(b);
    canonicalize(out);
    *this = BrickMap();
    return out;
  }

 private:
  static constexpr uint64_t kEmpty = ~uint64_t{0};  // not a brick key: keys use at most 57 bits
  static constexpr size_t kCacheLines = 4096;

  // The Morton key's low bits themselves: bricks near in space land in
  // nearby slots. Mixing in a little of the high bits keeps far-apart
  // regions from piling up.
  static uint64_t mix(uint64_t k) { return k ^ (k >> 29); }

  void store(const Brick& brick) {
    if ((count_ + 1) * 2 > slots_.size()) grow();
    const size_t mask = slots_.size() - 1;
    for (size_t i = mix(brick.key) & mask;; i = (i + 1) & mask) {
      if (slots_[i].key == brick.key) {
        slots_[i].mask |= brick.mask;
        return;
      }
      if (slots_[i].key == kEmpty) {
        slots_[i] = brick;
        ++count_;
        return;
      }
    }
  }

  void grow() {
    std::vector<Brick> old(slots_.size() * 2, Brick{kEmpty, 0});
    old.swap(slots_);
    const size_t mask = slots_.size() - 1;
    for (const Brick& b : old) {
      if (b.key == kEmpty) continue;
      size_t i = mix(b.key) & mask;
      while (slots_[i].key != kEmpty) i = (i + 1) & mask;
      slots_[i] = b;
    }
  }

  std::vector<Brick> slots_;
  std::array<Brick, kCacheLines> cache_;
  size_t count_ = 0;
};

}  // namespace svodag
