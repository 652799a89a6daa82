// Version-2 .svdag files with compact levels: written, read back, refused.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <xxhash.h>

#include "core/error.h"
#include "formats/compact.h"
#include "formats/compact_walk.h"
#include "formats/svdag.h"
#include "formats/svdag_layout.h"
#include "formats/svdag_prefix.h"
#include "core/reduce.h"
#include "tests/support/svdag_bytes.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

std::string scratch(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("svodag-compact-file-" + std::to_string(::getpid()) + "-" + name))
      .string();
}

using testing::parseError;
using testing::readBytes;

const WorldTransform kTransform{{1.5, -2.25, 3.0}, 0.125};

Dag randomDag(int depth, uint64_t seed) {
  return reduceToDag(buildSvo(testing::randomSurfaceVoxels(depth, seed)));
}

// The file's bytes in 8-byte words: aligned as a mapped file is, which the
// prefix reader's section views may assume.
std::vector<uint64_t> alignedCopy(const std::vector<uint8_t>& file) {
  std::vector<uint64_t> aligned((file.size() + 7) / 8);
  if (!file.empty()) std::memcpy(aligned.data(), file.data(), file.size());
  return aligned;
}

// Compact levels written with valid checksums, whatever their content:
// what a hostile or broken writer could make.
std::vector<uint8_t> sealedFile(int depth, const CompactLevels& levels, uint64_t voxels,
                                int group) {
  const std::string path = scratch("sealed.svdag");
  std::vector<LevelSource> sources;
  for (size_t l = 0; l < levels.levels.size(); ++l)
    sources.push_back({levels.levels[l], {}, levels.nodes[l]});
  WriteOptions write;
  write.flushToDisk = false;
  write.symmetryGroup = group;
  writeSvdagLevels(path, depth, sources, kTransform, voxels, "{}", write);
  std::vector<uint8_t> bytes = readBytes(path);
  std::filesystem::remove(path);
  return bytes;
}

// The first reference of a compact interior level at least `minWidth` bits
// wide: its node's byte offset and its first bit, after the prefix.
struct Reference {
  uint64_t node = 0, bit = 0;
  int width = 0;  // 0: none
};
// The first stored position (code 1 or 2; layout 0: 3 too) of at least minWidth bits.
Reference firstReference(const std::vector<uint8_t>& level, int minWidth) {
  const bool follows = level[compact::kLayoutByte] == compact::kLayoutFollows;
  const int widths[3] = {level[0], level[1], follows ? (level[3] == 8 ? 3 : 6) : level[2]};
  for (uint64_t at = 0; 8 + at < level.size();) {
    const uint32_t header = uint32_t(level[8 + at]) | uint32_t(level[9 + at]) << 8;
    uint64_t b = 8 * at + 16;
    for (int o = 0; o < 8; ++o)
      if (const int code = int(header >> (2 * o) & 3)) {
        if (widths[code - 1] >= minWidth && !(follows && code == 3))
          return {at, b, widths[code - 1]};
        b += uint64_t(widths[code - 1]);
      }
    at = (b + 7) / 8;
  }
  return {};
}
void setReference(std::vector<uint8_t>& level, const Reference& ref, uint64_t value) {
  for (int i = 0; i < ref.width; ++i) {
    uint8_t& byte = level[8 + (ref.bit + uint64_t(i)) / 8];
    const uint8_t mask = uint8_t(1u << ((ref.bit + uint64_t(i)) % 8));
    byte = uint8_t(value >> i & 1 ? byte | mask : byte & ~mask);
  }
}

}  // namespace

