// Colour with compact levels (docs/format.md, section 16): the same colours
// written with compact levels under each group give, cell by cell, the ranks
// and colours of the plain file, through the references' transforms; the
// colour data sections are the plain file's byte for byte; and a hostile
// compact colour file is refused naming the file, the place and the fault.
#include <gtest/gtest.h>
#include <unistd.h>
#include <xxhash.h>

#include <cstring>
#include <filesystem>
#include <functional>

#include "core/morton.h"
#include "core/reduce.h"
#include "core/svo.h"
#include "core/symmetry.h"
#include "formats/colour_attribute.h"
#include "formats/compact.h"
#include "formats/svdag.h"
#include "formats/svdag_layout.h"
#include "tests/support/count_sections.h"
#include "tests/support/svdag_bytes.h"
#include "tests/support/voxel_sets.h"

namespace svodag {
namespace {

using svdag::FileHeader;
using svdag::kTableOffset;
using svdag::SectionEntry;

std::string scratch(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("svodag-compact-colour-" + std::to_string(::getpid()) + "-" + name))
      .string();
}

const WorldTransform kTransform{{0.5, -2, 3}, 0.25};

// Each cell's colour is its coordinates (x in red, y in green, z in blue,
// scaled to the level), so every reflection and permutation of a subtree
// gives other colours: a walk through a wrong transform finds a wrong one.
struct Coloured {
  Dag dag;
  std::vector<std::vector<uint8_t>> levels;  // per octree level, Morton order, RGB triples
};

Coloured colouredOf(int depth, uint64_t seed) {
  const VoxelSet set = testing::randomSurfaceVoxels(depth, seed);
  Coloured c;
  c.dag = reduceToDag(buildSvo(set));
  const std::vector<uint64_t> keys = voxelKeys(set);
  c.levels.resize(size_t(depth) + 1);
  for (int k = 0; k <= depth; ++k) {
    uint64_t last = ~uint64_t{0};
    for (uint64_t key : keys) {
      const uint64_t cell = key >> (3 * (depth - k));
      if (cell == last) continue;
      last = cell;
      const VoxelCoord v = mortonDecode(cell);
      const auto scale = [&](uint32_t a) { return uint8_t(k == 0 ? 9 : (a * 251u >> k) + 3); };
      const uint8_t rgb[3] = {scale(v.x), scale(v.y), scale(v.z)};
      c.levels[size_t(k)].insert(c.levels[size_t(k)].end(), rgb, rgb + 3);
    }
  }
  return c;
}

WriteOptions colourOptions(const Coloured& c, int maxError) {
  WriteOptions options;
  options.flushToDisk = false;
  options.colourMaxError = maxError;
  for (const auto& level : c.levels)
    options.colourLevels.push_back({.bytes = level, .file = {}, .cells = level.size() / 3});
  return options;
}

// 0: plain; else compact under that group.
std::vector<uint8_t> write(const Coloured& c, int group, int maxError) {
  const std::string path = scratch("c.svdag");
  if (group == 0)
    writeSvdag(path, c.dag.view(), kTransform, "{}", colourOptions(c, maxError));
  else
    writeCompactSvdag(path, c.dag.view(), SymmetryGroup(group), kTransform, "{}",
                      colourOptions(c, maxError));
  std::vector<uint8_t> bytes = testing::readBytes(path);
  std::filesystem::remove(path);
  return bytes;
}

std::unique_ptr<testing::ParsedSvdag> parse(const std::vector<uint8_t>& bytes, bool expand = true) {
  return testing::parseAligned(bytes, "c.svdag", expand);
}

// Whether some reference of the reduced DAG carries a transform other than
// the identity: else the comparison would not test the transforms.
bool usesTransforms(const Dag& dag, SymmetryGroup group) {
  const SymDag reduced = symmetricDagOf(dag.view(), group);
  for (const SymLevel& level : reduced.interior)
    for (const SymChild& child : level.children)
      if (child.transform != 0) return true;
  return false;
}

// rank and colourAt of `compact` against `plain` at every cell of levels
// up to `everyCellUpTo`, and at every occupied cell and its +x neighbour above.
void expectSameLookups(const ColourAttribute& plain, const ColourAttribute& compact, const Dag& dag,
                       int everyCellUpTo) {
  const std::vector<uint64_t> keys = voxelKeys(decodeDag(dag.view()));
  const int depth = plain.depth();
  ASSERT_EQ(compact.depth(), depth);
  for (int level = 0; level <= depth; ++level) {
    SCOPED_TRACE("level " + std::to_string(level));
    ASSERT_EQ(compact.cellCount(level), plain.cellCount(level));
    EXPECT_EQ(compact.levelColours(level), plain.levelColours(level));
    const uint32_t size = uint32_t{1} << level;
    uint64_t found = 0;
    const auto check = [&](VoxelCoord cell) {
      const std::optional<uint64_t> want = plain.rank(level, cell);
      ASSERT_EQ(compact.rank(level, cell), want) << cell.x << " " << cell.y << " " << cell.z;
      ASSERT_EQ(compact.colourAt(level, cell), plain.colourAt(level, cell));
      found += want.has_value();
    };
    if (level <= everyCellUpTo) {
      for (uint32_t x = 0; x < size; ++x)
        for (uint32_t y = 0; y < size; ++y)
          for (uint32_t z = 0; z < size; ++z) check({x, y, z});
      EXPECT_EQ(found, plain.cellCount(level));
    } else {
      for (uint64_t key : keys) {
        const VoxelCoord v = mortonDecode(key);
        const int up = depth - level;
        check({v.x >> up, v.y >> up, v.z >> up});
        check({(v.x >> up) + 1, v.y >> up, v.z >> up});
      }
    }
  }
}

// The worked example of docs/format.md, section 16, "Ranks through compact levels".
TEST(CompactColour, TheFormatsWorkedExampleHolds) {
  // T = 4 (the mirror in z): stored octants 0, 3, 5 are the instance's 4, 7, 1.
  EXPECT_EQ(transformOctant(4, 0), 4);
  EXPECT_EQ(transformOctant(4, 3), 7);
  EXPECT_EQ(transformOctant(4, 5), 1);
  EXPECT_EQ(transformOctant(inverseTransform(4), 4), 0);
  // T = 1 (the mirror in x): brick bits {0, 8} are the instance's {9, 1}.
  EXPECT_EQ(transformBrick(1, uint64_t{1} << 0 | uint64_t{1} << 8),
            uint64_t{1} << 9 | uint64_t{1} << 1);
}

TEST(CompactColour, EveryCellHasThePlainFilesRankAndColourUnderBothGroups) {
  for (const int depth : {6, 8}) {
    const Coloured c = colouredOf(depth, 7 + uint64_t(depth));
    const std::vector<uint8_t> plainBytes = write(c, 0, 0);
    const auto plain = parse(plainBytes);
    ASSERT_TRUE(plain->contents.colour);
    for (const int group : {8, 48}) {
      SCOPED_TRACE("depth " + std::to_string(depth) + ", group " + std::to_string(group));
      ASSERT_TRUE(usesTransforms(c.dag, SymmetryGroup(group)));
      const std::vector<uint8_t> compactBytes = write(c, group, 0);
      for (const bool expand : {true, false}) {
        const auto compact = parse(compactBytes, expand);
        ASSERT_TRUE(compact->contents.colour);
        EXPECT_EQ(compact->contents.symmetryGroup, group);
        expectSameLookups(*plain->contents.colour, *compact->contents.colour, c.dag,
                          depth == 6 ? depth : 4);
        // The colour data sections do not depend on the levels' encoding.
        for (int k = 0; k <= depth; ++k) {
          const auto a = plain->contents.colour->levelSection(k);
          const auto b = compact->contents.colour->levelSection(k);
          EXPECT_TRUE(std::equal(a.begin(), a.end(), b.begin(), b.end())) << "level " << k;
        }
      }
    }
  }
}

TEST(CompactColour, BoundedErrorColoursReadTheSameThroughTheTransforms) {
  const Coloured c = colouredOf(7, 3);
  const auto plain = parse(write(c, 0, 4));
  const auto compact = parse(write(c, 48, 4));
  EXPECT_EQ(compact->contents.colour->maxError(), 4);
  expectSameLookups(*plain->contents.colour, *compact->contents.colour, c.dag, 5);
}

// `convert`'s path: the colour data sections copied as they are, both ways;
// plain -> compact -> plain gives the original bytes back.
TEST(CompactColour, ConvertingBothWaysKeepsTheColourBytes) {
  const Coloured c = colouredOf(7, 11);
  for (const int maxError : {0, 5}) {
    const std::vector<uint8_t> plainBytes = write(c, 0, maxError);
    const auto plain = parse(plainBytes);
    const auto copyOptions = [](const ColourAttribute& colour) {
      WriteOptions options;
      options.flushToDisk = false;
      options.colourMaxError = colour.maxError();
      for (int k = 0; k <= colour.depth(); ++k)
        options.colourLevels.push_back({.bytes = {},
                                        .file = {},
                                        .cells = colour.cellCount(k),
                                        .coded = colour.levelSection(k)});
      return options;
    };
    const std::string path = scratch("convert.svdag");
    writeCompactSvdag(path, plain->contents.dag, SymmetryGroup::Full, kTransform, "{}",
                      copyOptions(*plain->contents.colour));
    const std::vector<uint8_t> compactBytes = testing::readBytes(path);
    EXPECT_EQ(compactBytes, write(c, 48, maxError));  // as written from the colours
    const auto compact = parse(compactBytes);
    writeSvdag(path, compact->contents.dag, kTransform, "{}",
               copyOptions(*compact->contents.colour));
    EXPECT_EQ(testing::readBytes(path), plainBytes);
    std::filesystem::remove(path);
  }
}

// The file's table, an entry rewritten, and the table and header sealed again.
std::vector<SectionEntry> tableOf(const std::vector<uint8_t>& b) {
  FileHeader h;
  std::memcpy(&h, b.data(), sizeof h);
  std::vector<SectionEntry> table(h.sectionCount);
  std::memcpy(table.data(), b.data() + kTableOffset, table.size() * sizeof(SectionEntry));
  return table;
}
void seal(std::vector<uint8_t>& b, std::vector<SectionEntry> table, bool sections) {
  if (sections)
    for (SectionEntry& e : table) e.checksum = XXH3_64bits(b.data() + e.offset, e.length);
  std::memcpy(b.data() + kTableOffset, table.data(), table.size() * sizeof(SectionEntry));
  FileHeader h;
  std::memcpy(&h, b.data(), sizeof h);
  h.tableChecksum = XXH3_64bits(table.data(), table.size() * sizeof(SectionEntry));
  h.headerChecksum = XXH3_64bits(&h, offsetof(FileHeader, headerChecksum));
  std::memcpy(b.data(), &h, sizeof h);
}

std::string refusal(const std::vector<uint8_t>& bytes) {
  try {
    parse(bytes);
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Format) << e.what();
    return e.what();
  }
  return "";
}

