// The tiled build against the in-memory build: the same bytes whatever the
// tiling, threads, memory budget, mode and fill; and the resume rules.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>

#include "core/error.h"
#include "formats/mesh/mesh.h"
#include "formats/svdag.h"
#include "pipeline/build.h"
#include "pipeline/workdir.h"
#include "tests/support/meshes.h"

namespace svodag {

namespace {

namespace fs = std::filesystem;

std::string scratch(const std::string& name) {
  return (fs::temp_directory_path() / ("svodag-tiled-" + std::to_string(::getpid()) + "-" + name))
      .string();
}

std::vector<char> bytesOf(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

BuildOptions optionsFor(const std::string& input, const std::string& output, int depth) {
  BuildOptions o;
  o.inputs = {input};
  o.output = output;
  o.depth = depth;
  o.threads = 2;
  return o;
}

// A grid of 64 voxels of size 1 from the origin (the two far corners fix the
// bounds), with faces exactly on tile planes (multiples of 8 and 16), a
// vertex on the corner where eight tiles meet, edges along tile edges, and
// a closed box that straddles the middle of the grid for solid fill.
TriangleMesh tileBoundaryMesh() {
  TriangleMesh m =
      testing::box({8, 16, 8}, {48, 40, 56});  // faces on the planes x = 8, 48, y = 16, 40, ...
  auto add = [&](std::array<double, 3> a, std::array<double, 3> b, std::array<double, 3> c) {
    const uint32_t n = uint32_t(m.vertices.size());
    m.vertices.push_back(a), m.vertices.push_back(b), m.vertices.push_back(c);
    m.triangles.push_back({n, n + 1, n + 2});
  };
  add({0, 0, 0}, {0, 0, 0}, {0, 0, 0});  // the grid's corners: a point...
  add({64, 64, 64}, {64, 64, 64}, {64, 64, 64});
  add({32, 32, 32}, {60, 33.5, 32}, {32, 61, 2.25});             // from the corner of eight tiles
  add({16, 16, 0}, {16, 16, 64}, {16, 16.0, 30});                // along a tile edge (zero area)
  add({0, 32, 5}, {64, 32, 5}, {30, 32, 60});                    // in the tile plane y = 32
  add({3.3, 60.1, 7.7}, {61.2, 2.9, 55.5}, {31.9, 31.9, 33.1});  // across many tiles
  return m;
}

}  // namespace

class TiledBuild : public ::testing::Test {
 protected:
  void SetUp() override {
    bunny_ = std::string(SVODAG_SOURCE_DIR) + "/data/bunny.ply";
    boundary_ = scratch("boundary.ply");
    writeBinaryPly(tileBoundaryMesh(), boundary_);
  }
  void TearDown() override {
    std::error_code error;
    for (const auto& entry : fs::directory_iterator(fs::temp_directory_path(), error))
      if (entry.path().filename().string().rfind("svodag-tiled-" + std::to_string(::getpid()), 0) ==
          0)
        fs::remove_all(entry.path(), error);
  }

  // Builds in memory and tiled at every tile depth from the whole grid down
  // to 1/512 of it, on 1 and 2 threads; every file must be the same bytes.
  void expectSameBytesEveryTiling(BuildOptions o, const std::string& name) {
    const std::string reference = scratch(name + "-memory.svdag");
    o.output = reference;
    const BuildReport memory = buildInMemory(o);
    const auto expected = bytesOf(reference);
    ASSERT_FALSE(expected.empty());
    for (int tileDepth = o.depth; tileDepth >= std::max(3, o.depth - 3); --tileDepth)
      for (int threads : {1, 2}) {
        BuildOptions t = o;
        t.tileDepth = tileDepth;
        t.threads = threads;
        t.output = scratch(name + "-tiled-" + std::to_string(tileDepth) + "-" +
                           std::to_string(threads) + ".svdag");
        const BuildReport r = build(t);
        EXPECT_EQ(r.tileDepth, tileDepth);
        EXPECT_EQ(r.voxels, memory.voxels);
        EXPECT_EQ(r.svoNodes, memory.svoNodes) << "the octree's nodes, above the tiles included";
        EXPECT_EQ(r.dagNodes, memory.dagNodes);
        EXPECT_EQ(bytesOf(t.output), expected)
            << name << ": tile depth " << tileDepth << ", " << threads << " threads";
        const SvdagFile file = SvdagFile::open(t.output);  // full validation
        EXPECT_EQ(findMinimalityFault(file.contents().dag), "");
        EXPECT_FALSE(fs::exists(t.output + ".work"))
            << "the default work directory is removed when done";
      }
  }

