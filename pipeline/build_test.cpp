#include "pipeline/build.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>

#include "core/error.h"
#include "formats/mesh/mesh.h"
#include "formats/svdag.h"
#include "pipeline/partition.h"

namespace svodag {

namespace {

std::string scratch(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("svodag-test-" + std::to_string(::getpid()) + "-" + name))
      .string();
}

std::vector<char> bytesOf(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

// A closed, bumpy sphere: enough triangles for the order to matter.
TriangleMesh sphere(int rings, int segments) {
  TriangleMesh mesh;
  for (int r = 0; r <= rings; ++r)
    for (int s = 0; s < segments; ++s) {
      const double theta = M_PI * r / rings, phi = 2 * M_PI * s / segments;
      const double radius = 1.0 + 0.1 * std::sin(5 * phi) * std::sin(3 * theta);
      mesh.vertices.push_back({radius * std::sin(theta) * std::cos(phi),
                               radius * std::sin(theta) * std::sin(phi), radius * std::cos(theta)});
    }
  for (int r = 0; r < rings; ++r)
    for (int s = 0; s < segments; ++s) {
      const uint32_t a = r * segments + s, b = r * segments + (s + 1) % segments;
      mesh.triangles.push_back({a, b, a + uint32_t(segments)});
      mesh.triangles.push_back({b, b + uint32_t(segments), a + uint32_t(segments)});
    }
  return mesh;
}

BuildOptions optionsFor(std::vector<std::string> inputs, const std::string& output, int depth) {
  BuildOptions o;
  o.inputs = std::move(inputs);
  o.output = output;
  o.depth = depth;
  return o;
}

}  // namespace

TEST(Build, TriangleOrderDoesNotChangeTheBytes) {
  TriangleMesh mesh = sphere(40, 64);
  const std::string inOrder = scratch("order-a.ply"), shuffled = scratch("order-b.ply");
  writeBinaryPly(mesh, inOrder);
  std::mt19937 rng(5);
  std::shuffle(mesh.triangles.begin(), mesh.triangles.end(), rng);
  for (auto& t : mesh.triangles) std::rotate(t.begin(), t.begin() + 1, t.end());
  writeBinaryPly(mesh, shuffled);
  // Same file name in the metadata: build both under one name.
  const std::string a = scratch("order-a.svdag"), b = scratch("order-b.svdag");
  const BuildReport ra = buildInMemory(optionsFor({inOrder}, a, 9));
  std::filesystem::rename(shuffled, inOrder);
  const BuildReport rb = buildInMemory(optionsFor({inOrder}, b, 9));
  EXPECT_GT(ra.voxels, 10000u);
  EXPECT_EQ(ra.voxels, rb.voxels);
  EXPECT_EQ(bytesOf(a), bytesOf(b));
  for (const auto& p : {inOrder, a, b}) std::filesystem::remove(p);
}

TEST(Build, ThreadCountAndModeAreHonoured) {
  const std::string in = scratch("threads.ply");
  writeBinaryPly(sphere(60, 90), in);
  std::vector<std::vector<char>> outputs;
  for (int threads : {1, 2, 3}) {
    const std::string out = scratch("threads-" + std::to_string(threads) + ".svdag");
    BuildOptions o = optionsFor({in}, out, 9);
    o.threads = threads;
    buildInMemory(o);
    outputs.push_back(bytesOf(out));
    std::filesystem::remove(out);
  }
  EXPECT_EQ(outputs[0], outputs[1]);
  EXPECT_EQ(outputs[0], outputs[2]);
  // Solid fill across thread shares: the crossings of one ray meet again.
  const std::string solidOut = scratch("solid.svdag");
  BuildOptions solid = optionsFor({in}, solidOut, 7);
  solid.fill = "solid";
  solid.threads = 2;
  const BuildReport twoThreads = buildInMemory(solid);
  std::filesystem::remove(solidOut);
  solid.threads = 1;
  const BuildReport oneThread = buildInMemory(solid);
  EXPECT_EQ(twoThreads.voxels, oneThread.voxels);
  EXPECT_GT(oneThread.voxels,
            500000u);  // the interior of a 128^3 grid's sphere; HardCases checks the volume
  BuildOptions bad = optionsFor({in}, solidOut, 7);
  bad.mode = "fastest";
  EXPECT_THROW(buildInMemory(bad), Error);
  std::filesystem::remove(in);
  std::filesystem::remove(solidOut);
}

TEST(Build, VoxelSizeChoosesTheDepth) {
  const std::string in = scratch("vs.ply"), out = scratch("vs.svdag");
  writeBinaryPly(sphere(10, 16), in);
  BuildOptions o = optionsFor({in}, out, 0);
  o.voxelSize = 2.2 / 100;  // extent about 2.2: needs 100 voxels -> 128 = depth 7
  const BuildReport r = buildInMemory(o);
  EXPECT_EQ(r.depth, 7);
  const SvdagFile file = SvdagFile::open(out);
  EXPECT_DOUBLE_EQ(file.contents().transform.voxelSize, o.voxelSize);
  std::filesystem::remove(in);
  std::filesystem::remove(out);
}

TEST(Build, BadInputLeavesNoOutput) {
  const std::string in = scratch("bad.off"), out = scratch("bad.svdag");
  std::ofstream(in) << "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n";
  EXPECT_THROW(buildInMemory(optionsFor({in}, out, 6)), Error);
  EXPECT_FALSE(std::filesystem::exists(out));
  std::filesystem::remove(in);
}

TEST(Build, PartitionBufferTakesWhatItUsesNotItsShare) {
  // A share far beyond any machine's memory: reserved up front it threw
  // bad_alloc; grown as the triangles come, a few triangles take little.
  const std::string bins = scratch("share.bins");
  TrianglePartitioner partitioner(TileGrid{6, 3}, WorldTransform{}, BinBy::Tile, bins,
                                  uint64_t{1} << 62);
  const std::vector<Triangle> triangles(5000, Triangle{{{1, 1, 1}, {9, 1, 1}, {1, 9, 1}}});
  partitioner.add(triangles);
  const PartitionSummary summary = partitioner.finish();
  EXPECT_EQ(summary.triangles, 5000u);
  const TriangleBins read(bins);
  uint64_t records = 0;
  for (uint64_t bin : read.bins()) records += read.triangles(bin);
  EXPECT_EQ(records, summary.records);
  EXPECT_GE(records, 5000u);
  std::filesystem::remove(bins);
}

TEST(Build, SolidFillBinsASliverOnlyToTheColumnsItsProjectionMeets) {
  // A sliver along the xy diagonal of an 8 x 8 grid of columns: its bounding
  // box meets all 64 columns, its projection the diagonal's and their
  // neighbours' (within the 2 voxels of margin): 22. A wide triangle
  // keeps every column of its box.
  const std::string bins = scratch("sliver.bins");
  TrianglePartitioner partitioner(TileGrid{9, 6}, WorldTransform{}, BinBy::Column, bins, 1u << 20);
  partitioner.add(std::vector<Triangle>{
      Triangle{{{0.5, 0.5, 3}, {511.5, 511.5, 500}, {511.5, 511.5 + 1e-9, 501}}}});
  EXPECT_EQ(partitioner.finish().bins, 22u);
  TrianglePartitioner wide(TileGrid{9, 6}, WorldTransform{}, BinBy::Column, bins, 1u << 20);
  wide.add(
      std::vector<Triangle>{Triangle{{{0.5, 0.5, 3}, {511.5, 0.5, 500}, {0.5, 511.5, 501}}},
                            Triangle{{{511.5, 511.5, 3}, {511.5, 0.5, 500}, {0.5, 511.5, 501}}}});
  EXPECT_EQ(wide.finish().bins, 64u);
  std::filesystem::remove(bins);
}

TEST(Build, MemoryBudgetHasAFloorAndACeiling) {
  EXPECT_EQ(parseMemoryBudget("64M", "--memory"), kMinimumMemoryBudget);
  try {
    parseMemoryBudget("1", "--memory");
    ADD_FAILURE() << "--memory 1 was accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Usage);
    EXPECT_EQ(std::string(e.what()), "--memory 1: below the 64 MiB a build needs at least");
  }
  EXPECT_THROW(parseMemoryBudget("63M", "--memory"), Error);
  const uint64_t machine = machineMemory().bytes;
  EXPECT_EQ(parseMemoryBudget(std::to_string(machine), "--memory"), machine);
  try {
    parseMemoryBudget(std::to_string(machine + 1), "--memory");
    ADD_FAILURE() << "more than the machine's memory was accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Usage);
    EXPECT_NE(std::string(e.what()).find(": more than " + machineMemory().source),
              std::string::npos)
        << e.what();
  }
}

}  // namespace svodag
