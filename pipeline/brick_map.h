#pragma once
// Voxels collected into bricks while a stage writes them in any order: an
// open-addressing hash map from brick key to 64-bit mask. Writes that fall
// into the brick written last skip the lookup, which is the common case
// when a triangle's voxels are walked column by column.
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
  }

  void set(int64_t x, int64_t y, int64_t z) { setKey(mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)})); }

  // The voxel with this Morton key.
  void setKey(uint64_t key) {
    const uint64_t brick = brickKeyOfVoxel(key);
    if (brick != lastKey_) {
      // A small direct-mapped cache of recent bricks: neighbouring columns
      // and triangles come back to the same few bricks.
      const size_t line = brick & (kRecent - 1);
      if (recentKeys_[line] != brick) {
        recentSlots_[line] = &find(brick);
        recentKeys_[line] = brick;
      }
      lastSlot_ = recentSlots_[line];
      lastKey_ = brick;
    }
    lastSlot_->mask |= uint64_t{1} << brickBitOfVoxel(key);
  }

  size_t size() const { return count_; }

  // The bricks in canonical (sorted) order; the map is left empty.
  std::vector<Brick> takeSorted() {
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
  static constexpr size_t kRecent = 512;

  // The Morton key's low bits themselves: bricks near in space land in
  // nearby slots, so a triangle's writes stay in a few cache lines. Mixing in
  // a little of the high bits keeps far-apart regions from piling up.
  static std::array<uint64_t, kRecent> filledWithEmpty() {
    std::array<uint64_t, kRecent> keys;
    keys.fill(kEmpty);
    return keys;
  }

  static uint64_t mix(uint64_t k) { return k ^ (k >> 29); }

  Brick& find(uint64_t key) {
    if ((count_ + 1) * 2 > slots_.size()) grow();
    const size_t mask = slots_.size() - 1;
    for (size_t i = mix(key) & mask;; i = (i + 1) & mask) {
      if (slots_[i].key == key) return slots_[i];
      if (slots_[i].key == kEmpty) {
        slots_[i].key = key;
        ++count_;
        return slots_[i];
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
    lastKey_ = kEmpty;  // the cached slots moved
    recentKeys_.fill(kEmpty);
  }

  std::vector<Brick> slots_;
  std::array<uint64_t, kRecent> recentKeys_ = filledWithEmpty();
  std::array<Brick*, kRecent> recentSlots_{};
  size_t count_ = 0;
  uint64_t lastKey_ = kEmpty;
  Brick* lastSlot_ = nullptr;
};

}  // namespace svodag