  std::string bunny_, boundary_;
};

TEST_F(TiledBuild, BunnyEveryModeEqualsTheInMemoryBuild) {
  for (const char* mode : {"conservative", "thin", "sample"}) {
    BuildOptions o = optionsFor(bunny_, "", 8);
    o.mode = mode;
    expectSameBytesEveryTiling(o, std::string("bunny-") + mode);
  }
}

TEST_F(TiledBuild, TrianglesOnTileFacesEdgesAndCorners) {
  for (const char* mode : {"conservative", "thin", "sample", "exact"}) {
    BuildOptions o = optionsFor(boundary_, "", 6);
    o.mode = mode;
    expectSameBytesEveryTiling(o, std::string("boundary-") + mode);
  }
}

TEST_F(TiledBuild, SolidFillAcrossTiles) {
  BuildOptions o = optionsFor(boundary_, "", 6);
  o.fill = "solid";
  expectSameBytesEveryTiling(o, "boundary-solid");
  BuildOptions b = optionsFor(bunny_, "", 7);
  b.fill = "solid";
  expectSameBytesEveryTiling(b, "bunny-solid");
}

TEST_F(TiledBuild, SolidBoxAcrossTilesHasExactlyItsVoxels) {
  const std::string box = scratch("box.ply");
  TriangleMesh m = testing::box({8, 16, 8}, {48, 40, 56});
  m.vertices.push_back({0, 0, 0}), m.vertices.push_back({64, 64, 64});
  m.triangles.push_back({8, 8, 8}), m.triangles.push_back({9, 9, 9});  // points that fix the grid
  writeBinaryPly(m, box);
  BuildOptions o = optionsFor(box, scratch("box.svdag"), 6);
  o.fill = "solid";
  o.tileDepth = 3;  // 512 tiles
  const BuildReport r = build(o);
  EXPECT_EQ(r.voxels, uint64_t(40 * 24 * 48));
}

TEST_F(TiledBuild, SmallMemoryBudgetGivesTheSameBytes) {
  BuildOptions o = optionsFor(bunny_, scratch("budget-a.svdag"), 9);
  build(o);
  BuildOptions small = o;
  small.output = scratch("budget-b.svdag");
  small.memoryBudget = uint64_t{64} << 20;  // small partition buffers: many runs per bin
  const BuildReport r = build(small);
  EXPECT_EQ(r.memoryBudget, uint64_t{64} << 20);
  EXPECT_EQ(bytesOf(small.output), bytesOf(o.output));
}

TEST_F(TiledBuild, ResumeKeepsGoodTilesAndRebuildsCorruptOnes) {
  BuildOptions o = optionsFor(bunny_, scratch("resume.svdag"), 9);
  o.workDir = scratch("resume-work");
  o.keepWork = true;
  o.tileDepth = 6;
  const BuildReport first = build(o);
  const auto expected = bytesOf(o.output);
  EXPECT_EQ(first.tilesReused, 0u);
  ASSERT_GT(first.tiles, 8u);

  // Corrupt one tile, delete another, remove the output: the rerun keeps the
  // rest and gives the same bytes.
  std::vector<fs::path> tiles;
  for (const auto& e : fs::directory_iterator(o.workDir + "/tiles")) tiles.push_back(e.path());
  std::sort(tiles.begin(), tiles.end());
  ASSERT_GE(tiles.size(), 2u);
  {
    std::fstream f(tiles[0], std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(100);
    f.put('\x5a');
  }
  fs::remove(tiles[1]);
  fs::remove(o.output);
  // The bins are kept with --keep-work; one flipped triangle byte must send
  // the rerun back to partitioning, not into a tile.
  {
    std::fstream f(o.workDir + "/bins/triangles.bin",
                   std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(1000);
    f.put('\x5a');
  }
  const BuildReport second = build(o);
  EXPECT_EQ(bytesOf(o.output), expected);
  EXPECT_EQ(second.tilesBuilt, 2u) << "all but the two damaged tiles are kept";
  EXPECT_EQ(second.tilesReused + 2, first.tiles)
      << "reused counts the tiles that hold voxels, as tiles does";
  EXPECT_EQ(second.tiles, first.tiles);
}

TEST_F(TiledBuild, ChangedParametersOrInputsAreRefusedUnlessForced) {
  BuildOptions o = optionsFor(bunny_, scratch("refuse.svdag"), 8);
  o.workDir = scratch("refuse-work");
  o.keepWork = true;
  build(o);
  BuildOptions deeper = o;
  deeper.depth = 9;
  try {
    build(deeper);
    FAIL() << "a different depth in the same work directory must be refused";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Usage);
    EXPECT_NE(std::string(e.what()).find("parameters.depth: 8 before, 9 now"), std::string::npos)
        << e.what();
  }
  // A changed input is named too.
  const std::string copy = scratch("refuse-input.ply");
  fs::copy_file(bunny_, copy);
  BuildOptions withCopy = o;
  withCopy.inputs = {copy};
  EXPECT_THROW(build(withCopy), Error);
  deeper.force = true;
  const BuildReport r = build(deeper);
  EXPECT_EQ(r.depth, 9);
}

TEST_F(TiledBuild, JournalIgnoresATornLastLine) {
  const std::string path = scratch("journal");
  {
    Journal j(path);
    j.append({"scan", "1", "2"});
    j.append({"tile", "00000000000000a1", "5"});
  }
  {
    std::ofstream f(path, std::ios::app | std::ios::binary);
    f << "tile 00000000000000a2 7 12";  // a crash mid-line: no newline, no checksum
  }
  Journal j(path);
  ASSERT_EQ(j.entries().size(), 2u);
  EXPECT_EQ(j.entries()[1][1], "00000000000000a1");
  j.append({"done"});
  EXPECT_EQ(Journal(path).entries().size(), 3u);
  // A flipped byte in a whole line drops that line alone: the finished
  // work the lines after it name is kept, and appends follow them.
  const std::vector<char> bytes = bytesOf(path);  // no NUL at the end: not a C string
  std::string text(bytes.begin(), bytes.end());
  text[2] = 'X';
  std::ofstream(path, std::ios::binary | std::ios::trunc) << text;
  Journal damaged(path);
  ASSERT_EQ(damaged.entries().size(), 2u);
  EXPECT_EQ(damaged.entries()[0][1], "00000000000000a1");
  EXPECT_EQ(damaged.entries()[1][0], "done");
  damaged.append({"tile", "00000000000000a3", "9"});
  EXPECT_EQ(Journal(path).entries().size(), 3u);
}

TEST_F(TiledBuild, ASecondBuildInTheSameWorkDirectoryIsRefused) {
  const std::string dir = scratch("locked-work");
  WorkDir first(dir);
  try {
    WorkDir second(dir);
    FAIL() << "the work directory is locked";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("another build is using this work directory"),
              std::string::npos);
  }
}

TEST(BuildSizes, ParseByteSizeAndTileDepth) {
  EXPECT_EQ(parseByteSize("512M", "--memory"), uint64_t{512} << 20);
  EXPECT_EQ(parseByteSize("2G", "--memory"), uint64_t{2} << 30);
  EXPECT_EQ(parseByteSize("1.5K", "--memory"), 1536u);
  EXPECT_EQ(parseByteSize("4096", "--memory"), 4096u);
  EXPECT_THROW(parseByteSize("lots", "--memory"), Error);
  EXPECT_THROW(parseByteSize("-1G", "--memory"), Error);
  EXPECT_THROW(parseByteSize("5Q", "--memory"), Error);
  EXPECT_EQ(chooseTileDepth(12, uint64_t{12} << 30, 2), 9);  // at least 512 tiles' worth of grid
  EXPECT_LE(chooseTileDepth(16, uint64_t{512} << 20, 2), 11);
  EXPECT_GE(chooseTileDepth(21, uint64_t{64} << 20, 2), 15);  // never more than 8^6 tiles
  // Solid tiles can be full: smaller ones, and fewer at once when forced large.
  EXPECT_EQ(chooseTileDepth(14, uint64_t{512} << 20, 2, false), 10);
  EXPECT_EQ(chooseTileDepth(14, uint64_t{512} << 20, 2, true),
            9);  // 2^21 full bricks: 128 MiB, the share
  EXPECT_EQ(chooseTileDepth(16, uint64_t{512} << 20, 2, true), 9);  // 8^7 tiles at most
  EXPECT_EQ(tileThreads(10, uint64_t{512} << 20, 2, false), 2);
  EXPECT_EQ(tileThreads(12, uint64_t{512} << 20, 2, false), 1);  // 800 MB worst case: one at a time
}

}  // namespace svodag