TEST(CompactColour, AHostileFileIsRefusedNamingThePlaceAndTheFault) {
  const Coloured c = colouredOf(6, 5);
  const std::vector<uint8_t> good = write(c, 48, 0);
  ASSERT_TRUE(parse(good)->contents.colour);
  const std::vector<SectionEntry> table = tableOf(good);
  // Depth 6: 0 directory; 1 level 0, 2-3 colour 0-1; 4 level 1, 5 counts 1, 6 colour 2; ...
  ASSERT_EQ(table[1].kind, svdag::kCompactInteriorLevel);
  ASSERT_EQ(table[5].kind, colourfile::kCounts);

  // A count that the compact DAG does not give.
  {
    std::vector<uint8_t> b = good;
    const uint64_t at = table[5].offset + 8 + 8;  // the first count, after header and widths
    b[at] ^= 1;
    seal(b, table, true);
    const std::string e = refusal(b);
    EXPECT_NE(e.find("c.svdag: colour counts of level 1: node 0: count of level 3 cells is"),
              std::string::npos)
        << e;
  }
  // A reference's transform changed: another subtree below it, so other
  // ranks. Counts do not see it (a transform keeps every count), so what
  // refuses it is the canonical form: a transform that is not the least for
  // its subtree, or a node no longer the least of its class. One that keeps
  // both is a valid file of other voxels, whose colours are then read at the
  // cells of those voxels.
  {
    const uint64_t node = table[1].offset + compact::kLevelPrefixBytes;
    const uint32_t header = uint32_t(good[node]) | uint32_t(good[node + 1]) << 8;
    int code = 0;
    for (int o = 0; o < 8 && !code; ++o) code = int(header >> (2 * o) & 3);
    ASSERT_NE(code, 0);
    const int width = std::min<int>(good[table[1].offset + size_t(code) - 1], 6);
    const int original = good[node + 2] & ((1 << width) - 1);
    int refused = 0;
    for (int t = 0; t < std::min(48, 1 << width); ++t) {
      if (t == original) continue;
      std::vector<uint8_t> b = good;
      b[node + 2] = uint8_t((b[node + 2] & ~((1 << width) - 1)) | t);
      seal(b, table, true);
      const std::string e = refusal(b);
      if (e.empty()) {
        const auto other = parse(b);
        EXPECT_NE(voxelKeys(decodeDag(other->contents.dag)), voxelKeys(decodeDag(c.dag.view())));
        continue;
      }
      ++refused;
      // "compact DAG: not canonical: ..." or "level 0: byte B differs from the canonical layout".
      EXPECT_EQ(e.rfind("c.svdag: ", 0), 0u) << e;
      EXPECT_NE(e.find("canonical"), std::string::npos) << e;
    }
    EXPECT_GT(refused, 0);
  }
  // The table edited (its entries sealed, not the sections): the fault read.
  const auto withTable = [&](const std::function<void(std::vector<SectionEntry>&)>& edit) {
    std::vector<uint8_t> b = good;
    std::vector<SectionEntry> t = table;
    edit(t);
    seal(b, t, false);
    return refusal(b);
  };
  // Sections out of order: a count section and the colour data after it swapped.
  EXPECT_EQ(withTable([](std::vector<SectionEntry>& t) {
              std::swap(t[5].kind, t[6].kind);
              std::swap(t[5].level, t[6].level);
            }),
            "c.svdag: section 5 (colour counts of level 1): kind 8 level 2 where kind 7 level 1 is "
            "expected (the directory, then each level with its colour, then metadata)");
  // A plain level among compact ones: the file's layout is its level 0's.
  EXPECT_EQ(withTable([](std::vector<SectionEntry>& t) { t[4].kind = svdag::kInteriorLevel; }),
            "c.svdag: section 4 (interior level 1): kind 1 level 1 where kind 4 level 1 is "
            "expected (the directory, then each level with its colour, then metadata)");
}

