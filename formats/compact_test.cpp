#include "formats/compact.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "core/error.h"
#include "formats/svdag.h"
#include "pipeline/build.h"
#include "core/reduce.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

constexpr SymmetryGroup kGroups[] = {SymmetryGroup::Reflections, SymmetryGroup::Full};

std::vector<std::span<const uint8_t>> spansOf(const CompactLevels& c) {
  std::vector<std::span<const uint8_t>> out;
  for (const auto& level : c.levels) out.emplace_back(level);
  return out;
}

// plain -> reduced -> bytes -> parsed -> plain, each step checked.
// Every layout: the writer's (1 or 2 per level) and those of the files
// written before it (0 or 1 on every level).
void expectRoundTrip(const Dag& dag, SymmetryGroup g, const std::string& what) {
  const SymDag sym = symmetricDagOf(dag.view(), g);
  for (int layout : {compact::kLayoutWidths, compact::kLayoutFollows, compact::kLayoutPerLevel}) {
    const CompactLevels bytes = encodeCompact(sym, layout);
    EXPECT_EQ(encodeCompact(sym, layout).levels, bytes.levels) << what << ": deterministic";
    for (size_t l = 0; l + 1 < bytes.levels.size(); ++l) {
      const int got = bytes.levels[l][compact::kLayoutByte];
      if (layout == compact::kLayoutPerLevel)
        EXPECT_TRUE(got == compact::kLayoutFollows || got == compact::kLayoutWidthsInParentOrder);
      else
        EXPECT_EQ(got, layout);
    }
    const SymDag parsed = parseCompact(dag.depth, spansOf(bytes), bytes.nodes, what);
    EXPECT_EQ(parsed, sym) << what;
    EXPECT_EQ(plainDagOf(parsed), dag) << what;
    const std::vector<uint8_t> buffer = compactBuffer(bytes);
    EXPECT_EQ(buffer.size(), 8 + 16 * bytes.levels.size() + bytes.bytes());
    EXPECT_EQ(parseCompactBuffer(buffer, what), sym) << what << " layout " << layout;
  }
}

std::string faultOf(std::vector<uint8_t> buffer) {
  try {
    parseCompactBuffer(buffer, "x.bin");
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Format);
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Compact, RoundTripOnRandomVoxelSets) {
  for (int depth : {3, 4, 6, 9})
    for (uint64_t seed = 1; seed <= 3; ++seed)
      for (SymmetryGroup g : kGroups)
        expectRoundTrip(reduceToDag(buildSvo(testing::randomSurfaceVoxels(depth, seed))), g,
                        "depth " + std::to_string(depth) + " seed " + std::to_string(seed) +
                            " group " + std::to_string(groupSize(g)));
}

TEST(Compact, RoundTripOnARealScanAndSmallerThanThePlainDag) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("svodag-compact-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  BuildOptions o;
  o.inputs = {std::string(SVODAG_SOURCE_DIR) + "/data/bunny.ply"};
  o.output = (dir / "bunny.svdag").string();
  o.depth = 9;
  o.threads = 2;
  buildInMemory(o);
  const SvdagFile file = SvdagFile::open(o.output);
  Dag dag;
  dag.depth = file.contents().dag.depth;
  for (auto level : file.contents().dag.interior)
    dag.interior.emplace_back(level.begin(), level.end());
  dag.leaves.assign(file.contents().dag.leaves.begin(), file.contents().dag.leaves.end());
  uint64_t plainBytes = dag.leaves.size() * 8;
  for (const auto& level : dag.interior) plainBytes += level.size() * 4;
  for (SymmetryGroup g : kGroups) {
    expectRoundTrip(dag, g, "bunny group " + std::to_string(groupSize(g)));
    EXPECT_LT(encodeCompact(symmetricDagOf(dag.view(), g)).bytes(), plainBytes * 3 / 4)
        << groupSize(g);
  }
  std::filesystem::remove_all(dir);
}