TEST(CompactFile, WriteThenReadGivesTheSameDagAndVersion2) {
  for (SymmetryGroup g : {SymmetryGroup::Reflections, SymmetryGroup::Full}) {
    const Dag dag = randomDag(7, 5);
    const std::string path = scratch("v2.svdag");
    writeCompactSvdag(path, dag.view(), g, kTransform, R"({"tool":"test"})");
    const std::vector<uint8_t> bytes = readBytes(path);
    uint32_t version = 0, kind = 0;
    std::memcpy(&version, &bytes[8], 4);
    std::memcpy(&kind, &bytes[svdag::kTableOffset], 4);
    EXPECT_EQ(version, 2u);
    EXPECT_EQ(kind, uint32_t(svdag::kCompactInteriorLevel));
    const SvdagFile file = SvdagFile::open(path);
    const SvdagContents& c = file.contents();
    EXPECT_EQ(c.symmetryGroup, groupSize(g));
    EXPECT_EQ(c.voxelCount, countTree(dag.view()).voxels);
    EXPECT_EQ(c.metadataJson, R"({"tool":"test"})");
    EXPECT_EQ(c.transform.voxelSize, kTransform.voxelSize);
    ASSERT_TRUE(c.decoded);
    EXPECT_EQ(*c.decoded, dag);
    // The plain file of the decoded DAG is the one the DAG gives directly.
    const std::string plain = scratch("plain.svdag"), again = scratch("again.svdag");
    writeSvdag(plain, dag.view(), kTransform, "{}");
    writeSvdag(again, c.dag, kTransform, "{}");
    EXPECT_EQ(readBytes(plain), readBytes(again));
    // Written twice: the same bytes.
    writeCompactSvdag(again, dag.view(), g, kTransform, R"({"tool":"test"})");
    EXPECT_EQ(readBytes(again), bytes);
    for (const auto& p : {path, plain, again}) std::filesystem::remove(p);
  }
}

TEST(CompactFile, EveryFlippedByteIsAClearError) {
  const Dag dag = randomDag(5, 2);
  const std::string path = scratch("flip.svdag");
  writeCompactSvdag(path, dag.view(), SymmetryGroup::Full, kTransform, R"({"a":1})");
  const std::vector<uint8_t> bytes = readBytes(path);
  std::filesystem::remove(path);
  testing::expectEveryFlipRefused(bytes);
}

// A fault only the canonical check finds names the leaf and its byte in the
// file's stored order, not its place in the checker's sorted copy.
TEST(CompactFile, ANonCanonicalLeafIsNamedByItsStoredIndexAndByte) {
  const Dag dag = randomDag(6, 3);
  const uint64_t voxels = countTree(dag.view()).voxels;
  const CompactLevels good = encodeCompact(symmetricDagOf(dag.view(), SymmetryGroup::Full));
  ASSERT_EQ(parseError(sealedFile(6, good, voxels, 48)), "");
  const std::vector<uint8_t>& leaves = good.levels.back();
  const auto leafAt = [](const std::vector<uint8_t>& bytes, size_t i) {
    uint64_t mask = 0;
    for (int b = 7; b >= 0; --b) mask = mask << 8 | bytes[8 * i + size_t(b)];
    return mask;
  };
  const size_t count = leaves.size() / 8;
  ASSERT_GE(count, 3u);
  std::set<uint64_t> masks;
  for (size_t i = 0; i < count; ++i) masks.insert(leafAt(leaves, i));
  // The last stored leaf made another member of its class: no longer its least.
  const size_t last = count - 1;
  const uint64_t own = leafAt(leaves, last);
  int moved = 0;
  for (int g = 1; g < 48 && !moved; ++g)
    if (transformBrick(g, own) != own && !masks.count(transformBrick(g, own))) moved = g;
  ASSERT_NE(moved, 0);
  const uint64_t other = transformBrick(moved, own);
  int smaller = 0;
  for (int g = 1; g < 48 && !smaller; ++g)
    if (transformBrick(g, other) < other) smaller = g;
  {
    CompactLevels bad = good;
    for (int b = 0; b < 8; ++b) bad.levels.back()[8 * last + size_t(b)] = uint8_t(other >> 8 * b);
    EXPECT_EQ(parseError(sealedFile(6, bad, voxels, 48)),
              "test.svdag: leaf level 4: leaf " + std::to_string(last) + " (byte " +
                  std::to_string(8 * last) +
                  "): not canonical: is not the least of its class (transform " +
                  std::to_string(smaller) + " gives a smaller brick)");
  }
  {
    // The last stored leaf made a copy of the first: named with the one it equals.
    CompactLevels bad = good;
    std::copy_n(leaves.begin(), 8, bad.levels.back().begin() + 8 * last);
    EXPECT_EQ(parseError(sealedFile(6, bad, voxels, 48)),
              "test.svdag: leaf level 4: leaf " + std::to_string(last) + " (byte " +
                  std::to_string(8 * last) +
                  "): not canonical: equal to leaf 0 (byte 0) (a level holds no two equal nodes)");
  }
}

