#include "core/symmetry.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <numeric>
#include <random>

#include "core/error.h"
#include "core/reduce.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

constexpr SymmetryGroup kGroups[] = {SymmetryGroup::Reflections, SymmetryGroup::Full};

Dag dagOf(const VoxelSet& set) { return reduceToDag(buildSvo(set)); }

// The voxel set under transform t, voxel by voxel.
VoxelSet transformedSet(const VoxelSet& set, int t) {
  std::vector<uint64_t> keys;
  for (uint64_t key : voxelKeys(set)) {
    const VoxelCoord c = mortonDecode(key);
    const uint32_t in[3] = {c.x, c.y, c.z};
    // Move the voxel as its octant moves at every level: octant bits per axis.
    uint32_t out[3] = {0, 0, 0};
    for (int b = 0; b < set.depth; ++b) {
      const int o = int(in[0] >> b & 1) | int(in[1] >> b & 1) << 1 | int(in[2] >> b & 1) << 2;
      const int q = transformOctant(t, o);
      for (int i = 0; i < 3; ++i) out[i] |= uint32_t(q >> i & 1) << b;
    }
    keys.push_back(mortonEncode({out[0], out[1], out[2]}));
  }
  return voxelSetFromKeys(set.depth, keys);
}

// The same DAG with each level's nodes in a shuffled order (still a valid,
// fully referenced DAG, no longer sorted).
Dag shuffled(const Dag& dag, uint64_t seed) {
  std::mt19937_64 rng(seed);
  Dag out = dag;
  std::vector<uint64_t> newRef(dag.leaves.size());
  {
    std::vector<uint32_t> perm(dag.leaves.size());
    std::iota(perm.begin(), perm.end(), 0u);
    std::shuffle(perm.begin(), perm.end(), rng);
    for (size_t k = 0; k < perm.size(); ++k) {
      out.leaves[k] = dag.leaves[perm[k]];
      newRef[perm[k]] = k;
    }
  }
  for (int l = int(dag.interior.size()) - 1; l >= 0; --l) {
    const std::vector<uint32_t>& words = dag.interior[l];
    std::vector<size_t> starts;
    for (size_t at = 0; at < words.size(); at += 1 + std::popcount(childMaskOf(words[at])))
      starts.push_back(at);
    if (l > 0) std::shuffle(starts.begin(), starts.end(), rng);
    std::vector<uint64_t> refHere(words.size());
    std::vector<uint32_t>& level = out.interior[l];
    level.clear();
    for (size_t at : starts) {
      refHere[at] = level.size();
      level.push_back(words[at]);
      for (int c = 0, n = std::popcount(childMaskOf(words[at])); c < n; ++c)
        level.push_back(uint32_t(newRef[words[at + 1 + c]]));
    }
    newRef = std::move(refHere);
  }
  return out;
}

}  // namespace

TEST(Symmetry, TransformsFormTheGroupOfTheCube) {
  for (int a = 0; a < 48; ++a) {
    EXPECT_EQ(composeTransforms(a, inverseTransform(a)), 0);
    EXPECT_EQ(composeTransforms(inverseTransform(a), a), 0);
    for (int b = 0; b < 48; ++b) {
      const uint64_t m = 0x0123456789abcdefULL * uint64_t(a + 3 * b + 1);
      EXPECT_EQ(transformBrick(composeTransforms(a, b), m),
                transformBrick(a, transformBrick(b, m)));
      EXPECT_EQ(std::popcount(transformBrick(a, m)), std::popcount(m));
    }
  }
  // 0..7 are the reflections: they map each octant's axis bits to themselves or their complement.
  for (int t = 0; t < 8; ++t) EXPECT_EQ(transformOctant(t, 0), t);
  // x <-> y swaps bits 0 and 1 of a brick index.
  EXPECT_EQ(transformBrick(16, 1ull << 1), 1ull << 2) << "permutation {0,2,1}: y takes z";
}

// transformBrick moves whole words (delta swaps); it must move each bit
// where the coordinate definition (transformBrickBit) says, for every
// transform, on random bricks, the full and the empty one.
TEST(Symmetry, BrickMovesAgreeWithTheCoordinateDefinition) {
  std::mt19937_64 random(20);
  std::vector<uint64_t> masks = {0, ~uint64_t{0}, 1, uint64_t{1} << 63};
  for (int i = 0; i < 200; ++i) masks.push_back(random() & random());
  for (int t = 0; t < 48; ++t)
    for (uint64_t m : masks) {
      uint64_t expected = 0;
      for (int bit = 0; bit < 64; ++bit)
        if (m >> bit & 1) expected |= uint64_t{1} << transformBrickBit(t, bit);
      ASSERT_EQ(transformBrick(t, m), expected) << "transform " << t << ", brick " << m;
    }
}

