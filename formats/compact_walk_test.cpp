// The compact levels walked in place give the plain DAG's tree counts and voxels.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <functional>

#include "core/error.h"
#include "core/reduce.h"
#include "formats/colour_attribute.h"
#include "formats/compact.h"
#include "formats/compact_walk.h"
#include "formats/svdag.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

TEST(CompactWalk, CountsAndVoxelsAreThePlainDags) {
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("svodag-compact-walk-" + std::to_string(::getpid()) + ".svdag"))
                               .string();
  for (int depth : {3, 4, 6, 9})
    for (uint64_t seed : {1, 2, 3})
      for (SymmetryGroup group : {SymmetryGroup::Reflections, SymmetryGroup::Full}) {
        const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(depth, seed)));
        writeCompactSvdag(path, dag.view(), group, {}, "{}");
        const SvdagFile file = SvdagFile::open(path, false);
        ASSERT_TRUE(file.contents().decoded == nullptr);  // nothing expanded
        const auto& levels = file.contents().compactLevels;
        const TreeCounts plain = countTree(dag.view()), compact = countCompactTree(depth, levels);
        EXPECT_EQ(compact.svoNodesPerLevel, plain.svoNodesPerLevel) << depth << " " << seed;
        EXPECT_EQ(compact.voxels, plain.voxels);
        EXPECT_EQ(decodeCompactDag(depth, levels), decodeDag(dag.view())) << depth << " " << seed;
      }
  std::filesystem::remove(path);
}

TEST(CompactWalk, LevelCountsAreTheReducedDagsAndTheEncodersBytes) {
  // svodag info of a compact file prints these, read in place: the reduced DAG's nodes and
  // children per level, the bytes and widths the encoder wrote.
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("svodag-compact-levels-" + std::to_string(::getpid()) + ".svdag"))
                               .string();
  for (int depth : {3, 4, 6, 9})
    for (uint64_t seed : {1, 2})
      for (SymmetryGroup group : {SymmetryGroup::Reflections, SymmetryGroup::Full}) {
        const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(depth, seed)));
        writeCompactSvdag(path, dag.view(), group, {}, "{}");
        const SvdagFile file = SvdagFile::open(path, false);
        const std::vector<CompactLevelCounts> counts =
            countCompactLevels(file.contents().compactLevels);
        const SymDag reduced = symmetricDagOf(dag.view(), group);
        const CompactLevels encoded = encodeCompact(reduced);
        ASSERT_EQ(counts.size(), size_t(reduced.levelCount()));
        bool anyFollows = false;
        for (size_t l = 0; l < counts.size(); ++l) {
          const std::string where =
              std::to_string(depth) + " " + std::to_string(seed) + " level " + std::to_string(l);
          EXPECT_EQ(counts[l].bytes, encoded.levels[l].size()) << where;
          EXPECT_EQ(counts[l].nodes, encoded.nodes[l]) << where;
          EXPECT_EQ(counts[l].leaves, l + 1 == counts.size()) << where;
          if (counts[l].leaves) {
            EXPECT_EQ(counts[l].nodes, reduced.leaves.size()) << where;
            EXPECT_EQ(counts[l].referenceCount(), 0u) << where;
            continue;
          }
          const SymLevel& level = reduced.interior[l];
          EXPECT_EQ(counts[l].nodes, level.nodeCount()) << where;
          EXPECT_EQ(counts[l].referenceCount(), level.children.size()) << where;
          const uint8_t* prefix = encoded.levels[l].data();
          EXPECT_EQ(counts[l].layout, prefix[compact::kLayoutByte]) << where;
          EXPECT_EQ(counts[l].widths[1], prefix[0]) << where;
          EXPECT_EQ(counts[l].widths[2], prefix[1]) << where;
          const bool follows = counts[l].layout == compact::kLayoutFollows;
          EXPECT_EQ(counts[l].widths[3],
                    follows ? (group == SymmetryGroup::Full ? 6 : 3) : int(prefix[2]))
              << where;
          // Each node is its 16-bit header and its references' stored bits, padded to a byte.
          uint64_t bits = 16 * counts[l].nodes;
          for (int code = 1; code < 4; ++code)
            bits += counts[l].references[size_t(code)] * uint64_t(counts[l].widths[size_t(code)]);
          const uint64_t nodeBits = 8 * (counts[l].bytes - compact::kLevelPrefixBytes);
          EXPECT_LE(bits, nodeBits) << where;
          EXPECT_GT(bits + 8 * counts[l].nodes, nodeBits) << where;
          anyFollows = anyFollows || (follows && counts[l].references[3] > 0);
        }
        if (depth == 9) EXPECT_TRUE(anyFollows) << "no level shows the follows count";
      }
  std::filesystem::remove(path);
}