TEST(CompactFile, ResealedHostileLevelsAreRefusedWithTheirPlace) {
  const Dag dag = randomDag(6, 3);
  const uint64_t voxels = countTree(dag.view()).voxels;
  const SymDag sym = symmetricDagOf(dag.view(), SymmetryGroup::Reflections);
  const CompactLevels good = encodeCompact(sym);
  ASSERT_EQ(parseError(sealedFile(6, good, voxels, 8)), "");
  {
    CompactLevels bad = good;
    bad.levels[1][8] = 0, bad.levels[1][9] = 0;
    EXPECT_EQ(parseError(sealedFile(6, bad, voxels, 8)),
              "test.svdag: level 1: node at byte 0 is empty");
  }
  {
    CompactLevels bad = good;
    bad.levels[0][3] = 48;  // the root says 48, the other levels 8
    EXPECT_EQ(parseError(sealedFile(6, bad, voxels, 8)),
              "test.svdag: level 1: byte 3: symmetry group differs from the root level's");
  }
  {
    CompactLevels bad = good;
    bad.levels[0][4] = 9;  // a root transform outside the reflections
    EXPECT_EQ(parseError(sealedFile(6, bad, voxels, 8)),
              "test.svdag: compact DAG: not canonical: root transform 9 is not in the group");
  }
  {
    CompactLevels bad = good;
    bad.levels.back()[0] ^= 1;  // a leaf changed
    EXPECT_NE(parseError(sealedFile(6, bad, voxels, 8)).find("test.svdag: leaf level 4: leaf "),
              std::string::npos);
  }
  {
    // The right levels, the wrong voxel count in the header.
    EXPECT_NE(
        parseError(sealedFile(6, good, voxels + 1, 8)).find("test.svdag: header: voxel count"),
        std::string::npos);
  }
  {
    // A widest width one bit wider: still a well-formed prefix, not the layout the writer makes.
    CompactLevels bad = good;
    bad.levels[1][2] += 1;
    EXPECT_NE(parseError(sealedFile(6, bad, voxels, 8)).find("test.svdag: level 1"),
              std::string::npos)
        << parseError(sealedFile(6, bad, voxels, 8));
  }
}

