#include "core/dag.h"

#include <gtest/gtest.h>

#include <map>
#include <set>

#include "core/reduce.h"
#include "core/svo.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

// The canonical DAG of a voxel set, the slow, obvious way: each level's
// nodes by key in ordered maps, their distinct contents in an ordered set
// (which is the canonical order: leaves by mask, interior nodes by their
// words), references looked up by content. Shares no code with reduceToDag.
Dag referenceDag(const VoxelSet& set) {
  Dag dag;
  dag.depth = set.depth;
  dag.interior.resize(size_t(set.depth - kBrickLog2));
  if (set.bricks.empty()) return dag;
  const std::set<uint64_t> masks = [&] {
    std::set<uint64_t> m;
    for (const Brick& b : set.bricks) m.insert(b.mask);
    return m;
  }();
  dag.leaves.assign(masks.begin(), masks.end());
  std::map<uint64_t, uint32_t> refOf;  // key of a node of the level below -> its reference
  for (const Brick& b : set.bricks)
    refOf[b.key] = uint32_t(std::distance(masks.begin(), masks.find(b.mask)));
  for (int l = set.depth - kBrickLog2 - 1; l >= 0; --l) {
    std::map<uint64_t, std::vector<uint32_t>>
        nodes;  // key -> header word, then the children's references
    for (const auto& [key, ref] : refOf) {
      std::vector<uint32_t>& words = nodes[key >> 3];
      if (words.empty()) words.push_back(0);
      words[0] |= 1u << (key & 7);
      words.push_back(ref);
    }
    std::set<std::vector<uint32_t>> distinct;
    for (const auto& [key, words] : nodes) distinct.insert(words);
    std::map<std::vector<uint32_t>, uint32_t> offsetOf;
    for (const auto& words : distinct) {
      offsetOf[words] = uint32_t(dag.interior[size_t(l)].size());
      dag.interior[size_t(l)].insert(dag.interior[size_t(l)].end(), words.begin(), words.end());
    }
    refOf.clear();
    for (const auto& [key, words] : nodes) refOf[key] = offsetOf[words];
  }
  return dag;
}

VoxelSet fullGrid(int depth) {
  std::vector<uint64_t> keys(size_t{1} << (3 * depth));
  for (size_t k = 0; k < keys.size(); ++k) keys[k] = k;
  return voxelSetFromKeys(depth, keys);
}

// Everything the core DAG says about a set, against the set itself.
void expectDescribes(const Dag& dag, const VoxelSet& set) {
  const DagView view = dag.view();
  EXPECT_EQ(dag, referenceDag(set));
  EXPECT_EQ(findMinimalityFault(view), "");
  EXPECT_EQ(decodeDag(view), set);
  const TreeCounts counts = countTree(view);
  EXPECT_EQ(counts.voxels, set.voxelCount());
  const Svo svo = buildSvo(set);
  std::vector<uint64_t> svoNodes;
  for (const auto& level : svo.interior) svoNodes.push_back(level.size());
  svoNodes.push_back(svo.leaves.size());
  EXPECT_EQ(counts.svoNodesPerLevel, svoNodes);
}

uint64_t constantHash(std::span<const uint32_t>) { return 7; }

}  // namespace

TEST(Dag, EmptySetIsEmptyLevels) {
  for (int depth : {kMinDepth, 6, kMaxDepth}) {
    const VoxelSet empty{depth, {}};
    const Dag dag = reduceToDag(buildSvo(empty));
    EXPECT_EQ(dag.view().levelCount(), depth - 1);
    for (const auto& level : dag.interior) EXPECT_TRUE(level.empty());
    EXPECT_TRUE(dag.leaves.empty());
    EXPECT_EQ(dag, referenceDag(empty));
    EXPECT_EQ(decodeDag(dag.view()), empty);
    const TreeCounts counts = countTree(dag.view());
    EXPECT_EQ(counts.voxels, 0u);
    EXPECT_EQ(counts.svoNodesPerLevel, std::vector<uint64_t>(size_t(depth - 1), 0));
  }
}

