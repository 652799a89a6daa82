#include "core/voxel_set.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>

#include "core/error.h"
#include "core/svo.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

TEST(VoxelSet, FromKeysIsCanonicalWhateverTheOrder) {
  std::mt19937_64 rng(3);
  std::vector<uint64_t> keys;
  for (int i = 0; i < 5000; ++i) keys.push_back(rng() % (uint64_t{1} << 24));
  const VoxelSet a = voxelSetFromKeys(8, keys);
  std::shuffle(keys.begin(), keys.end(), rng);
  keys.insert(keys.end(), keys.begin(), keys.begin() + 100);  // duplicates
  const VoxelSet b = voxelSetFromKeys(8, keys);
  EXPECT_EQ(a, b);
  EXPECT_NO_THROW(checkCanonical(a, "a"));
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  EXPECT_EQ(voxelKeys(a), keys);
  EXPECT_EQ(a.voxelCount(), keys.size());
}

TEST(VoxelSet, CheckCanonicalRejectsBrokenSets) {
  VoxelSet set = testing::voxelsAt(4, {{1, 2, 3}, {15, 15, 15}});
  ASSERT_EQ(set.bricks.size(), 2u);
  VoxelSet unsorted = set;
  std::swap(unsorted.bricks[0], unsorted.bricks[1]);
  EXPECT_THROW(checkCanonical(unsorted, "x"), Error);
  VoxelSet empty = set;
  empty.bricks[0].mask = 0;
  EXPECT_THROW(checkCanonical(empty, "x"), Error);
  VoxelSet outside = set;
  outside.bricks[1].key = 64;  // depth 4 has 4^3 = 64 bricks
  EXPECT_THROW(checkCanonical(outside, "x"), Error);
}

TEST(Svo, RoundTripsAndIsBreadthFirst) {
  const VoxelSet set = testing::randomSurfaceVoxels(7, 11);
  const Svo svo = buildSvo(set);
  EXPECT_EQ(svoVoxels(svo), set);
  ASSERT_EQ(svo.levelCount(), 6);
  EXPECT_EQ(svo.interior[0].size(), 1u);
  // Children are contiguous and every level's child count matches the next level.
  for (int l = 0; l + 1 < svo.levelCount(); ++l) {
    size_t expectedFirst = 0;
    for (const SvoNode& n : svo.interior[l]) {
      EXPECT_EQ(n.firstChild, expectedFirst);
      expectedFirst += std::popcount(n.childMask);
    }
    EXPECT_EQ(expectedFirst,
              l + 2 < svo.levelCount() ? svo.interior[l + 1].size() : svo.leaves.size());
  }
}

TEST(Svo, EmptySetHasEmptyLevels) {
  VoxelSet empty;
  empty.depth = 5;
  const Svo svo = buildSvo(empty);
  EXPECT_TRUE(svo.interior[0].empty());
  EXPECT_EQ(svoVoxels(svo), empty);
}

}  // namespace svodag
