#include "formats/vdb.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/error.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

std::string scratch(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("svodag-test-" + std::to_string(::getpid()) + "-" + name)).string();
}

}  // namespace

TEST(Vdb, ExportThenImportGivesTheSameVoxelsAndTransform) {
  const VoxelSet set = testing::randomSurfaceVoxels(7, 3);
  const WorldTransform transform{{500000.25, 5000000.5, -12.0}, 0.001};
  const std::string path = scratch("roundtrip.vdb");
  exportVdb(set, transform, path, "surface");
  const ImportedVolume back = importVdb(path);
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
    importVdb(scratch("does-not-exist.vdb"));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("does-not-exist.vdb"), std::string::npos);
  }
  const std::string path = scratch("named.vdb");
  exportVdb(testing::voxelsAt(4, {{1, 1, 1}}), {}, path, "a");
  EXPECT_THROW(importVdb(path, "b"), Error);
  std::filesystem::remove(path);
}

}  // namespace svodag
