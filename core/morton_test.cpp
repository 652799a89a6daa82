#include "core/morton.h"

#include <gtest/gtest.h>

#include <random>

namespace svodag {

TEST(Morton, InterleavesXLowest) {
  EXPECT_EQ(mortonEncode({1, 0, 0}), 1u);
  EXPECT_EQ(mortonEncode({0, 1, 0}), 2u);
  EXPECT_EQ(mortonEncode({0, 0, 1}), 4u);
  EXPECT_EQ(mortonEncode({3, 0, 0}), 9u);
  EXPECT_EQ(mortonEncode({2, 2, 2}), 56u);
}

TEST(Morton, RoundTripsAtDepth21) {
  std::mt19937_64 rng(7);
  const uint32_t max = (1u << kMaxDepth) - 1;
  for (int i = 0; i < 100000; ++i) {
    const VoxelCoord c{uint32_t(rng()) & max, uint32_t(rng()) & max, uint32_t(rng()) & max};
    EXPECT_EQ(mortonDecode(mortonEncode(c)), c);
  }
  EXPECT_EQ(mortonEncode({max, max, max}), (uint64_t{1} << 63) - 1);
}

TEST(Morton, BrickBitsAreTheLowSixBits) {
  const uint64_t key = mortonEncode({13, 6, 9});
  EXPECT_EQ(brickKeyOfVoxel(key), mortonEncode({13 / 4, 6 / 4, 9 / 4}));
  EXPECT_EQ(brickBitOfVoxel(key), int(mortonEncode({13 % 4, 6 % 4, 9 % 4})));
}

}  // namespace svodag
