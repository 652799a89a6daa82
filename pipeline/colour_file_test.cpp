// The colour attribute in the file (formats/colour_attribute.h), here beside
// the octree colours it is checked against: written from each level's colours,
// validated byte by byte when read, and looked up cell by cell against the
// in-memory octree colours (pipeline/octree_colours.h).
#include "formats/colour_attribute.h"

#include <gtest/gtest.h>
#include <unistd.h>
#include <xxhash.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>

#include "core/octree_index.h"
#include "core/reduce.h"
#include "formats/mesh/triangle_stream.h"
#include "formats/svdag.h"
#include "formats/svdag_layout.h"
#include "pipeline/octree_colours.h"
#include "pipeline/voxelize.h"
#include "tests/support/coloured_mesh.h"
#include "tests/support/count_sections.h"
#include "tests/support/svdag_bytes.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

std::string scratch(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("svodag-colour-test-" + std::to_string(::getpid()) + "-" + name))
      .string();
}

const WorldTransform kTransform{{0, 0, 0}, 1};

// A DAG with its octree colours (pre-order) from per-voxel linear colours.
struct Coloured {
  Dag dag;
  std::vector<Srgb8> preorder;
  std::vector<std::vector<Srgb8>> levels;
};

Coloured colouredOf(const VoxelSet& set, const VoxelLinearColours& voxels) {
  Coloured c;
  c.dag = reduceToDag(buildSvo(set));
  c.preorder = octreeColours(c.dag.view(), countOctreeNodes(c.dag.view()), voxels);
  c.levels = colourLevelsOfPreorder(c.dag.view(), c.preorder);
  return c;
}

// Smooth colours with some noise, and some voxels no surface reached.
Coloured randomColoured(int depth, uint64_t seed) {
  const VoxelSet set = testing::randomSurfaceVoxels(depth, seed);
  std::mt19937 rng{uint32_t(seed)};
  VoxelLinearColours voxels;
  for (uint64_t key : voxelKeys(set)) {
    const VoxelCoord v = mortonDecode(key);
    voxels.rgb.push_back(
        {uint16_t(v.x * 2000 + rng() % 3000), uint16_t(v.y * 1500 + rng() % 500), uint16_t(rng())});
    voxels.known.push_back(rng() % 7 != 0);
  }
  return colouredOf(set, voxels);
}

WriteOptions colourOptions(const std::vector<std::vector<Srgb8>>& levels, int maxError) {
  WriteOptions options;
  options.flushToDisk = false;
  for (const auto& level : levels)
    options.colourLevels.push_back(
        {{reinterpret_cast<const uint8_t*>(level.data()), level.size() * 3}, {}, level.size()});
  options.colourMaxError = maxError;
  return options;
}

std::vector<uint8_t> writeColoured(const Coloured& c, int maxError) {
  const std::string path = scratch("c.svdag");
  writeSvdag(path, c.dag.view(), kTransform, "{}", colourOptions(c.levels, maxError));
  std::vector<uint8_t> bytes = testing::readBytes(path);
  std::filesystem::remove(path);
  return bytes;
}

std::unique_ptr<testing::ParsedSvdag> parse(const std::vector<uint8_t>& bytes) {
  return testing::parseAligned(bytes, "c.svdag");
}

// Every cell of every level, through the file's counts, against the
// pre-order colours through the in-memory counts: the rank is the cell's
// place in the level's Morton order, and the colour is within `maxError`
// of the lossless one (equal when 0), by each lookup.
void checkEveryCell(const Coloured& c, const VoxelSet& set, const ColourAttribute& colour,
                    int maxError) {
  const DagView dag = c.dag.view();
  const OctreeNodeCounts counts = countOctreeNodes(dag);
  const std::vector<uint64_t> keys = voxelKeys(set);
  for (int level = 0; level <= dag.depth; ++level) {
    std::vector<uint64_t> cells;
    for (uint64_t key : keys) cells.push_back(key >> (3 * (dag.depth - level)));
    cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
    const std::vector<Srgb8> all = colour.levelColours(level);
    ASSERT_EQ(all.size(), cells.size());
    ASSERT_EQ(colour.cellCount(level), cells.size());
    const uint32_t size = uint32_t{1} << level;
    for (uint32_t x = 0; x < size; ++x)
      for (uint32_t y = 0; y < size; ++y)
        for (uint32_t z = 0; z < size; ++z) {
          const int64_t index = octreeNodeIndex(dag, counts, level, {x, y, z});
          const std::optional<uint64_t> rank = colour.rank(level, {x, y, z});
          ASSERT_EQ(rank.has_value(), index >= 0) << "level " << level;
          if (!rank) {
            ASSERT_FALSE(colour.colourAt(level, {x, y, z}).has_value());
            continue;
          }
          const auto at = std::lower_bound(cells.begin(), cells.end(), mortonEncode({x, y, z}));
          ASSERT_EQ(*rank, uint64_t(at - cells.begin())) << "level " << level;
          const Srgb8 expected = c.preorder[size_t(index)];
          const Srgb8 got = *colour.colourAt(level, {x, y, z});
          ASSERT_EQ(got, colour.value(level, *rank));
          ASSERT_EQ(got, all[size_t(*rank)]);
          ASSERT_EQ(expected, c.levels[size_t(level)][size_t(*rank)]);
          for (int ch = 0; ch < 3; ++ch)
            ASSERT_LE(std::abs(int(got[size_t(ch)]) - int(expected[size_t(ch)])), maxError)
                << "level " << level << " cell " << x << " " << y << " " << z << " channel " << ch;
        }
    // Outside the grid: no cell.
    ASSERT_FALSE(colour.rank(level, {size, 0, 0}).has_value());
  }
}