TEST(Dag, OneVoxelIsOneNodePerLevel) {
  for (int depth : {kMinDepth, 5, 10, kMaxDepth}) {
    const uint32_t far = (uint32_t{1} << depth) - 1;
    for (const VoxelCoord c :
         {VoxelCoord{0, 0, 0}, VoxelCoord{far, 0, 1}, VoxelCoord{far, far, far}}) {
      const VoxelSet set = voxelSetFromKeys(depth, {mortonEncode(c)});
      const Dag dag = reduceToDag(buildSvo(set));
      expectDescribes(dag, set);
      EXPECT_EQ(dagNodesPerLevel(dag.view()), std::vector<uint64_t>(size_t(depth - 1), 1)) << depth;
      // Each node has one child, at the octant of the voxel's key at that level.
      const uint64_t key = mortonEncode(c);
      for (int l = 0; l + 2 < depth; ++l) {
        const uint32_t octant = uint32_t(key >> (3 * (depth - 1 - l)) & 7);
        EXPECT_EQ(dag.interior[size_t(l)], (std::vector<uint32_t>{1u << octant, 0}))
            << "depth " << depth << " level " << l;
      }
      EXPECT_EQ(dag.leaves, std::vector<uint64_t>{uint64_t{1} << brickBitOfVoxel(key)});
    }
  }
}

TEST(Dag, FullGridIsOneNodePerLevel) {
  for (int depth : {kMinDepth, 4, 5}) {
    const VoxelSet set = fullGrid(depth);
    const Dag dag = reduceToDag(buildSvo(set));
    expectDescribes(dag, set);
    EXPECT_EQ(countTree(dag.view()).voxels, uint64_t{1} << (3 * depth));
    EXPECT_EQ(dag.leaves, std::vector<uint64_t>{~uint64_t{0}});
    for (const auto& level : dag.interior)
      EXPECT_EQ(level, (std::vector<uint32_t>{0xff, 0, 0, 0, 0, 0, 0, 0, 0}));
  }
}

TEST(Dag, EqualSubtreesAreShared) {
  // The same two voxels in octants 1 and 6 of the root of a 16³ grid, and
  // one voxel alone in octant 3: the two equal subtrees are one node.
  std::vector<uint64_t> keys;
  for (uint32_t octant : {1u, 6u}) {
    const VoxelCoord base{(octant & 1) * 8, (octant >> 1 & 1) * 8, (octant >> 2 & 1) * 8};
    keys.push_back(mortonEncode({base.x + 1, base.y + 2, base.z + 3}));
    keys.push_back(mortonEncode({base.x + 5, base.y + 6, base.z + 7}));
  }
  keys.push_back(mortonEncode({8 + 4, 8 + 0, 0}));  // octant 3
  const VoxelSet set = voxelSetFromKeys(4, keys);
  const Dag dag = reduceToDag(buildSvo(set));
  expectDescribes(dag, set);
  const std::vector<uint32_t>& root = dag.interior[0];
  ASSERT_EQ(root.size(), 4u);
  EXPECT_EQ(root[0], (1u << 1) | (1u << 3) | (1u << 6));
  EXPECT_EQ(root[1], root[3]);  // octants 1 and 6: the same node
  EXPECT_NE(root[1], root[2]);
  EXPECT_EQ(dagNodesPerLevel(dag.view()),
            (std::vector<uint64_t>{
                1, 2, 2}));  // bricks (0,0,0) and (1,1,1) of the pair hold the same mask
}

TEST(Dag, CanonicalOrderIsTheReferenceOrderWhateverTheHash) {
  // Every level sorted strictly ascending, as the reference's ordered sets
  // give it; a hash that collides on every node changes nothing.
  for (uint64_t seed = 1; seed <= 6; ++seed)
    for (int depth : {3, 5, 7}) {
      const VoxelSet set = testing::randomSurfaceVoxels(depth, seed, 2, 30);
      const Svo svo = buildSvo(set);
      const Dag dag = reduceToDag(svo);
      expectDescribes(dag, set);
      EXPECT_EQ(reduceToDag(svo, constantHash), dag) << "seed " << seed << " depth " << depth;
    }
}

TEST(Dag, InteriorNodeCountWalksTheWords) {
  EXPECT_EQ(interiorNodeCount({}), 0u);
  const std::vector<uint32_t> words{0x81, 0, 3, 0x01, 7, 0xff, 0, 1, 2, 3, 4, 5, 6, 7};
  EXPECT_EQ(interiorNodeCount(words), 3u);
  EXPECT_EQ(childMaskOf(0x1ff), 0xffu);
}

}  // namespace svodag
