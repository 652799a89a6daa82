#include "pipeline/brick_map.h"

#include <algorithm>
#include <bit>

namespace svodag {

void radixSortBricks(std::vector<Brick>& bricks, std::vector<Brick>& scratch) {
  uint64_t largest = 0;
  for (const Brick& b : bricks) largest = std::max(largest, b.key);
  constexpr int kBits = 11;
  const int passes = (std::bit_width(largest) + kBits - 1) / kBits;
  scratch.resize(bricks.size());
  for (int pass = 0; pass < passes; ++pass) {
    const int shift = pass * kBits;
    std::vector<size_t> start(size_t{1} << kBits, 0);
    for (const Brick& b : bricks) ++start[(b.key >> shift) & ((1u << kBits) - 1)];
    size_t sum = 0;
    for (size_t& s : start) {
      const size_t count = s;
      s = sum;
      sum += count;
    }
    for (const Brick& b : bricks) scratch[start[(b.key >> shift) & ((1u << kBits) - 1)]++] = b;
    bricks.swap(scratch);
  }
}

}  // namespace svodag