// CompactStructure is the one owner of the levels' structure: each way of
// breaking it gives the same message in a file (SvdagPrefix, before the
// canonical check) and in a buffer (parseCompact).
TEST(CompactFile, EachStructuralFaultReadsTheSameInAFileAndABuffer) {
  const Dag dag = randomDag(6, 3);
  const uint64_t voxels = countTree(dag.view()).voxels;
  // Layout 1 on every level (valid: the files written before layout 2), so levels 1 and 2 follow.
  const CompactLevels good = encodeCompact(symmetricDagOf(dag.view(), SymmetryGroup::Reflections),
                                           compact::kLayoutFollows);
  const size_t level1Nodes = good.levels[1].size() - compact::kLevelPrefixBytes;
  const uint64_t leaves = good.nodes.back();
  const auto faultOf = [&](const CompactLevels& bad) {
    const std::string inFile = parseError(sealedFile(6, bad, voxels, 8));
    std::string inBuffer;
    try {
      parseCompactBuffer(compactBuffer(bad), "test.svdag");
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Format);
      inBuffer = e.what();
    }
    EXPECT_EQ(inFile, inBuffer);
    return inFile;
  };
  const auto with = [&](auto&& change) {
    CompactLevels bad = good;
    change(bad);
    return faultOf(bad);
  };
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[1].resize(4); }),
            "test.svdag: level 1: shorter than its 8-byte prefix");
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[1][1] = c.levels[1][0]; }),
            "test.svdag: level 1: bytes 0-2: reference widths " +
                std::to_string(good.levels[1][0]) + ", " + std::to_string(good.levels[1][0]) +
                ", " + std::to_string(good.levels[1][2]) +
                " are not two increasing within 1..64 bits and a 0 (byte 5: layout 1)");
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[1][2] = 30; }),
            "test.svdag: level 1: bytes 0-2: reference widths " +
                std::to_string(good.levels[1][0]) + ", " + std::to_string(good.levels[1][1]) +
                ", 30 are not two increasing within 1..64 bits and a 0 (byte 5: layout 1)");
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[1][5] = 3; }),
            "test.svdag: level 1: byte 5: layout 3 is unknown (0, 1 or 2)");
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[2][5] = 0; }),
            "test.svdag: level 2: byte 5: layout 0 beside the root level's layout 1 (layout 0 "
            "stands on every level or on none)");
  {
    // Layout 2 beside layout 0: both code three widths, but their once-runs' orders differ.
    CompactLevels zero = encodeCompact(symmetricDagOf(dag.view(), SymmetryGroup::Reflections),
                                       compact::kLayoutWidths);
    zero.levels[2][5] = compact::kLayoutWidthsInParentOrder;
    EXPECT_EQ(faultOf(zero),
              "test.svdag: level 2: byte 5: layout 2 beside the root level's layout 0 (layout 0 "
              "stands on every level or on none)");
  }
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[1][8] |= 3; }),  // node 0's octant 0: 3
            "test.svdag: level 1: node at byte 0: its first child follows (code 3), but follows "
            "no sibling");
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[0][3] = 7; }),
            "test.svdag: level 0: byte 3: symmetry group of 7 transforms is unknown (8 or 48)");
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[2][3] = 48; }),
            "test.svdag: level 2: byte 3: symmetry group differs from the root level's");
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[1][4] = 1; }),
            "test.svdag: level 1: byte 4: a root transform below the root level");
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[1][6] = 1; }),
            "test.svdag: level 1: prefix byte 6 is not zero");
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[0][4] = 8; }),
            "test.svdag: compact DAG: not canonical: root transform 8 is not in the group");
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[1][8] = 0, c.levels[1][9] = 0; }),
            "test.svdag: level 1: node at byte 0 is empty");
  EXPECT_EQ(with([](CompactLevels& c) { c.levels[1].push_back(1); }),
            "test.svdag: level 1: node at byte " + std::to_string(level1Nodes) + " is cut short");
  EXPECT_EQ(with([](CompactLevels& c) { c.nodes[1] += 1; }),
            "test.svdag: level 1: " + std::to_string(good.nodes[1]) + " nodes, the table says " +
                std::to_string(good.nodes[1] + 1));
  EXPECT_EQ(with([](CompactLevels& c) {
              c.levels[0].insert(c.levels[0].end(), c.levels[0].begin() + 8, c.levels[0].end());
              c.nodes[0] = 2;
            }),
            "test.svdag: level 0: the root level must hold exactly one node");
  EXPECT_EQ(with([](CompactLevels& c) { c.nodes.back() += 1; }),
            "test.svdag: leaf level 4: " + std::to_string(leaves) + " leaves, the table says " +
                std::to_string(leaves + 1));
  {
    // Stored or followed to (layout 1), the reference to the removed last leaf is the fault.
    const std::string cut = with([](CompactLevels& c) {
      c.levels.back().resize(c.levels.back().size() - 8);
      c.nodes.back() -= 1;
    });
    EXPECT_NE(cut.find("leaf " + std::to_string(leaves - 1)), std::string::npos) << cut;
    EXPECT_NE(cut.find("out of range"), std::string::npos) << cut;
  }
  {
    // Under the 48 transforms a reference's 6 transform bits can name 48..63.
    const CompactLevels full = encodeCompact(symmetricDagOf(dag.view(), SymmetryGroup::Full));
    CompactLevels bad = full;
    const Reference ref = firstReference(bad.levels[1], 6);
    ASSERT_GT(ref.width, 0);
    Reference transform = ref;
    transform.width = 6;
    setReference(bad.levels[1], transform, 63);
    const std::string inFile = parseError(sealedFile(6, bad, voxels, 48));
    EXPECT_EQ(inFile, "test.svdag: level 1: node at byte " + std::to_string(ref.node) +
                          ": transform 63 is not in the group");
    try {
      parseCompactBuffer(compactBuffer(bad), "test.svdag");
      ADD_FAILURE() << "a transform outside the group was read";
    } catch (const Error& e) {
      EXPECT_EQ(std::string(e.what()), inFile);
    }
  }
  {
    // Level 2 cut to its prefix: no node, so level 1's first reference hits none.
    CompactLevels bad = good;
    bad.levels[2].resize(8);
    bad.nodes[2] = 0;
    EXPECT_EQ(faultOf(bad), "test.svdag: level 2: holds no node");
  }
}

