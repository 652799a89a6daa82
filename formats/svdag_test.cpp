#include "formats/svdag.h"

#include <gtest/gtest.h>

#include <bit>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "core/error.h"
#include "formats/svdag_layout.h"
#include "pipeline/reduce.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

std::string scratch(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("svodag-test-" + std::to_string(::getpid()) + "-" + name)).string();
}

std::vector<uint8_t> readBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

std::string parseError(const std::vector<uint8_t>& bytes) {
  std::vector<uint64_t> aligned((bytes.size() + 7) / 8);
  std::memcpy(aligned.data(), bytes.data(), bytes.size());
  try {
    parseSvdag({reinterpret_cast<const uint8_t*>(aligned.data()), bytes.size()}, "test.svdag");
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Format);
    return e.what();
  }
  return "";
}

const WorldTransform kTransform{{500000.125, 5000000.25, 12.5}, 0.001};

}  // namespace

TEST(Svdag, WriteThenReadGivesTheSameDag) {
  const VoxelSet set = testing::randomSurfaceVoxels(9, 6);
  const Dag dag = reduceToDag(buildSvo(set));
  const std::string path = scratch("roundtrip.svdag");
  writeSvdag(path, dag.view(), kTransform, R"({"source":"test"})");
  {
    const SvdagFile file = SvdagFile::open(path);
    const SvdagContents& c = file.contents();
    EXPECT_EQ(c.transform, kTransform);
    EXPECT_EQ(c.voxelCount, set.voxelCount());
    EXPECT_EQ(c.metadataJson, R"({"source":"test"})");
    EXPECT_EQ(decodeDag(c.dag), set);
    ASSERT_EQ(c.dag.interior.size(), dag.interior.size());
    for (size_t l = 0; l < dag.interior.size(); ++l)
      EXPECT_TRUE(std::ranges::equal(c.dag.interior[l], dag.interior[l])) << "level " << l;
    EXPECT_TRUE(std::ranges::equal(c.dag.leaves, dag.leaves));
    EXPECT_EQ(c.fileBytes, std::filesystem::file_size(path));
  }
  std::filesystem::remove(path);
}

TEST(Svdag, RootLevelComesFirstSoAPrefixHoldsTheCoarseLevels) {
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(8, 2)));
  const std::string path = scratch("order.svdag");
  writeSvdag(path, dag.view(), kTransform, "{}");
  const std::vector<uint8_t> bytes = readBytes(path);
  std::filesystem::remove(path);
  // Depth 8: interior levels 0..5, the leaf level 6, then metadata.
  svdag::SectionEntry table[8];
  std::memcpy(table, bytes.data() + svdag::kTableOffset, sizeof table);
  for (int i = 1; i < 8; ++i) EXPECT_GT(table[i].offset, table[i - 1].offset);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(table[i].kind, svdag::kInteriorLevel);
  EXPECT_EQ(table[0].length, 4u * (1 + std::popcount(dag.interior[0][0])));
  EXPECT_EQ(table[6].kind, svdag::kLeafLevel);
  EXPECT_EQ(table[7].kind, svdag::kMetadata);
}

TEST(Svdag, WriterRefusesEmptyAndNonMinimalDags) {
  const std::string path = scratch("refused.svdag");
  Dag empty;
  empty.depth = 5;
  empty.interior.resize(3);
  EXPECT_THROW(writeSvdag(path, empty.view(), kTransform, "{}"), Error);
  Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(6, 3)));
  ASSERT_GE(dag.leaves.size(), 2u);
  std::swap(dag.leaves[0], dag.leaves[1]);
  EXPECT_THROW(writeSvdag(path, dag.view(), kTransform, "{}"), Error);
  EXPECT_THROW(writeSvdag(path, reduceToDag(buildSvo(testing::randomSurfaceVoxels(6, 3))).view(), kTransform, "not json"), Error);
  EXPECT_FALSE(std::filesystem::exists(path));
}

TEST(Svdag, AFailedWriteLeavesTheOldFileAndNoTemporary) {
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(6, 8)));
  const std::string dir = scratch("dir");
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/out.svdag";
  writeSvdag(path, dag.view(), kTransform, "{}");
  const auto before = readBytes(path);
  // Writing into a directory that is gone fails before anything is replaced.
  EXPECT_THROW(writeSvdag(dir + "/missing/out.svdag", dag.view(), kTransform, "{}"), Error);
  EXPECT_EQ(readBytes(path), before);
  size_t files = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(dir)) ++files;
  EXPECT_EQ(files, 1u);
  std::filesystem::remove_all(dir);
}

TEST(Svdag, EveryTruncationIsAClearError) {
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(5, 1)));
  const std::string path = scratch("trunc.svdag");
  writeSvdag(path, dag.view(), kTransform, R"({"a":1})");
  const std::vector<uint8_t> bytes = readBytes(path);
  std::filesystem::remove(path);
  for (size_t cut = 0; cut < bytes.size(); ++cut) {
    const std::string error = parseError(std::vector<uint8_t>(bytes.begin(), bytes.begin() + cut));
    ASSERT_NE(error, "") << "cut at " << cut;
    EXPECT_EQ(error.rfind("test.svdag: ", 0), 0u) << error;
  }
  EXPECT_EQ(parseError(bytes), "");
}

TEST(Svdag, EveryFlippedByteIsAClearError) {
  // Checksums cover the header, table and sections; padding must be zero; nothing may follow.
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(5, 2)));
  const std::string path = scratch("flip.svdag");
  writeSvdag(path, dag.view(), kTransform, R"({"a":1})");
  const std::vector<uint8_t> bytes = readBytes(path);
  std::filesystem::remove(path);
  for (size_t at = 0; at < bytes.size(); ++at) {
    std::vector<uint8_t> flipped = bytes;
    flipped[at] ^= 0x10;
    const std::string error = parseError(flipped);
    ASSERT_NE(error, "") << "a flip at byte " << at << " went unnoticed";
    EXPECT_EQ(error.rfind("test.svdag: ", 0), 0u) << error;
  }
}

TEST(Svdag, ATinyFileOfAFullGridIsValidButNotDecodedBlindly) {
  // Depth 21, every node full, every child the same node: 2^63 voxels in
  // about a kilobyte. Valid and minimal; decoding it must be refused.
  Dag full;
  full.depth = 21;
  full.interior.assign(19, std::vector<uint32_t>{0xff, 0, 0, 0, 0, 0, 0, 0, 0});
  full.leaves = {~uint64_t{0}};
  const std::string path = scratch("full.svdag");
  writeSvdag(path, full.view(), kTransform, "{}");
  const SvdagFile file = SvdagFile::open(path);
  EXPECT_EQ(file.contents().voxelCount, uint64_t{1} << 63);
  EXPECT_EQ(findMinimalityFault(file.contents().dag), "");
  EXPECT_THROW(checkDecodableInMemory(file.contents().dag, path, 16), Error);
  std::filesystem::remove(path);
}

}  // namespace svodag