TEST(Compact, HostileBuffersAreRefusedWithTheirPlace) {
  const SymDag sym = symmetricDagOf(
      reduceToDag(buildSvo(testing::randomSurfaceVoxels(6, 7))).view(), SymmetryGroup::Reflections);
  const CompactLevels levels = encodeCompact(sym);
  const std::vector<uint8_t> good = compactBuffer(levels);
  ASSERT_EQ(faultOf(good), "");
  const size_t table = 8 + 16 * levels.levels.size();
  const size_t level1 = table + levels.levels[0].size();  // level 1's prefix
  const size_t leafLevel = good.size() - levels.levels.back().size();

  EXPECT_EQ(faultOf({}), "x.bin: compact DAG: shorter than its 8-byte depth");
  {
    auto bad = good;
    bad[0] = 40;
    EXPECT_EQ(faultOf(bad), "x.bin: compact DAG: depth 40 is out of range");
  }
  {
    auto bad = good;
    bad.pop_back();
    EXPECT_NE(faultOf(bad).find("runs past the end of the buffer"), std::string::npos)
        << faultOf(bad);
  }
  {
    auto bad = good;
    bad.push_back(0);
    EXPECT_EQ(faultOf(bad), "x.bin: compact DAG: 1 bytes after the last level");
  }
  {
    auto bad = good;
    bad[level1 + 1] = bad[level1];  // widths not increasing
    EXPECT_NE(faultOf(bad).find("x.bin: level 1: bytes 0-2: reference widths"), std::string::npos)
        << faultOf(bad);
  }
  {
    auto bad = good;
    bad[level1 + 3] = 48;
    EXPECT_EQ(faultOf(bad), "x.bin: level 1: byte 3: symmetry group differs from the root level's");
  }
  {
    auto bad = good;
    bad[table + 3] = 7;
    EXPECT_EQ(faultOf(bad),
              "x.bin: level 0: byte 3: symmetry group of 7 transforms is unknown (8 or 48)");
  }
  {
    auto bad = good;
    bad[level1 + 6] = 1;
    EXPECT_EQ(faultOf(bad), "x.bin: level 1: prefix byte 6 is not zero");
  }
  {
    auto bad = good;
    bad[level1 + 8] = 0, bad[level1 + 9] = 0;  // the first node of level 1 made empty
    EXPECT_EQ(faultOf(bad), "x.bin: level 1: node at byte 0 is empty");
  }
  {
    auto bad = good;
    bad[leafLevel] ^= 1;  // a leaf changed: no longer the canonical one (or no longer sorted)
    EXPECT_EQ(faultOf(bad).rfind("x.bin: leaf level 4: leaf ", 0), 0u) << faultOf(bad);
    EXPECT_NE(faultOf(bad).find("): not canonical: "), std::string::npos) << faultOf(bad);
  }
  {
    auto bad = good;
    for (size_t i = 0; i < 8; ++i) bad[leafLevel + i] = 0;
    EXPECT_EQ(faultOf(bad), "x.bin: leaf level 4: leaf 0 (byte 0): not canonical: is empty");
  }
  {
    // The table's node count of the leaf level (its second u64).
    auto bad = good;
    bad[8 + 16 * (levels.levels.size() - 1) + 8] ^= 1;
    EXPECT_NE(faultOf(bad).find("leaves, the table says"), std::string::npos) << faultOf(bad);
  }
  {
    // Every byte of the levels flipped in turn: refused as Format, or (a
    // flip can make another valid DAG) read as one whose bytes are these.
    for (size_t at = table; at < good.size(); ++at) {
      auto bad = good;
      bad[at] ^= 0x10;
      try {
        const SymDag other = parseCompactBuffer(bad, "x.bin");
        EXPECT_EQ(compactBuffer(encodeCompact(other)), bad) << "byte " << at;
      } catch (const Error& e) {
        EXPECT_EQ(e.kind(), ErrorKind::Format) << "byte " << at;
      }
    }
  }
}