TEST(CompactFile, PlainLevelsInAVersion2FileAreRefused) {
  // A version-1 file relabelled version 2: its plain kinds are reserved there.
  const Dag dag = randomDag(5, 4);
  const std::string path = scratch("relabel.svdag");
  writeSvdag(path, dag.view(), kTransform, "{}");
  std::vector<uint8_t> bytes = readBytes(path);
  std::filesystem::remove(path);
  svdag::FileHeader header;
  std::memcpy(&header, bytes.data(), sizeof header);
  header.version = 2;
  header.headerChecksum = XXH3_64bits(&header, offsetof(svdag::FileHeader, headerChecksum));
  std::memcpy(bytes.data(), &header, sizeof header);
  EXPECT_EQ(parseError(bytes),
            "test.svdag: section 0 (interior level 0): kind 1 level 0 where kind 4 is expected "
            "(levels root first, then metadata)");
  header.version = 3;
  header.headerChecksum = XXH3_64bits(&header, offsetof(svdag::FileHeader, headerChecksum));
  std::memcpy(bytes.data(), &header, sizeof header);
  EXPECT_EQ(parseError(bytes),
            "test.svdag: header: unknown version 3 (this reader knows versions 1 and 2)");
}

}  // namespace svodag

namespace svodag {

// The prefix validator checks the references into each level when that
// level is read: a reference of level 1 to the middle of a node of level 2
// passes while only levels 0-1 are read (a walk of them never follows it),
// and is the fault, named as parseSvdag names it, once level 2 is read.
TEST(CompactFile, APrefixChecksTheReferencesIntoEachLevelItReads) {
  const Dag dag = randomDag(9, 6);
  CompactLevels bad = encodeCompact(symmetricDagOf(dag.view(), SymmetryGroup::Full));
  // A reference wide enough to hold position 1 and its transform (6 bits).
  const Reference ref = firstReference(bad.levels[1], 7);
  ASSERT_GT(ref.width, 0);
  const uint64_t node = ref.node;
  setReference(bad.levels[1], ref, uint64_t{1} << 6);  // byte 1 of level 2: inside its first node
  const std::vector<uint8_t> file = sealedFile(9, bad, countTree(dag.view()).voxels, 48);
  const std::vector<uint64_t> aligned = alignedCopy(file);
  const std::span<const uint8_t> bytes(reinterpret_cast<const uint8_t*>(aligned.data()),
                                       file.size());

  SvdagPrefix prefix(bytes.first(sizeof(svdag::FileHeader)), bytes.size(), "test.svdag");
  const std::vector<std::span<const uint8_t>> sections = checkSections(prefix, bytes);
  prefix.addLevels(std::span(sections).first(2));
  EXPECT_EQ(prefix.levelsAdded(), 2);
  const std::string fault = "test.svdag: level 1: node at byte " + std::to_string(node) +
                            ": reference 1 is not the start of a node of the level below";
  try {
    prefix.addLevels(std::span(sections).subspan(2, 1));
    FAIL() << "level 2 was added";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), fault);
  }
  EXPECT_EQ(prefix.levelsAdded(), 2);  // nothing of level 2 kept
  EXPECT_EQ(prefix.compactLevels().size(), 2u);
  EXPECT_EQ(parseError(file), fault);  // the whole file: the same fault
}

}  // namespace svodag

