#pragma once
// Node starts of a level as a bitmap with counts: a reference to its node's
// ordinal without a search.
#include <algorithm>
#include <bit>
#include <cstdint>
#include <vector>

#include "core/error.h"
#include "core/prefetch.h"

namespace svodag {

// The set bits of a word without a library call (the x86-64 baseline has no
// POPCNT, and std::popcount calls libgcc): one per child reference looked up.
inline int bitsSet(uint64_t x) {
  x -= x >> 1 & 0x5555555555555555u;
  x = (x & 0x3333333333333333u) + (x >> 2 & 0x3333333333333333u);
  x = (x + (x >> 4)) & 0x0f0f0f0f0f0f0f0fu;
  return int(x * 0x0101010101010101u >> 56);
}

// Which words (or bytes) of a level start a node: a reference (an offset) to
// its node's ordinal in constant time, two bits per word. A block's bits and
// its count before sit side by side: one miss a lookup. The compact stage's
// map of a plain level, and the canonical check's of a compact one.
class NodeStarts {
 public:
  void add(uint64_t word) {
    if (word / 64 >= blocks_.size()) blocks_.resize(word / 64 + 1);
    blocks_[word / 64].bits |= uint64_t{1} << (word % 64);
  }
  void finish() {
    uint32_t count = 0;
    for (Block& block : blocks_) {
      block.before = count;
      count += uint32_t(bitsSet(block.bits));
    }
  }
  // The ordinal of the node at `word`; Error (Internal) when no node starts there (the
  // callers' references were checked: it is this program's fault).
  uint32_t ordinal(uint64_t word) const {
    const uint64_t block = word / 64, bit = uint64_t{1} << (word % 64);
    if (block >= blocks_.size() || !(blocks_[block].bits & bit))
      throw Error(ErrorKind::Internal, "a reference to no node start of the level below");
    return blocks_[block].before + uint32_t(bitsSet(blocks_[block].bits & (bit - 1)));
  }
  // Asks for the block ordinal(word) reads (clamped: a prefetch under a branch is dropped).
  void prefetch(uint64_t word) const {
    prefetchLine(blocks_.data() + std::min<uint64_t>(word / 64, blocks_.size()));
  }
  uint64_t bytes() const { return blocks_.size() * sizeof(Block); }
  // `f(word)` for each node's first word, in order (by ordinal).
  template <class F>
  void forEachStart(F f) const {
    for (size_t b = 0; b < blocks_.size(); ++b)
      for (uint64_t w = blocks_[b].bits; w; w &= w - 1)
        f(uint64_t(b) * 64 + uint64_t(std::countr_zero(w)));
  }

 private:
  struct Block {
    uint64_t bits = 0;    // a bit per word: a node starts there
    uint32_t before = 0;  // nodes starting in the blocks before
  };
  std::vector<Block> blocks_;
};

}  // namespace svodag