// Every byte flipped is refused (the checksums); resealed, every bit of a
// count section is refused by the counts recomputed from the reduced DAG.
TEST(CompactColour, EveryFlipAndEveryResealedCountBitIsRefused) {
  const Coloured c = colouredOf(5, 2);
  const std::vector<uint8_t> good = write(c, 48, 0);
  testing::expectEveryFlipRefused(good);
  const std::vector<SectionEntry> table = tableOf(good);
  int counts = 0;
  for (const SectionEntry& e : table) {
    if (e.kind != colourfile::kCounts) continue;
    ++counts;
    for (uint64_t bit = 0; bit < 8 * e.length; ++bit) {
      std::vector<uint8_t> b = good;
      b[e.offset + bit / 8] ^= uint8_t(1u << (bit % 8));
      seal(b, table, true);
      const std::string fault = refusal(b);
      EXPECT_EQ(fault.rfind("c.svdag: colour counts of level " + std::to_string(e.level) + ": ", 0),
                0u)
          << "bit " << bit << ": " << fault;
    }
  }
  EXPECT_EQ(counts, 2);
}

}  // namespace
}  // namespace svodag

namespace svodag {
namespace {

// The writer's count sections of compact levels, made level by level in
// their final widths, are the bytes of the counts as u64 encoded (what the
// reader recomputes), and each level is let go once, after the level above
// it is counted.
TEST(CompactColour, CountSectionsMadeInTheirWidthsAreTheCountsEncoded) {
  for (const int depth : {3, 4, 5, 6, 7}) {
    for (const uint64_t seed : {1u, 2u, 3u}) {
      const Coloured c = colouredOf(depth, seed);
      for (const int group : {8, 48}) {
        SCOPED_TRACE("depth " + std::to_string(depth) + " seed " + std::to_string(seed) +
                     " group " + std::to_string(group));
        const auto file = parse(write(c, group, 0), false);
        const std::vector<std::span<const uint8_t>>& levels = file->contents.compactLevels;
        ASSERT_EQ(levels.size(), size_t(depth - 1));
        const CellCounts counts = countCompactCells(depth, levels);
        std::vector<int> released;
        const CountSections sections =
            encodeCompactCountSections(depth, levels, [&](int l) { released.push_back(l); });
        testing::expectTheCountsEncoded(sections, counts, released, depth);
      }
    }
  }
}

}  // namespace
}  // namespace svodag