namespace svodag {

// A file of the writer's, layout 1 on the upper levels and 2 below
// (docs/format.md, section 14): read level by level as a prefix (a follows
// child of a layout-1 level found through the layout-2 headers below it)
// and whole, each prefix's voxels those of the plain DAG cut to its depth.
TEST(CompactFile, AFileMixingLayoutsReadsByPrefixAndWhole) {
  const Dag dag = randomDag(9, 6);
  const SymDag sym = symmetricDagOf(dag.view(), SymmetryGroup::Full);
  const CompactLevels levels = encodeCompact(sym);
  bool followsAboveWidths = false;  // a layout-1 level right above a layout-2 one
  for (size_t l = 0; l + 2 < levels.levels.size(); ++l)
    followsAboveWidths =
        followsAboveWidths ||
        (levels.levels[l][compact::kLayoutByte] == compact::kLayoutFollows &&
         levels.levels[l + 1][compact::kLayoutByte] == compact::kLayoutWidthsInParentOrder);
  ASSERT_TRUE(followsAboveWidths);
  const std::vector<uint8_t> file = sealedFile(9, levels, countTree(dag.view()).voxels, 48);
  EXPECT_EQ(parseError(file), "");
  const std::vector<uint64_t> aligned = alignedCopy(file);
  const std::span<const uint8_t> bytes(reinterpret_cast<const uint8_t*>(aligned.data()),
                                       file.size());
  SvdagPrefix prefix(bytes.first(sizeof(svdag::FileHeader)), bytes.size(), "test.svdag");
  const std::vector<std::span<const uint8_t>> sections = checkSections(prefix, bytes);
  for (int l = 0; l < int(levels.levels.size()); ++l) {
    prefix.addLevels(std::span(sections).subspan(size_t(l), 1));
    EXPECT_EQ(prefix.levelsAdded(), l + 1);
  }
  // The voxels and counts walked in place through the mixed levels: the plain DAG's.
  const std::vector<std::span<const uint8_t>> spans(sections.begin(),
                                                    sections.begin() + levels.levels.size());
  EXPECT_EQ(decodeCompactDag(9, spans), decodeDag(dag.view()));
  EXPECT_EQ(countCompactTree(9, spans).svoNodesPerLevel, countTree(dag.view()).svoNodesPerLevel);
}

// attackl2 (docs/robustness.md, "Attack on per-level layouts"): a level's
// layout byte changed in a file of layouts 1 and 2 is refused naming the
// level and byte 5, whichever fault the prefix shows first.
TEST(CompactFile, AChangedLayoutByteNamesItsLevelAndByte) {
  const Dag dag = randomDag(9, 6);
  const CompactLevels good = encodeCompact(symmetricDagOf(dag.view(), SymmetryGroup::Full));
  const uint64_t voxels = countTree(dag.view()).voxels;
  std::set<int> layouts;
  for (int l = 0; l + 1 < int(good.levels.size()); ++l) {
    const int layout = good.levels[size_t(l)][compact::kLayoutByte];
    layouts.insert(layout);
    for (const int to : {0, 1, 2, 3}) {
      if (to == layout) continue;
      CompactLevels bad = good;
      bad.levels[size_t(l)][compact::kLayoutByte] = uint8_t(to);
      const std::string fault = parseError(sealedFile(9, bad, voxels, 48));
      const std::string place = "test.svdag: level " + std::to_string(l) + ": byte";
      EXPECT_EQ(fault.substr(0, place.size()), place) << fault;
      EXPECT_NE(fault.find("byte 5: layout " + std::to_string(to)), std::string::npos) << fault;
    }
  }
  EXPECT_EQ(layouts, (std::set<int>{compact::kLayoutFollows, compact::kLayoutWidthsInParentOrder}));
}

// svodag-serve's preview renderer opens bytes its catalogue validated whole, named by their
// header checksum (CompactCheck::StructureOnly): a fault of the canonical form alone passes
// there, every structural fault is refused with the message of a whole check.
TEST(CompactFile, AStructureOnlyOpenLeavesOutTheCanonicalFormAlone) {
  const std::string corpus = std::string(SVODAG_SOURCE_DIR) + "/tests/corpus/svdag/";
  for (const char* name :
       {"bad-compact-layout-2-not-chosen.svdag", "bad-compact-once-order.svdag"}) {
    const std::vector<uint8_t> bytes = readBytes(corpus + name);
    EXPECT_NE(parseError(bytes, false), "") << name;
    EXPECT_EQ(parseError(bytes, false, CompactCheck::StructureOnly), "") << name;
  }
  for (const char* name :
       {"bad-compact-follows-past-level.svdag", "bad-compact-follows-first-child.svdag",
        "bad-compact-layout-mixed.svdag"}) {
    const std::vector<uint8_t> bytes = readBytes(corpus + name);
    const std::string whole = parseError(bytes, false);
    EXPECT_NE(whole, "") << name;
    EXPECT_EQ(parseError(bytes, false, CompactCheck::StructureOnly), whole) << name;
  }
  // A flipped byte is a checksum's fault either way.
  std::vector<uint8_t> flipped = readBytes(corpus + "valid-compact-48.svdag");
  EXPECT_EQ(parseError(flipped, false, CompactCheck::StructureOnly), "");
  flipped[flipped.size() / 2] ^= 1;
  EXPECT_NE(parseError(flipped, false, CompactCheck::StructureOnly), "");
  // Expanding needs the whole check's reduced DAG.
  const std::vector<uint8_t> valid = readBytes(corpus + "valid-compact-48.svdag");
  std::vector<uint64_t> aligned((valid.size() + 7) / 8);
  std::memcpy(aligned.data(), valid.data(), valid.size());
  try {
    parseSvdag({reinterpret_cast<const uint8_t*>(aligned.data()), valid.size()}, "v.svdag", true,
               CompactCheck::StructureOnly);
    ADD_FAILURE() << "expanded without the whole check";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Internal) << e.what();
  }
}

}  // namespace svodag