TEST(Symmetry, RoundTripGivesThePlainDagBack) {
  for (int depth : {3, 5, 8})
    for (uint64_t seed = 1; seed <= 3; ++seed) {
      const Dag dag = dagOf(testing::randomSurfaceVoxels(depth, seed));
      for (SymmetryGroup g : kGroups) {
        const SymDag sym = symmetricDagOf(dag.view(), g);
        EXPECT_EQ(findSymmetricMinimalityFault(sym), "") << "depth " << depth << " seed " << seed;
        EXPECT_EQ(plainDagOf(sym), dag)
            << "depth " << depth << " seed " << seed << " group " << groupSize(g);
      }
    }
}

TEST(Symmetry, MirrorImagesShareEveryNode) {
  const VoxelSet set = testing::randomSurfaceVoxels(7, 11);
  for (SymmetryGroup g : kGroups) {
    const SymDag reference = symmetricDagOf(dagOf(set).view(), g);
    for (int t = 1; t < groupSize(g); ++t) {
      const VoxelSet image = transformedSet(set, t);
      ASSERT_NE(image, set);
      SymDag sym = symmetricDagOf(dagOf(image).view(), g);
      EXPECT_EQ(plainDagOf(sym), dagOf(image));
      EXPECT_EQ(sym.rootTransform, composeTransforms(t, reference.rootTransform))
          << "transform " << t;
      sym.rootTransform = reference.rootTransform;
      EXPECT_EQ(sym, reference) << "transform " << t << ": only the root's transform may differ";
    }
  }
}

TEST(Symmetry, ReductionMergesMirroredSubtrees) {
  // One random blob in octant 0 and its mirror image in octant 1 (x flipped).
  const VoxelSet blob = testing::randomSurfaceVoxels(6, 3);
  std::vector<uint64_t> keys;
  for (uint64_t key : voxelKeys(blob)) {
    const VoxelCoord c = mortonDecode(key);
    keys.push_back(mortonEncode(c));
    keys.push_back(mortonEncode({127 - c.x, c.y, c.z}));
  }
  const Dag dag = dagOf(voxelSetFromKeys(7, keys));
  const SymDag sym = symmetricDagOf(dag.view(), SymmetryGroup::Reflections);
  EXPECT_EQ(sym.interior[1].nodeCount(), 1u) << "the two halves are one node under reflection";
  EXPECT_EQ(interiorNodeCount(dag.interior[1]), 2u);
  EXPECT_EQ(plainDagOf(sym), dag);
}

TEST(Symmetry, CanonicalFormDoesNotDependOnTheInputsNodeOrder) {
  const Dag dag = dagOf(testing::randomSurfaceVoxels(8, 4));
  for (SymmetryGroup g : kGroups) {
    const SymDag reference = symmetricDagOf(dag.view(), g);
    for (uint64_t seed = 1; seed <= 3; ++seed) {
      const Dag scrambled = shuffled(dag, seed);
      ASSERT_NE(scrambled, dag);
      EXPECT_EQ(symmetricDagOf(scrambled.view(), g), reference) << "seed " << seed;
    }
  }
}

TEST(Symmetry, MinimalityCheckNamesTheFault) {
  const SymDag good =
      symmetricDagOf(dagOf(testing::randomSurfaceVoxels(6, 2)).view(), SymmetryGroup::Full);
  ASSERT_EQ(findSymmetricMinimalityFault(good), "");
  ASSERT_GE(good.leaves.size(), 2u);
  const int last = int(good.interior.size()) - 1;
  {
    SymDag bad = good;
    std::swap(bad.leaves[0], bad.leaves[1]);
    EXPECT_NE(findSymmetricMinimalityFault(bad).find("leaf level: leaf 1 is not after leaf 0"),
              std::string::npos)
        << findSymmetricMinimalityFault(bad);
  }
  {
    SymDag bad = good;
    bad.leaves[1] = bad.leaves[0];
    EXPECT_NE(findSymmetricMinimalityFault(bad).find("is not after leaf 0"), std::string::npos)
        << findSymmetricMinimalityFault(bad);
  }
  {
    SymDag bad = good;
    bad.leaves.push_back(~uint64_t{0});
    EXPECT_EQ(findSymmetricMinimalityFault(bad),
              "leaf level: leaf " + std::to_string(good.leaves.size()) + " is never referenced");
  }
  {
    SymDag bad = good;
    bad.interior[last].children[0].transform = 48;
    EXPECT_NE(findSymmetricMinimalityFault(bad).find("transform 48 is not in the group"),
              std::string::npos);
  }
  {
    SymDag bad = good;
    bad.interior[last].children[0].node = uint32_t(good.leaves.size());
    EXPECT_NE(findSymmetricMinimalityFault(bad).find("is out of range"), std::string::npos);
  }
  {
    SymDag bad = good;
    bad.rootTransform = 48;
    EXPECT_NE(findSymmetricMinimalityFault(bad).find("root transform 48"), std::string::npos);
  }
  {
    SymDag bad = good;
    bad.interior[0].masks[0] = 0;
    EXPECT_NE(findSymmetricMinimalityFault(bad).find("level 0: node 0 is empty"),
              std::string::npos);
  }
  {
    // The full reduction is not minimal under the reflections only if its
    // transforms are read as reflections: a transform above 7 is refused.
    SymDag bad = good;
    bad.group = SymmetryGroup::Reflections;
    const std::string fault = findSymmetricMinimalityFault(bad);
    EXPECT_FALSE(fault.empty());
  }
}