TEST(Compact, AVoxelIsFoundInPlaceWithoutDecoding) {
  for (SymmetryGroup g : kGroups)
    for (uint64_t seed = 1; seed <= 2; ++seed) {
      const VoxelSet set = testing::randomSurfaceVoxels(5, seed);
      const SymDag sym = symmetricDagOf(reduceToDag(buildSvo(set)).view(), g);
      const CompactLevels c = encodeCompact(sym);
      std::vector<bool> expected(uint64_t{1} << 15, false);
      for (uint64_t key : voxelKeys(set)) expected[key] = true;
      uint64_t found = 0;
      for (uint64_t key = 0; key < expected.size(); ++key) {
        const VoxelCoord v = mortonDecode(key);
        const bool occupied = compactVoxelAt(spansOf(c), 5, v.x, v.y, v.z);
        found += occupied;
        ASSERT_EQ(occupied, expected[key])
            << "voxel " << v.x << " " << v.y << " " << v.z << " group " << groupSize(g);
      }
      EXPECT_EQ(found, set.voxelCount());
    }
}

TEST(Compact, ReferencesUseTheShortestWidth) {
  // The first node of each level is its most referenced: its references from
  // the level above are the shortest code.
  const SymDag sym = symmetricDagOf(
      reduceToDag(buildSvo(testing::randomSurfaceVoxels(9, 2))).view(), SymmetryGroup::Full);
  const CompactLevels c = encodeCompact(sym, compact::kLayoutFollows),
                      old = encodeCompact(sym, compact::kLayoutWidths);
  for (size_t l = 0; l + 1 < c.levels.size(); ++l) {
    const auto& bytes = c.levels[l];
    EXPECT_LT(bytes[0], bytes[1]);
    EXPECT_EQ(bytes[2], 0);  // layout 1: two widths, code 3 follows
    EXPECT_EQ(bytes[3], 48);
    EXPECT_EQ(bytes[5], compact::kLayoutFollows);
    EXPECT_LT(old.levels[l][0], old.levels[l][1]);
    EXPECT_LT(old.levels[l][1], old.levels[l][2]);
    EXPECT_EQ(old.levels[l][5], compact::kLayoutWidths);
  }
  EXPECT_EQ(c.levels[0][4], sym.rootTransform);
  EXPECT_LT(c.bytes(), old.bytes());
}

// Layout 1 (docs/format.md, section 14): the once-referenced run of each
// level in its parents' order, and code 3 on exactly the children that are
// the node after the earlier sibling's furthest into the level below, never
// on a first child.
TEST(Compact, FollowsStandsExactlyWhereTheChildIsTheNextNode) {
  for (SymmetryGroup g : kGroups)
    for (uint64_t seed = 1; seed <= 3; ++seed) {
      const SymDag sym =
          symmetricDagOf(reduceToDag(buildSvo(testing::randomSurfaceVoxels(7, seed))).view(), g);
      const CompactLevels c = encodeCompact(sym, compact::kLayoutFollows);
      const auto levels = spansOf(c);
      const std::vector<CompactLevelView> views = compactLevelViews(levels);
      const int tbits = transformBits(g);
      uint64_t follows = 0;
      for (size_t l = 0; l < views.size(); ++l) {
        const bool leaves = l + 2 == levels.size();
        std::vector<uint64_t> startsBelow;  // the level below's node offsets
        if (!leaves)
          for (uint64_t at = 0; at < views[l + 1].size();) {
            startsBelow.push_back(at);
            const uint32_t h = views[l + 1].header(at);
            uint64_t bits = 16;
            for (int o = 0; o < 8; ++o) bits += uint64_t(views[l + 1].width(int(h >> (2 * o) & 3)));
            at += (bits + 7) / 8;
          }
        const auto indexOf = [&](uint64_t position) {
          return leaves
                     ? position
                     : uint64_t(std::lower_bound(startsBelow.begin(), startsBelow.end(), position) -
                                startsBelow.begin());
        };
        for (uint64_t at = 0; at < views[l].size();) {
          const uint32_t h = views[l].header(at);
          uint64_t bits = 16, furthest = 0;
          bool first = true;
          for (int o = 0; o < 8; ++o) {
            const int code = int(h >> (2 * o) & 3);
            if (code == 0) continue;
            const uint64_t child = indexOf(views[l].reference(at, h, o) >> tbits);
            EXPECT_EQ(code == 3, !first && child == furthest + 1)
                << "level " << l << " node " << at;
            follows += code == 3;
            if (first || child > furthest) furthest = child;
            first = false;
            bits += uint64_t(views[l].width(code));
          }
          at += (bits + 7) / 8;
        }
      }
      EXPECT_GT(follows, 0u);
      // The same voxels in place in both layouts.
      const CompactLevels old = encodeCompact(sym, compact::kLayoutWidths);
      for (uint32_t x = 0; x < 128; x += 3)
        for (uint32_t y = 0; y < 128; y += 5)
          for (uint32_t z = 0; z < 128; z += 7)
            ASSERT_EQ(compactVoxelAt(levels, 7, x, y, z), compactVoxelAt(spansOf(old), 7, x, y, z));
    }
}

