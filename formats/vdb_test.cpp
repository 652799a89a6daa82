#include "formats/vdb.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>

#include "core/error.h"
#include "core/svo.h"
#include "formats/stats.h"
#include "formats/svdag.h"
#include "pipeline/build.h"
#include "core/reduce.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

std::string scratch(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("svodag-test-" + std::to_string(::getpid()) + "-" + name)).string();
}

// What an import's reader may take: enough for these grids, and a mutant
// that asks for more fails fast.
constexpr uint64_t kImportMemory = uint64_t{256} << 20;

std::string readAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void writeAll(const std::string& path, const std::string& bytes) { std::ofstream(path, std::ios::binary) << bytes; }

// A canonical DAG of depth 21 whose top 8 levels branch 8 ways into one
// chain of single children: 2^24 bricks of one voxel, each alone in its
// 4096^3 node of OpenVDB (the 824-byte file of the report).
Dag isolatedBricks() {
  Dag dag;
  dag.depth = 21;
  for (int l = 0; l < 19; ++l) dag.interior.push_back(l < 8 ? std::vector<uint32_t>{0xff, 0, 0, 0, 0, 0, 0, 0, 0} : std::vector<uint32_t>{0x01, 0});
  dag.leaves = {1};
  return dag;
}

}  // namespace

TEST(Vdb, AGridNameThatIsNotUtf8IsImportedAsValidUtf8) {
  // The name goes into the DAG's JSON metadata; a byte 0x80 there was an exception, exit 70.
  const VoxelSet set = testing::randomSurfaceVoxels(4, 5);
  const std::string path = scratch("bad-name.vdb"), output = scratch("bad-name.svdag");
  exportVdb(set, WorldTransform{{0, 0, 0}, 1}, path, std::string("a\x80" "b\xff", 4));
  const ImportedVolume back = importVdb(path, std::nullopt, kImportMemory);
  EXPECT_EQ(back.gridName, "a\xef\xbf\xbd" "b\xef\xbf\xbd");
  EXPECT_EQ(writeImportedVolume(back, path, output), set.voxelCount());
  EXPECT_NE(SvdagFile::open(output).contents().metadataJson.find("\"openvdb_grid\":\"a\xef\xbf\xbd" "b"), std::string::npos);
  std::filesystem::remove(path);
  std::filesystem::remove(output);
}

TEST(Vdb, ExportThenImportGivesTheSameVoxelsAndTransform) {
  const VoxelSet set = testing::randomSurfaceVoxels(7, 3);
  const WorldTransform transform{{500000.25, 5000000.5, -12.0}, 0.001};
  const std::string path = scratch("roundtrip.vdb");
  exportVdb(set, transform, path, "surface");
  const ImportedVolume back = importVdb(path, std::nullopt, kImportMemory);
  std::filesystem::remove(path);
  EXPECT_EQ(back.gridName, "surface");
  EXPECT_EQ(back.voxels, set);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(back.transform.origin[a], transform.origin[a], 1e-9);
  EXPECT_DOUBLE_EQ(back.transform.voxelSize, transform.voxelSize);
}

TEST(Vdb, MeasuresMemoryAndFile) {
  const VoxelSet set = testing::randomSurfaceVoxels(8, 4);
  const VdbSizes sizes = measureVdb(set, {}, scratch("measure.vdb"));
  EXPECT_GT(sizes.memUsageBytes, set.bricks.size());
  EXPECT_GT(sizes.fileBytes, 0u);
  EXPECT_FALSE(std::filesystem::exists(scratch("measure.vdb")));
}

TEST(Vdb, MissingFileAndGridAreClearErrors) {
  try {
    importVdb(scratch("does-not-exist.vdb"), std::nullopt, kImportMemory);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("does-not-exist.vdb"), std::string::npos);
  }
  const std::string path = scratch("named.vdb");
  exportVdb(testing::voxelsAt(4, {{1, 1, 1}}), {}, path, "a");
  EXPECT_THROW(importVdb(path, "b", kImportMemory), Error);
  std::filesystem::remove(path);
}

}  // namespace svodag

namespace svodag {

TEST(Vdb, ATinyDagOfIsolatedBricksIsCostedAtItsNodesAndRefused) {
  const std::string path = scratch("isolated.svdag");
  writeSvdag(path, isolatedBricks().view(), {}, "{}");
  EXPECT_LT(std::filesystem::file_size(path), 2000u);
  const SvdagFile file = SvdagFile::open(path);
  EXPECT_EQ(file.contents().voxelCount, uint64_t{1} << 24);
  // Each brick pays for a leaf node, a 128^3 and a 4096^3 node of its own.
  const uint64_t bytes = exportVdbBytes(file.contents().dag, VdbGridType::Bool);
  EXPECT_GT(bytes, (uint64_t{1} << 24) * 300000);
  try {
    checkExpansionFits(path, "export", bytes, uint64_t{8} << 30);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Usage);
    EXPECT_NE(std::string(e.what()).find(path + ": export would need about 5.1 TB of memory; the limit is 8.6 GB"), std::string::npos) << e.what();
  }
  try {
    computeStats(file.contents(), path, ::testing::TempDir(), uint64_t{8} << 30);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Usage);
    EXPECT_NE(std::string(e.what()).find(path + ": stats would need about"), std::string::npos) << e.what();
  }
  std::filesystem::remove(path);
}

