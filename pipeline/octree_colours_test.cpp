// Every octree node's colour, reached through the DAG's per-node counts,
// against the mean of its voxels computed from the voxel set directly.
#include "pipeline/octree_colours.h"

#include <gtest/gtest.h>

#include <map>
#include <random>
#include <set>

#include "core/svo.h"
#include "formats/mesh/surface_colour.h"
#include "core/reduce.h"

namespace svodag {

namespace {

struct Case {
  VoxelSet set;
  Dag dag;
  OctreeNodeCounts counts;
  VoxelLinearColours voxels;
  std::map<uint64_t, size_t> indexOfKey;  // voxel key -> canonical index
};

Case makeCase(const VoxelSet& set,
              const std::function<std::array<uint16_t, 3>(uint64_t key, bool& known)>& colourOf) {
  Case c;
  c.set = set;
  c.dag = reduceToDag(buildSvo(set));
  c.counts = countOctreeNodes(c.dag.view());
  const std::vector<uint64_t> keys = voxelKeys(set);
  for (size_t i = 0; i < keys.size(); ++i) {
    bool known = true;
    c.voxels.rgb.push_back(colourOf(keys[i], known));
    c.voxels.known.push_back(known ? 1 : 0);
    c.indexOfKey[keys[i]] = i;
  }
  return c;
}

// The expected colour of the octree node at (level, cell): the mean of its
// known voxels; with none, its parent's.
std::array<uint16_t, 3> expectedLinear(const Case& c, int level, VoxelCoord cell) {
  const int shift = c.set.depth - level;
  uint64_t sum[3] = {0, 0, 0}, known = 0;
  for (const auto& [key, index] : c.indexOfKey) {
    const VoxelCoord v = mortonDecode(key);
    if ((v.x >> shift) != cell.x || (v.y >> shift) != cell.y || (v.z >> shift) != cell.z ||
        !c.voxels.known[index])
      continue;
    for (int k = 0; k < 3; ++k) sum[k] += c.voxels.rgb[index][size_t(k)];
    ++known;
  }
  if (known == 0)
    return level == 0 ? std::array<uint16_t, 3>{65535, 65535, 65535}
                      : expectedLinear(c, level - 1, {cell.x >> 1, cell.y >> 1, cell.z >> 1});
  std::array<uint16_t, 3> out;
  for (int k = 0; k < 3; ++k) out[size_t(k)] = uint16_t((sum[k] + known / 2) / known);
  return out;
}

Srgb8 toSrgb8(const std::array<uint16_t, 3>& linear) {
  return {linearToSrgb8(float(linear[0] / 65535.0)), linearToSrgb8(float(linear[1] / 65535.0)),
          linearToSrgb8(float(linear[2] / 65535.0))};
}

// Every cell of every level: an occupied one has the expected colour at a
// distinct index, an empty one no index.
void checkEveryNode(const Case& c) {
  const std::vector<Srgb8> colours = octreeColours(c.dag.view(), c.counts, c.voxels);
  ASSERT_EQ(colours.size(), c.counts.total());
  std::set<int64_t> seen;
  for (int level = 0; level <= c.set.depth; ++level) {
    std::set<uint64_t> occupied;
    for (const auto& [key, index] : c.indexOfKey)
      occupied.insert(key >> (3 * (c.set.depth - level)));
    const uint32_t size = uint32_t{1} << level;
    for (uint32_t x = 0; x < size; ++x)
      for (uint32_t y = 0; y < size; ++y)
        for (uint32_t z = 0; z < size; ++z) {
          const int64_t index = octreeNodeIndex(c.dag.view(), c.counts, level, {x, y, z});
          if (!occupied.count(mortonEncode({x, y, z}))) {
            EXPECT_EQ(index, -1) << "level " << level;
            continue;
          }
          ASSERT_GE(index, 0);
          ASSERT_LT(uint64_t(index), colours.size());
          EXPECT_TRUE(seen.insert(index).second) << "index " << index << " twice";
          EXPECT_EQ(colours[size_t(index)], toSrgb8(expectedLinear(c, level, {x, y, z})))
              << "level " << level << " cell " << x << " " << y << " " << z;
        }
  }
  EXPECT_EQ(seen.size(), colours.size());  // every index is a node's
}

}  // namespace

TEST(OctreeColours, EveryNodeIsTheMeanOfItsVoxelsThroughTheCounts) {
  std::mt19937 rng(3);
  std::vector<uint64_t> keys;
  for (int i = 0; i < 300; ++i) keys.push_back(rng() % (uint64_t{1} << 15));  // depth 5
  const Case c = makeCase(voxelSetFromKeys(5, keys), [&](uint64_t, bool& known) {
    known = rng() % 5 != 0;  // some voxels no coloured surface reached
    return std::array<uint16_t, 3>{uint16_t(rng()), uint16_t(rng()), uint16_t(rng())};
  });
  checkEveryNode(c);
}

TEST(OctreeColours, ASharedDagNodeHasTheColoursOfEachPlace) {
  // The same shape in two octants of the root, red in one and blue in the
  // other: the DAG keeps one subtree, the colours two.
  std::vector<uint64_t> keys;
  for (uint64_t k : {0u, 1u, 9u, 100u, 511u, 4000u})
    keys.push_back(k), keys.push_back(k | uint64_t{7} << 12);
  const Case c = makeCase(voxelSetFromKeys(5, keys), [](uint64_t key, bool& known) {
    known = true;
    return key >> 12 ? std::array<uint16_t, 3>{0, 0, 65535} : std::array<uint16_t, 3>{65535, 0, 0};
  });
  ASSERT_EQ(interiorNodeCount(c.dag.interior[0]), 1u);
  ASSERT_EQ(interiorNodeCount(c.dag.interior[1]), 1u);  // both octants share one node
  checkEveryNode(c);
  const std::vector<Srgb8> colours = octreeColours(c.dag.view(), c.counts, c.voxels);
  EXPECT_EQ(colours[size_t(octreeNodeIndex(c.dag.view(), c.counts, 1, {0, 0, 0}))],
            (Srgb8{255, 0, 0}));
  EXPECT_EQ(colours[size_t(octreeNodeIndex(c.dag.view(), c.counts, 1, {1, 1, 1}))],
            (Srgb8{0, 0, 255}));
  EXPECT_EQ(colours[0], toSrgb8({32768, 0, 32768}));  // the root: the mean in linear light
}

TEST(OctreeColours, VoxelColoursComeFromTheSumsInTheSetsOrder) {
  const VoxelSet set = voxelSetFromKeys(3, {5, 64, 65, 300});
  std::vector<ColourSum> sums(3);
  sums[0].key = 2;  // a cell outside the set: left out
  sums[0].weight = 1, sums[0].rgb[0] = 1;
  sums[1].key = 64, sums[1].weight = 4, sums[1].rgb[0] = 4 * 1000, sums[1].rgb[1] = 4 * 7;
  sums[2].key = 300, sums[2].weight = 2, sums[2].rgb[2] = 2 * 65535;
  const VoxelLinearColours v = voxelColoursOf(set, sums);
  EXPECT_EQ(v.known, (std::vector<uint8_t>{0, 1, 0, 1}));
  EXPECT_EQ(v.rgb[1], (std::array<uint16_t, 3>{1000, 7, 0}));
  EXPECT_EQ(v.rgb[3], (std::array<uint16_t, 3>{0, 0, 65535}));
}

}  // namespace svodag