// A stored reference where the child follows its sibling is refused, named:
// the writer would have given it code 3.
TEST(Compact, AStoredReferenceWhereTheChildFollowsIsNotCanonical) {
  const SymDag sym = symmetricDagOf(
      reduceToDag(buildSvo(testing::randomSurfaceVoxels(6, 2))).view(), SymmetryGroup::Full);
  CompactLevels bad = encodeCompact(sym, compact::kLayoutFollows);
  // encodeCompact's levels again, each leaf's place given size 0: no leaf follows another.
  const int count = sym.levelCount(), above = count - 2;
  std::vector<uint64_t> placeOf(sym.leaves.size());
  const std::vector<uint32_t> leafOrder =
      compactStoredOrder(sym.leaves.size(), sym.interior[size_t(above)]);
  for (size_t k = 0; k < leafOrder.size(); ++k) placeOf[leafOrder[k]] = compact::place(k, 0);
  for (int l = above; l >= 0; --l) {
    const SymLevel& level = sym.interior[size_t(l)];
    const std::vector<uint32_t> order =
        l == 0 ? std::vector<uint32_t>{0}
               : compactStoredOrder(level.nodeCount(), sym.interior[size_t(l) - 1]);
    std::vector<uint8_t>& bytes = bad.levels[size_t(l)];
    bytes.clear();
    placeOf = encodeCompactLevel(
        level, sym.group, uint8_t(l == 0 ? sym.rootTransform : 0), order, placeOf,
        [&](std::span<const uint8_t> piece) {
          bytes.insert(bytes.end(), piece.begin(), piece.end());
        },
        compact::kLayoutFollows);
  }
  const std::string fault = faultOf(compactBuffer(bad));
  EXPECT_NE(fault.find("x.bin: level " + std::to_string(above) + ": node at byte "),
            std::string::npos)
      << fault;
  EXPECT_NE(fault.find("has a reference where it follows its sibling (code 3 is canonical)"),
            std::string::npos)
      << fault;
}

}  // namespace svodag