// A file's section i (table order), with its bytes replaced by `content`
// and every checksum resealed: what a broken or hostile tool could write.
std::vector<uint8_t> withSection(const std::vector<uint8_t>& bytes, size_t index,
                                 const std::vector<uint8_t>& content) {
  svdag::FileHeader header;
  std::memcpy(&header, bytes.data(), sizeof header);
  std::vector<svdag::SectionEntry> table(header.sectionCount);
  std::memcpy(table.data(), bytes.data() + svdag::kTableOffset,
              table.size() * sizeof(svdag::SectionEntry));
  std::vector<uint8_t> out(bytes.begin(), bytes.begin() + ptrdiff_t(table[0].offset));
  for (size_t i = 0; i < table.size(); ++i) {
    while (out.size() % 8) out.push_back(0);
    std::vector<uint8_t> s(bytes.begin() + ptrdiff_t(table[i].offset),
                           bytes.begin() + ptrdiff_t(table[i].offset + table[i].length));
    if (i == index) s = content;
    table[i].offset = out.size();
    table[i].length = s.size();
    table[i].checksum = XXH3_64bits(s.data(), s.size());
    out.insert(out.end(), s.begin(), s.end());
  }
  std::memcpy(out.data() + svdag::kTableOffset, table.data(),
              table.size() * sizeof(svdag::SectionEntry));
  header.tableChecksum =
      XXH3_64bits(out.data() + svdag::kTableOffset, table.size() * sizeof(svdag::SectionEntry));
  header.headerChecksum = XXH3_64bits(&header, offsetof(svdag::FileHeader, headerChecksum));
  std::memcpy(out.data(), &header, sizeof header);
  return out;
}

std::vector<uint8_t> sectionOf(const std::vector<uint8_t>& bytes, size_t index) {
  svdag::SectionEntry e;
  std::memcpy(&e, bytes.data() + svdag::kTableOffset + index * sizeof e, sizeof e);
  return {bytes.begin() + ptrdiff_t(e.offset), bytes.begin() + ptrdiff_t(e.offset + e.length)};
}

uint32_t kindOf(const std::vector<uint8_t>& bytes, size_t index) {
  svdag::SectionEntry e;
  std::memcpy(&e, bytes.data() + svdag::kTableOffset + index * sizeof e, sizeof e);
  return e.kind;
}

}  // namespace

TEST(ColourFile, EveryCellOfRandomSetsLosslessAndWithinTheBound) {
  for (int depth : {3, 4, 5}) {
    for (uint64_t seed : {1u, 2u}) {
      const VoxelSet set = testing::randomSurfaceVoxels(depth, seed);
      const Coloured c = randomColoured(depth, seed);
      for (int maxError : {0, 1, 2, 4, 8, 127, 200, 255}) {
        SCOPED_TRACE("depth " + std::to_string(depth) + " seed " + std::to_string(seed) +
                     " error " + std::to_string(maxError));
        const auto parsed = parse(writeColoured(c, maxError));
        ASSERT_TRUE(parsed->contents.colour);
        EXPECT_EQ(parsed->contents.colour->maxError(), maxError);
        checkEveryCell(c, set, *parsed->contents.colour, maxError);
      }
    }
  }
}

TEST(ColourFile, EveryVoxelOfARealMeshThroughTheInCorePath) {
  // The avocado (CC0, 682 triangles, vertex colours) at depth 7.
  const std::string mesh = std::string(SVODAG_SOURCE_DIR) + "/tests/data/avocado_lite.ply";
  const testing::OctreeColouring o =
      testing::colourOctree(testing::readColouredMesh(mesh), 7, mesh);
  ASSERT_GT(o.set.voxelCount(), 5000u);
  const Coloured c{o.dag, o.preorder, o.levels};
  for (int maxError : {0, 4}) {
    SCOPED_TRACE("error " + std::to_string(maxError));
    const auto parsed = parse(writeColoured(c, maxError));
    checkEveryCell(c, o.set, *parsed->contents.colour, maxError);
  }
}