TEST(Symmetry, NonCanonicalNodeIsFound) {
  // The plain DAG read as a reduction with every transform the identity: its
  // nodes are not all the least of their classes.
  const Dag dag = dagOf(testing::randomSurfaceVoxels(6, 9));
  const SymDag good = symmetricDagOf(dag.view(), SymmetryGroup::Reflections);
  SymDag bad = good;
  bool changed = false;
  for (uint64_t& leaf : bad.leaves)
    if (transformBrick(1, leaf) != leaf) {
      leaf = transformBrick(1, leaf) > leaf ? transformBrick(1, leaf) : leaf;
      changed = true;
      break;
    }
  ASSERT_TRUE(changed);
  EXPECT_NE(findSymmetricMinimalityFault(bad).find("is not the least of its class"),
            std::string::npos)
      << findSymmetricMinimalityFault(bad);
}

}  // namespace svodag

namespace svodag {

TEST(Symmetry, ExpansionPastTheLimitIsRefused) {
  // Mirror images of one blob in all 8 octants: one node a level in the
  // reduction, several plain nodes each.
  const VoxelSet blob = testing::randomSurfaceVoxels(5, 8);
  std::vector<uint64_t> keys;
  for (uint64_t key : voxelKeys(blob))
    for (int t = 0; t < 8; ++t) {
      const VoxelCoord c = mortonDecode(key);
      keys.push_back(
          mortonEncode({t & 1 ? 63 - c.x : c.x, t & 2 ? 63 - c.y : c.y, t & 4 ? 63 - c.z : c.z}));
    }
  const Dag dag = reduceToDag(buildSvo(voxelSetFromKeys(6, keys)));
  const SymDag sym = symmetricDagOf(dag.view(), SymmetryGroup::Reflections);
  uint64_t plainNodes = 0;
  for (uint64_t n : dagNodesPerLevel(dag.view())) plainNodes += n;
  EXPECT_EQ(plainDagOf(sym, plainNodes, "x.svdag"), dag) << "exactly at the limit";
  try {
    plainDagOf(sym, plainNodes - 1, "x.svdag");
    ADD_FAILURE() << "expanded past the limit";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Usage);
    EXPECT_NE(std::string(e.what()).find("x.svdag: its plain DAG would hold more than"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace svodag

namespace svodag {

// The coset cache gives classOfNode's classes without it, for children whose
// classes have many different stabilizers, several to a node: the cache's
// entries are shared, so one child's table must not become another's.
TEST(Symmetry, CosetCacheGivesTheSameClasses) {
  std::mt19937_64 rng(7);
  // Leaves made symmetric under a few random transforms: many stabilizers.
  std::vector<uint64_t> stabilizers;
  for (int i = 0; i < 400; ++i) {
    uint64_t brick = rng() & rng() & rng();
    for (int k = 0, n = int(rng() % 4); k < n; ++k) brick |= transformBrick(int(rng() % 48), brick);
    const uint64_t stabilizer = classOfLeaf(SymmetryGroup::Full, brick).stabilizer;
    if (std::find(stabilizers.begin(), stabilizers.end(), stabilizer) == stabilizers.end())
      stabilizers.push_back(stabilizer);
  }
  ASSERT_GT(stabilizers.size(), 20u);  // more than a node's children: shared entries
  for (SymmetryGroup group : kGroups) {
    CosetLeast cosets;
    for (int i = 0; i < 20000; ++i) {
      const uint8_t mask = uint8_t(rng() | 1);
      SymChild kids[8];
      uint64_t kidStabilizers[8];
      for (int c = 0; c < childCount(mask); ++c) {
        kids[c] = {uint32_t(rng() % 3), uint8_t(rng() % uint64_t(groupSize(group)))};
        kidStabilizers[c] = rng() % 4 == 0 ? 1 : stabilizers[rng() % stabilizers.size()];
        if (group == SymmetryGroup::Reflections) kidStabilizers[c] &= 0xff;
      }
      const NodeClass plain = classOfNode(group, mask, kids, kidStabilizers);
      const NodeClass cached = classOfNode(group, mask, kids, kidStabilizers, &cosets);
      ASSERT_EQ(cached.representative, plain.representative) << "node " << i;
      ASSERT_EQ(cached.transform, plain.transform) << "node " << i;
      ASSERT_EQ(cached.stabilizer, plain.stabilizer) << "node " << i;
    }
  }
}

}  // namespace svodag
