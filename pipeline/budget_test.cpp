// The memory plan: one --memory split into named shares, and every stage
// that has a share takes it (the merge's included), with the same bytes.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>

#include "pipeline/budget.h"
#include "pipeline/build.h"

namespace svodag {
namespace {

namespace fs = std::filesystem;

std::string scratch(const std::string& name) {
  return (fs::temp_directory_path() / ("svodag-budget-" + std::to_string(::getpid()) + "-" + name))
      .string();
}

std::vector<char> bytesOf(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

TEST(MemoryPlan, SharesOfOneBudget) {
  const MemoryPlan plan = MemoryPlan::of(uint64_t{64} << 20);
  EXPECT_EQ(plan.total, uint64_t{64} << 20);
  EXPECT_EQ(plan.vertexStore, uint64_t{16} << 20);
  EXPECT_EQ(plan.partitionBuffer, uint64_t{16} << 20);
  EXPECT_EQ(plan.tiles, uint64_t{32} << 20);
  EXPECT_EQ(plan.mergeBuffers, uint64_t{16} << 20);
  // What is held at once fits: the scan and partition's two shares, then
  // the tiles, then the merge.
  EXPECT_LE(plan.vertexStore + plan.partitionBuffer, plan.total);
  EXPECT_LE(plan.tiles, plan.total);
  EXPECT_EQ(plan.perTile(4), uint64_t{8} << 20);
  EXPECT_EQ(plan.perTile(0), plan.tiles);
}

// A coloured build's textures take a share beside the tiles, out of the
// tiles' half, and its tiles are no larger than a build's without colour.
TEST(MemoryPlan, ColourSharesTheTilesHalfWithTheTextures) {
  const uint64_t budget = uint64_t{256} << 20;
  const MemoryPlan plain = MemoryPlan::of(budget), coloured = MemoryPlan::of(budget, true);
  EXPECT_EQ(plain.textures, 0u);
  EXPECT_EQ(coloured.textures, uint64_t{64} << 20);
  EXPECT_EQ(coloured.tiles + coloured.textures, plain.tiles);
  EXPECT_EQ(coloured.vertexStore, plain.vertexStore);
  EXPECT_EQ(coloured.mergeBuffers, plain.mergeBuffers);
  for (int depth : {10, 14, 18}) {
    const int withColour = chooseTileDepth(depth, budget, 2, false, true);
    EXPECT_LE(withColour, chooseTileDepth(depth, budget, 2));
    EXPECT_LE(tileThreads(withColour, budget, 2, false, true), tileThreads(withColour, budget, 2));
  }
  // Deep enough for the budget to bind: colour's tiles are smaller.
  EXPECT_LT(chooseTileDepth(14, budget, 2, false, true), chooseTileDepth(14, budget, 2));
}

// svodag merge --memory reaches the merge's buffers, not only its threads;
// the output does not depend on them.
TEST(MemoryPlan, TheMergeOfAPlanTakesItsShare) {
  const std::string bunny = std::string(SVODAG_SOURCE_DIR) + "/data/bunny.ply";
  BuildOptions plan;
  plan.inputs = {bunny};
  plan.depth = 9;
  plan.tileDepth = 6;
  plan.threads = 2;
  plan.planOnly = true;
  plan.workDir = scratch("work");
  build(plan);
  ShardOptions shard{.workDir = plan.workDir, .threads = 2};
  buildShard(shard);
  std::vector<uint64_t> buffers;
  std::vector<std::vector<char>> files;
  for (uint64_t memory : {uint64_t{64} << 20, uint64_t{1} << 30}) {
    MergePlanOptions merge{.workDir = plan.workDir,
                           .output = scratch(std::to_string(memory) + ".svdag"),
                           .threads = 2,
                           .memoryBudget = memory,
                           .keepWork = true};
    const BuildReport r = mergePlanned(merge);
    buffers.push_back(r.mergeBufferBytes);
    files.push_back(bytesOf(merge.output));
    fs::remove(merge.output);
  }
  fs::remove_all(plan.workDir);
  EXPECT_GT(buffers[0], 0u);
  EXPECT_LT(buffers[0], buffers[1]);  // a larger --memory, larger buffers
  EXPECT_EQ(files[0], files[1]);
}

}  // namespace
}  // namespace svodag