TEST(ColourFile, LevelsGivenAsFilesWriteTheSameBytes) {
  const Coloured c = randomColoured(5, 7);
  const std::vector<uint8_t> inMemory = writeColoured(c, 2);
  WriteOptions options = colourOptions(c.levels, 2);
  std::vector<std::string> files;
  for (size_t k = 0; k < c.levels.size(); ++k) {
    files.push_back(scratch("level" + std::to_string(k)));
    std::ofstream(files.back(), std::ios::binary)
        .write(reinterpret_cast<const char*>(c.levels[k].data()),
               std::streamsize(c.levels[k].size() * 3));
    options.colourLevels[k].bytes = {};
    options.colourLevels[k].file = files.back();
  }
  const std::string path = scratch("files.svdag");
  writeSvdag(path, c.dag.view(), kTransform, "{}", options);
  EXPECT_EQ(testing::readBytes(path), inMemory);
  std::filesystem::remove(path);
  for (const std::string& f : files) std::filesystem::remove(f);
}

TEST(ColourFile, AFileWithoutColourIsWrittenAsBefore) {
  const Coloured c = randomColoured(5, 3);
  const std::string path = scratch("plain.svdag");
  writeSvdag(path, c.dag.view(), kTransform, "{}");
  const std::vector<uint8_t> bytes = testing::readBytes(path);
  std::filesystem::remove(path);
  svdag::FileHeader header;
  std::memcpy(&header, bytes.data(), sizeof header);
  EXPECT_EQ(header.version, 1u);
  EXPECT_EQ(header.sectionCount, 5u);
  EXPECT_FALSE(parse(bytes)->contents.colour);
}

TEST(ColourFile, TheLayoutPutsEachLevelsColourAfterIt) {
  // Depth 5: directory; level 0, colour 0, 1; level 1, counts 1, colour 2;
  // level 2, counts 2, colour 3; leaf level 3, colour 4, 5; metadata.
  const Coloured c = randomColoured(5, 1);
  const std::vector<uint8_t> bytes = writeColoured(c, 0);
  svdag::FileHeader header;
  std::memcpy(&header, bytes.data(), sizeof header);
  EXPECT_EQ(header.version, 2u);
  const std::vector<uint32_t> kinds{6, 1, 8, 8, 1, 7, 8, 1, 7, 8, 2, 8, 8, 3};
  ASSERT_EQ(header.sectionCount, kinds.size());
  for (size_t i = 0; i < kinds.size(); ++i) EXPECT_EQ(kindOf(bytes, i), kinds[i]) << i;
}

TEST(ColourFile, EveryByteOfTheCountsAndHeadersIsChecked) {
  // Flipped and resealed: every byte of the directory and the count sections,
  // and the header and group offsets of each data section, must be refused
  // with the section named; a flipped value bit may give another valid file.
  const Coloured c = randomColoured(5, 4);
  for (int maxError : {0, 3}) {
    const std::vector<uint8_t> bytes = writeColoured(c, maxError);
    svdag::FileHeader header;
    std::memcpy(&header, bytes.data(), sizeof header);
    for (size_t i = 0; i < header.sectionCount; ++i) {
      const uint32_t kind = kindOf(bytes, i);
      if (kind < colourfile::kDirectory) continue;
      const std::vector<uint8_t> section = sectionOf(bytes, i);
      size_t checked = section.size();
      // Of a data section: its header and the first group's offset.
      if (kind == colourfile::kData) checked = 16;
      for (size_t at = 0; at < checked; ++at)
        for (uint8_t bit : {uint8_t(1), uint8_t(0x10), uint8_t(0x80)}) {
          // Any block size of 2^4..2^7 is valid: one value codes alike in all.
          if (kind == colourfile::kData && at == 0 && bit == 1) continue;
          std::vector<uint8_t> changed = section;
          changed[at] ^= bit;
          const std::string error = testing::parseError(withSection(bytes, i, changed));
          ASSERT_NE(error, "") << "section " << i << " byte " << at << " bit " << int(bit);
          EXPECT_TRUE(error.find("colour") != std::string::npos ||
                      error.find("attribute directory") != std::string::npos)
              << error;
        }
      // One byte more or less: refused too.
      std::vector<uint8_t> longer = section;
      longer.push_back(0);
      EXPECT_NE(testing::parseError(withSection(bytes, i, longer)), "") << "section " << i;
      std::vector<uint8_t> shorter(section.begin(), section.end() - 1);
      EXPECT_NE(testing::parseError(withSection(bytes, i, shorter)), "") << "section " << i;
    }
  }
}

