#include "core/reduce.h"

#include <gtest/gtest.h>

#include <bit>
#include <map>
#include <set>

#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

// Distinct subtrees per level computed the slow, obvious way: the content of
// a node is the list of its voxels relative to the node. An oracle that
// shares no code with the reduction.
std::vector<uint64_t> distinctSubtreesPerLevel(const VoxelSet& set) {
  const std::vector<uint64_t> keys = voxelKeys(set);
  std::vector<uint64_t> counts;
  for (int l = 0; l <= set.depth - 2; ++l) {
    const int lowBits = 3 * (set.depth - l);
    std::map<uint64_t, std::vector<uint64_t>> nodes;
    for (uint64_t k : keys) nodes[k >> lowBits].push_back(k & ((uint64_t{1} << lowBits) - 1));
    std::set<std::vector<uint64_t>> distinct;
    for (auto& [key, content] : nodes) distinct.insert(content);
    counts.push_back(distinct.size());
  }
  return counts;
}

uint64_t constantHash(std::span<const uint32_t>) { return 42; }
uint64_t weakHash(std::span<const uint32_t> node) { return node[0] & 3; }

}  // namespace

TEST(Reduce, DecodesToTheSameVoxels) {
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    const VoxelSet set = testing::randomSurfaceVoxels(8, seed);
    const Dag dag = reduceToDag(buildSvo(set));
    EXPECT_EQ(decodeDag(dag.view()), set);
    EXPECT_EQ(countTree(dag.view()).voxels, set.voxelCount());
  }
}

TEST(Reduce, ExpandsBackIntoTheTreeItWasReducedFrom) {
  // svoOfDag gives, node for node, the tree buildSvo makes from the
  // decoded voxels, without decoding them.
  for (uint64_t seed = 1; seed <= 12; ++seed)
    for (const int depth : {3, 4, 6, 8}) {
      const VoxelSet set = testing::randomSurfaceVoxels(depth, seed);
      const Svo svo = buildSvo(set);
      const Svo expanded = svoOfDag(reduceToDag(svo).view());
      EXPECT_EQ(expanded.depth, svo.depth);
      EXPECT_EQ(expanded.interior, svo.interior) << seed << " " << depth;
      EXPECT_EQ(expanded.leaves, svo.leaves) << seed << " " << depth;
    }
  const Svo none = svoOfDag(reduceToDag(buildSvo(VoxelSet{6, {}})).view());
  EXPECT_EQ(none.interior.size(), 4u);
  for (const auto& level : none.interior) EXPECT_TRUE(level.empty());
  EXPECT_TRUE(none.leaves.empty());
}

TEST(Reduce, IsMinimalAgainstABruteForceOracle) {
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    const VoxelSet set = testing::randomSurfaceVoxels(6, seed, 2, 20);
    const Dag dag = reduceToDag(buildSvo(set));
    EXPECT_EQ(dagNodesPerLevel(dag.view()), distinctSubtreesPerLevel(set)) << "seed " << seed;
    EXPECT_EQ(findMinimalityFault(dag.view()), "");
  }
}

TEST(Reduce, MergesRepeatedSubtrees) {
  // The same 4^3 pattern in eight octants: one leaf, one node per level.
  std::vector<uint64_t> keys;
  for (uint32_t ox = 0; ox < 2; ++ox)
    for (uint32_t oy = 0; oy < 2; ++oy)
      for (uint32_t oz = 0; oz < 2; ++oz) keys.push_back(mortonEncode({ox * 4 + 1, oy * 4 + 2, oz * 4 + 3}));
  const Dag dag = reduceToDag(buildSvo(voxelSetFromKeys(3, keys)));
  EXPECT_EQ(dagNodesPerLevel(dag.view()), (std::vector<uint64_t>{1, 1}));
  EXPECT_EQ(dag.interior[0], (std::vector<uint32_t>{0xff, 0, 0, 0, 0, 0, 0, 0, 0}));
}

TEST(Reduce, CollidingHashGivesTheSameDag) {
  const VoxelSet set = testing::randomSurfaceVoxels(7, 9);
  const Svo svo = buildSvo(set);
  const Dag reference = reduceToDag(svo);
  EXPECT_EQ(reduceToDag(svo, constantHash), reference);
  EXPECT_EQ(reduceToDag(svo, weakHash), reference);
}

TEST(Reduce, LevelsAreSortedStrictly) {
  // Strict order per level is what makes the bytes a function of the voxels
  // alone (Build.TriangleOrderDoesNotChangeTheBytes checks it end to end).
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(8, 21)));
  for (size_t i = 1; i < dag.leaves.size(); ++i) EXPECT_LT(dag.leaves[i - 1], dag.leaves[i]);
  for (const auto& words : dag.interior) {
    std::vector<std::vector<uint32_t>> nodes;
    for (size_t at = 0; at < words.size(); at += 1 + std::popcount(words[at] & 0xff))
      nodes.emplace_back(words.begin() + at, words.begin() + at + 1 + std::popcount(words[at] & 0xff));
    for (size_t i = 1; i < nodes.size(); ++i) EXPECT_LT(nodes[i - 1], nodes[i]);
  }
}

TEST(Reduce, MinimalityFaultsAreFound) {
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(6, 4)));
  ASSERT_GE(dag.leaves.size(), 3u);
  Dag unsorted = dag;
  std::swap(unsorted.leaves[0], unsorted.leaves[1]);
  EXPECT_NE(findMinimalityFault(unsorted.view()).find("leaf 1 is not after leaf 0"), std::string::npos);
  Dag unreferenced = dag;
  ASSERT_LT(dag.leaves.back(), ~uint64_t{0});
  unreferenced.leaves.push_back(~uint64_t{0});  // larger than every mask in use, so still sorted
  EXPECT_NE(findMinimalityFault(unreferenced.view()).find("never referenced"), std::string::npos);
}

}  // namespace svodag