namespace svodag {

namespace {

// The bits a compact level's references take (codes' widths; a follows child's B).
uint64_t referenceBits(std::span<const uint8_t> level) {
  const CompactLevelView view(level);
  uint64_t total = 0;
  for (uint64_t at = 0; at < view.size();) {
    const uint32_t h = view.header(at);
    uint64_t bits = 16;
    for (int o = 0; o < 8; ++o) bits += uint64_t(view.width(int(h >> (2 * o) & 3)));
    total += bits - 16;
    at += (bits + 7) / 8;
  }
  return total;
}

}  // namespace

// Per level (docs/format.md, section 14): each level's layout is whichever
// of 1 and 2 takes fewer reference bits over the same level below (ties: 1),
// and the stored order does not depend on it.
TEST(Compact, EachLevelTakesTheLayoutWhoseReferencesTakeFewerBits) {
  int seen[3] = {0, 0, 0};
  for (SymmetryGroup g : kGroups)
    for (uint64_t seed = 1; seed <= 3; ++seed) {
      const SymDag sym =
          symmetricDagOf(reduceToDag(buildSvo(testing::randomSurfaceVoxels(9, seed))).view(), g);
      const CompactLevels c = encodeCompact(sym);
      const int count = sym.levelCount();
      const std::vector<uint32_t> leafOrder =
          compactStoredOrder(sym.leaves.size(), sym.interior[size_t(count) - 2]);
      std::vector<uint64_t> placeOf(sym.leaves.size());
      for (size_t k = 0; k < leafOrder.size(); ++k) placeOf[leafOrder[k]] = compact::place(k, 1);
      for (int l = count - 2; l >= 0; --l) {
        const SymLevel& level = sym.interior[size_t(l)];
        const std::vector<uint32_t> order =
            l == 0 ? std::vector<uint32_t>{0}
                   : compactStoredOrder(level.nodeCount(), sym.interior[size_t(l) - 1]);
        // The order is layout 1's, whatever this level's layout.
        if (l > 0) {
          EXPECT_EQ(order, compactStoredOrder(level.nodeCount(), sym.interior[size_t(l) - 1],
                                              compact::kLayoutFollows));
        }
        std::array<std::vector<uint8_t>, 3> bytes;
        std::vector<uint64_t> next;
        for (int layout : {compact::kLayoutFollows, compact::kLayoutWidthsInParentOrder,
                           compact::kLayoutPerLevel}) {
          std::vector<uint8_t>& out = bytes[size_t(layout - 1)];
          next = encodeCompactLevel(
              level, sym.group, uint8_t(l == 0 ? sym.rootTransform : 0), order, placeOf,
              [&](std::span<const uint8_t> piece) {
                out.insert(out.end(), piece.begin(), piece.end());
              },
              layout);
        }
        const bool follows = referenceBits(bytes[0]) <= referenceBits(bytes[1]);
        EXPECT_EQ(bytes[2], follows ? bytes[0] : bytes[1]) << "level " << l << " seed " << seed;
        EXPECT_EQ(bytes[2], c.levels[size_t(l)]) << "level " << l;
        ++seen[follows ? 1 : 2];
        placeOf = next;
      }
    }
  // Both appear: the lowest levels, into shared bricks, keep three widths.
  EXPECT_GT(seen[1], 0);
  EXPECT_GT(seen[2], 0);
}

// Layout 2 where layout 1 takes fewer bits is not the writer's: named, the
// level and the byte. Layout 1 on every level (the files written before
// layout 2) stays canonical.
TEST(Compact, Layout2WhereLayout1TakesFewerBitsIsNotCanonical) {
  const SymDag sym = symmetricDagOf(
      reduceToDag(buildSvo(testing::randomSurfaceVoxels(9, 2))).view(), SymmetryGroup::Full);
  const CompactLevels chosen = encodeCompact(sym),
                      two = encodeCompact(sym, compact::kLayoutWidthsInParentOrder);
  int lowestFollows = -1;  // from the leaves up, the first level that takes layout 1
  for (int l = 0; l + 1 < int(chosen.levels.size()); ++l)
    if (chosen.levels[size_t(l)][compact::kLayoutByte] == compact::kLayoutFollows)
      lowestFollows = l;
  ASSERT_GE(lowestFollows, 0);
  EXPECT_EQ(faultOf(compactBuffer(two)),
            "x.bin: level " + std::to_string(lowestFollows) +
                ": byte 5: layout 2, but layout 1 takes fewer reference bits (the canonical "
                "choice; ties go to 1)");
  EXPECT_EQ(faultOf(compactBuffer(encodeCompact(sym, compact::kLayoutFollows))), "");
  EXPECT_EQ(faultOf(compactBuffer(chosen)), "");
}

}  // namespace svodag