TEST(ColourFile, AnyFlipIsRefusedOrReadsAsAValidFile) {
  // Every byte of every colour section flipped and resealed: the reader
  // refuses it (a Format error) or it reads, and then every lookup runs and
  // agrees with the level's decoded values.
  const Coloured c = randomColoured(4, 9);
  const VoxelSet set = testing::randomSurfaceVoxels(4, 9);
  const std::vector<uint8_t> bytes = writeColoured(c, 1);
  svdag::FileHeader header;
  std::memcpy(&header, bytes.data(), sizeof header);
  for (size_t i = 0; i < header.sectionCount; ++i) {
    if (kindOf(bytes, i) != colourfile::kData) continue;
    const std::vector<uint8_t> section = sectionOf(bytes, i);
    for (size_t at = 0; at < section.size(); ++at) {
      std::vector<uint8_t> changed = section;
      changed[at] ^= 0x04;
      const std::vector<uint8_t> file = withSection(bytes, i, changed);
      if (!testing::parseError(file).empty()) continue;
      const auto parsed = parse(file);
      const ColourAttribute& colour = *parsed->contents.colour;
      for (int level = 0; level <= 4; ++level) {
        const std::vector<Srgb8> all = colour.levelColours(level);
        for (uint64_t r = 0; r < all.size(); ++r) ASSERT_EQ(colour.value(level, r), all[r]);
      }
    }
  }
  (void)set;
}

TEST(ColourFile, FaultsNameTheFileAndTheColourLevel) {
  const Coloured c = randomColoured(5, 5);
  const std::vector<uint8_t> bytes = writeColoured(c, 0);
  // Section 5 is the counts of level 1; 2 is colour level 0.
  std::vector<uint8_t> counts = sectionOf(bytes, 5);
  counts[8] += 1;  // a width one bit wider than the largest count needs
  EXPECT_EQ(testing::parseError(withSection(bytes, 5, counts))
                .rfind("test.svdag: colour counts of level 1: width of level 3 is ", 0),
            0u);
  std::vector<uint8_t> data = sectionOf(bytes, 2);
  data[0] = 9;
  EXPECT_EQ(testing::parseError(withSection(bytes, 2, data)),
            "test.svdag: colour level 0: block of 2^9 values outside [2^4, 2^7]");
  // A value out of range: base 255 and a residual of 1 in a lossless block.
  std::vector<uint8_t> root = sectionOf(bytes, 2);
  root[16] = 255;                    // the block's red base (the stream starts after 1 group)
  root[19] = uint8_t(root[19] | 1);  // red width 1
  EXPECT_NE(testing::parseError(withSection(bytes, 2, root)).find("test.svdag: colour level 0: "),
            std::string::npos);
}

TEST(ColourFile, LookupsOutsideTheLevelsAreRefused) {
  const Coloured c = randomColoured(4, 8);
  const auto parsed = parse(writeColoured(c, 0));
  const ColourAttribute& colour = *parsed->contents.colour;
  EXPECT_THROW(colour.value(2, colour.cellCount(2)), Error);
  EXPECT_THROW(colour.levelColours(5), Error);
  EXPECT_THROW(colour.cellCount(-1), Error);
  EXPECT_FALSE(colour.rank(5, {0, 0, 0}).has_value());
  EXPECT_EQ(colour.value(2, colour.cellCount(2) - 1), c.levels[2].back());
}

TEST(ColourFile, TheWriterRefusesColoursThatDoNotFitTheLevels) {
  const Coloured c = randomColoured(4, 6);
  std::vector<std::vector<Srgb8>> levels = c.levels;
  levels[3].pop_back();
  EXPECT_THROW(
      writeSvdag(scratch("bad.svdag"), c.dag.view(), kTransform, "{}", colourOptions(levels, 0)),
      Error);
  EXPECT_THROW(writeSvdag(scratch("bad.svdag"), c.dag.view(), kTransform, "{}",
                          colourOptions(c.levels, 256)),
               Error);
  EXPECT_FALSE(std::filesystem::exists(scratch("bad.svdag")));
}

// The writer's count sections, made level by level in their final widths,
// are the bytes of the counts as u64 encoded (what the reader recomputes),
// and each DAG level is let go once, after the level above it is counted.
TEST(ColourFile, CountSectionsMadeInTheirWidthsAreTheCountsEncoded) {
  for (int depth : {3, 4, 5, 6, 7}) {
    for (uint64_t seed : {1u, 2u, 3u}) {
      SCOPED_TRACE("depth " + std::to_string(depth) + " seed " + std::to_string(seed));
      const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(depth, seed)));
      const CellCounts counts = countCells(dag.view());
      std::vector<int> released;
      const CountSections sections =
          encodeCountSections(dag.view(), [&](int l) { released.push_back(l); });
      testing::expectTheCountsEncoded(sections, counts, released, depth);
    }
  }
}

}  // namespace svodag
