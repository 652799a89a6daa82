// Version-2 .svdag files with compact levels: written, read back, refused.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <xxhash.h>

#include "core/error.h"
#include "formats/compact.h"
#include "formats/svdag.h"
#include "formats/svdag_layout.h"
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
              "test.svdag: level 1: symmetry group differs from the root level's");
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
    EXPECT_NE(parseError(sealedFile(6, bad, voxels, 8))
                  .find("test.svdag: compact DAG: not canonical: leaf level"),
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