TEST(CompactWalk, LevelsRewrittenAfterValidationAreWalkedWithinThem) {
  // export --vdb walks a mapped file after its validation (and the open the colour counts); one
  // rewritten in place meanwhile
  // was exit 70 (a node now empty), a write past the counts (a reference out of range) or a
  // walk of every path (each node's children all node 0). Now each walk ends within the
  // levels, within the nodes the valid file has, and throwIfChanged voids it.
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("svodag-compact-rewrite-" + std::to_string(::getpid()) + ".svdag"))
                               .string();
  const int depth = 9;
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(depth, 1)));
  writeCompactSvdag(path, dag.view(), SymmetryGroup::Full, {}, "{}");
  const SvdagFile file = SvdagFile::open(path, false);
  const std::vector<std::span<const uint8_t>>& valid = file.contents().compactLevels;
  uint64_t nodes = 0;
  for (uint64_t n : countCompactTree(depth, valid).svoNodesPerLevel) nodes += n;
  EXPECT_EQ(decodeCompactDag(depth, valid, nodes), decodeDag(dag.view()));
  using Level = std::vector<uint8_t>;
  const std::vector<std::pair<std::string, std::function<void(Level&)>>> rewrites = {
      {"ones", [](Level& b) { std::fill(b.begin() + 8, b.end(), uint8_t(0xff)); }},
      {"zeros", [](Level& b) { std::fill(b.begin() + 8, b.end(), uint8_t(0)); }},
      {"full nodes of node 0",
       [](Level& b) {
         std::fill(b.begin() + 8, b.end(), uint8_t(0));
         for (size_t at = 8; at + 1 < b.size(); at += 16) b[at] = b[at + 1] = 0xff;
       }},
      {"prefix", [](Level& b) { std::fill(b.begin(), b.begin() + 8, uint8_t(0xff)); }},
      {"references all ones, the nodes kept",
       [](Level& b) {
         std::vector<bool> header(b.size(), false);
         walkCompactNodes(
             std::span<const uint8_t>(b), [](uint64_t, const char*) {},
             [&](uint64_t at) { header[8 + at] = header[9 + at] = true; },
             [](uint64_t, uint64_t) {});
         for (size_t i = 8; i < b.size(); ++i)
           if (!header[i]) b[i] = 0xff;
       }},
  };
  for (size_t l = 0; l < valid.size(); ++l)
    for (const auto& [what, rewrite] : rewrites) {
      std::vector<Level> owned;
      for (const auto& level : valid) owned.emplace_back(level.begin(), level.end());
      if (l + 1 == valid.size() && (what == "prefix" || what.starts_with("references")))
        continue;  // the leaves have no prefix and no references
      rewrite(owned[l]);
      const std::vector<std::span<const uint8_t>> levels(owned.begin(), owned.end());
      EXPECT_NO_THROW(countCompactTree(depth, levels)) << "level " << l << ", " << what;
      VoxelSet set;
      EXPECT_NO_THROW(set = decodeCompactDag(depth, levels, nodes))
          << "level " << l << ", " << what;
      EXPECT_LE(set.bricks.size(), nodes) << "level " << l << ", " << what;
      // The colour counts' walk at open: a fault may throw (the open then names the change),
      // an index must not leave its arrays.
      try {
        countCompactCells(depth, levels);
      } catch (const Error&) {
      }
    }
  std::filesystem::remove(path);
}

// Levels at the limits of each layout, made by hand (an encoder never writes
// references of 64 bits: no level holds 2^58 nodes): countCompactLevels
// counts each code's references at its stored width, a reference that
// straddles a ninth byte included, and under layout 1 every child but the
// first following a sibling.
TEST(CompactWalk, LevelCountsAtTheWidthsLimits) {
  // Octant o's code in bits 2o..2o+1 of the 16-bit header.
  const auto node = [](std::vector<uint8_t>& level, const std::array<int, 8>& codes,
                       const std::array<int, 4>& width) {
    uint32_t header = 0;
    uint64_t bits = 16;
    for (int o = 0; o < 8; ++o) header |= uint32_t(codes[size_t(o)]) << (2 * o);
    for (int code : codes) bits += uint64_t(width[size_t(code)]);
    std::vector<uint8_t> bytes((bits + 7) / 8, 0xA5);  // the references' bits: any
    bytes[0] = uint8_t(header), bytes[1] = uint8_t(header >> 8);
    level.insert(level.end(), bytes.begin(), bytes.end());
  };
  // Layout 0: widths 62, 63, 64; two nodes of eight children.
  std::vector<uint8_t> wide = {62, 63, 64, 48, 0, compact::kLayoutWidths, 0, 0};
  node(wide, {1, 2, 3, 3, 2, 1, 1, 3}, {0, 62, 63, 64});
  node(wide, {3, 3, 3, 3, 3, 3, 3, 3}, {0, 62, 63, 64});
  // Layout 1: widths 1 and 64, code 3 follows (its 6 transform bits stored).
  std::vector<uint8_t> follows = {1, 64, 0, 48, 0, compact::kLayoutFollows, 0, 0};
  node(follows, {1, 3, 3, 3, 3, 3, 3, 3}, {0, 1, 64, 6});
  node(follows, {0, 0, 0, 0, 0, 0, 0, 2}, {0, 1, 64, 6});
  const std::vector<uint8_t> leaves(24, 0xFF);
  const std::vector<CompactLevelCounts> counts =
      countCompactLevels({std::span<const uint8_t>(wide), std::span<const uint8_t>(follows),
                          std::span<const uint8_t>(leaves)});
  ASSERT_EQ(counts.size(), 3u);
  EXPECT_EQ(counts[0].nodes, 2u);
  EXPECT_EQ(counts[0].bytes, 8 + 65 + 66u);  // 16 + 3*62 + 2*63 + 3*64 bits; 16 + 8*64
  EXPECT_EQ(counts[0].layout, compact::kLayoutWidths);
  EXPECT_EQ(counts[0].widths, (std::array<int, 4>{0, 62, 63, 64}));
  EXPECT_EQ(counts[0].references, (std::array<uint64_t, 4>{0, 3, 2, 11}));
  EXPECT_EQ(counts[1].nodes, 2u);
  EXPECT_EQ(counts[1].layout, compact::kLayoutFollows);
  EXPECT_EQ(counts[1].widths, (std::array<int, 4>{0, 1, 64, 6}));
  EXPECT_EQ(counts[1].references, (std::array<uint64_t, 4>{0, 1, 1, 7}));
  EXPECT_EQ(counts[1].referenceCount(), 9u);
  EXPECT_TRUE(counts[2].leaves);
  EXPECT_EQ(counts[2].nodes, 3u);
}

}  // namespace svodag