TEST(Vdb, TheGridCostIsNotBelowWhatOpenVdbTakes) {
  for (uint64_t seed : {1, 2, 3}) {
    const VoxelSet set = testing::randomSurfaceVoxels(9, seed);
    const Dag dag = reduceToDag(buildSvo(set));
    const uint64_t estimate = vdbGridBytes(dag.view(), VdbGridType::Mask);
    const uint64_t used = measureVdb(set, {}, scratch("cost.vdb")).memUsageBytes;
    EXPECT_GE(estimate, used);
    EXPECT_LE(estimate, 2 * used);
  }
}

TEST(Vdb, TinyVoxelsAreWrittenInScaledUnitsAndReadBack) {
  const VoxelSet set = testing::randomSurfaceVoxels(6, 4);
  for (double voxelSize : {1.4e-5, 1e-7, 3e-12, 1e-300}) {
    SCOPED_TRACE(voxelSize);
    const WorldTransform transform{{voxelSize * 1000.5, -voxelSize * 3e6, 0.0}, voxelSize};
    const std::string path = scratch("tiny.vdb");
    exportVdb(set, transform, path);
    const ImportedVolume back = importVdb(path, std::nullopt, kImportMemory);
    std::filesystem::remove(path);
    EXPECT_EQ(back.voxels, set);
    EXPECT_EQ(back.transform.voxelSize, voxelSize);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(back.transform.origin[a], transform.origin[a], 1e-9 * voxelSize);
    EXPECT_GT(measureVdb(set, transform, scratch("tiny-measure.vdb")).fileBytes, 0u);
  }
  // Voxels of 1e-300 at 1 mm from the origin: no double transform holds them.
  try {
    exportVdb(set, {{0.001, 0, 0}, 1e-300}, scratch("far.vdb"));
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Usage);
    EXPECT_NE(std::string(e.what()).find("more than OpenVDB's transform can hold"), std::string::npos) << e.what();
  }
}

TEST(Vdb, BoolAndMaskGridsAreWrittenAndBothImported) {
  const VoxelSet set = testing::randomSurfaceVoxels(7, 6);
  for (VdbGridType type : {VdbGridType::Bool, VdbGridType::Mask}) {
    const std::string path = scratch("typed.vdb");
    exportVdb(set, {}, path, "g", type);
    const std::string bytes = readAll(path);
    EXPECT_NE(bytes.find(type == VdbGridType::Bool ? "Tree_bool_5_4_3" : "Tree_mask_5_4_3"), std::string::npos);
    EXPECT_EQ(importVdb(path, std::nullopt, kImportMemory).voxels, set);
    std::filesystem::remove(path);
  }
  EXPECT_EQ(parseVdbGridType("bool"), VdbGridType::Bool);
  EXPECT_THROW(parseVdbGridType("float"), Error);
}

// Bit flips and truncations of a real file: the import either reads a grid
// or says the file is at fault, naming it; it never crashes and never
// reports an internal error (what svodag import --vdb runs).
TEST(Vdb, CorruptFilesAreTheFilesFaultNeverACrash) {
  const std::string good = scratch("good.vdb");
  exportVdb(testing::randomSurfaceVoxels(6, 9), {{1, 2, 3}, 0.5}, good);
  const std::string original = readAll(good);
  std::filesystem::remove(good);
  const std::string mutant = scratch("mutant.vdb"), output = scratch("mutant.svdag");
  std::mt19937_64 random(7);
  int corrupt = 0, read = 0;
  for (int i = 0; i < 80; ++i) {
    std::string bytes = original;
    const bool truncate = i % 4 == 3;
    if (truncate) {
      bytes.resize(random() % bytes.size());
    } else {
      for (int flips = 1 + int(random() % 3); flips > 0; --flips) bytes[random() % bytes.size()] ^= char(1 << (random() % 8));
    }
    writeAll(mutant, bytes);
    try {
      writeImportedVolume(importVdb(mutant, std::nullopt, kImportMemory), mutant, output);
      ++read;
      EXPECT_FALSE(truncate) << "a truncation to " << bytes.size() << " bytes was read";
    } catch (const Error& e) {
      // Input: the file's fault; Usage: a grid of more voxels than the limit.
      EXPECT_TRUE(e.kind() == ErrorKind::Input || e.kind() == ErrorKind::Usage) << i << ": " << e.what();
      EXPECT_EQ(std::string(e.what()).rfind(mutant + ": ", 0), 0u) << i << ": " << e.what();
      corrupt += std::string(e.what()).find("corrupt or unreadable OpenVDB file") != std::string::npos;
    }
    std::filesystem::remove(output);
  }
  std::filesystem::remove(mutant);
  EXPECT_GT(corrupt, 20);
  std::printf("%d of 80 mutants read, %d reported corrupt\n", read, corrupt);
}

}  // namespace svodag
