// Colour through OpenVDB (docs/format.md, section 10): export writes a
// coloured file's voxel colours as a Vec3 grid beside the mask, import reads
// one back, and a colour grid that breaks the rules is refused by name.
#include <gtest/gtest.h>
#include <openvdb/openvdb.h>

#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>

#include "core/error.h"
#include "core/morton.h"
#include "formats/colour_attribute.h"
#include "formats/svdag.h"
#include "formats/vdb.h"
#include "pipeline/build.h"
#include "pipeline/octree_colours.h"
#include "tests/support/scratch_dir.h"

namespace svodag {

namespace {

constexpr uint64_t kImportMemory = uint64_t{256} << 20;
const std::string kHead = std::string(SVODAG_SOURCE_DIR) + "/data/colour/lee-perry-smith/";

std::string readAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// The .svdag's voxels and their colours to `vdb`, then back to `svdag`.
void exportFile(const std::string& svdag, const std::string& vdb) {
  const SvdagFile file = SvdagFile::open(svdag);
  const SvdagContents& c = file.contents();
  ASSERT_TRUE(c.colour) << svdag;
  exportVdb(decodeDag(c.dag), c.transform, vdb, "svodag", VdbGridType::Bool,
            c.colour->levelColours(c.dag.depth));
}
void importFile(const std::string& vdb, const std::string& svdag, int maxError = 0) {
  writeImportedVolume(importVdb(vdb, std::nullopt, kImportMemory), vdb, svdag, maxError);
}

std::vector<std::vector<Srgb8>> levelsOf(const std::string& svdag) {
  const SvdagFile file = SvdagFile::open(svdag);
  std::vector<std::vector<Srgb8>> levels;
  for (int l = 0; l <= file.contents().dag.depth; ++l)
    levels.push_back(file.contents().colour->levelColours(l));
  return levels;
}

// A grid file of a mask (a BoolGrid named "svodag") of `voxels` at index
// coordinates, and beside it `colour` when given.
void writeGrids(const std::string& path, const std::vector<openvdb::Coord>& voxels,
                const openvdb::GridBase::Ptr& colour) {
  openvdb::initialize();
  auto mask = openvdb::BoolGrid::create(false);
  mask->setName("svodag");
  for (const openvdb::Coord& c : voxels) mask->tree().setValueOn(c, true);
  openvdb::GridPtrVec grids{mask};
  if (colour) grids.push_back(colour);
  openvdb::io::File(path).write(grids);
}

template <class GridT>
typename GridT::Ptr colourGrid(const std::vector<openvdb::Coord>& voxels,
                               const std::vector<typename GridT::ValueType>& values) {
  auto grid = GridT::create();
  grid->setName("colour");
  for (size_t i = 0; i < voxels.size(); ++i) grid->tree().setValueOn(voxels[i], values[i]);
  return grid;
}

// The head scan's PLY (vertex colours) built at `depth`: its path.
std::string buildHead(const testing::ScratchDir& dir, int depth) {
  BuildOptions o;
  o.inputs = {kHead + "LeePerrySmith.ply"};
  o.output = dir.file("head.svdag");
  o.depth = depth;
  o.threads = 2;
  build(o);
  return o.output;
}

const std::vector<openvdb::Coord> kVoxels = {{0, 0, 0}, {1, 0, 0}, {5, 6, 7}, {7, 7, 7}};

// The import's error, which must be Error(Input) naming the file and the grid.
std::string importError(const std::string& path) {
  try {
    importVdb(path, std::nullopt, kImportMemory);
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Input) << e.what();
    EXPECT_NE(std::string(e.what()).find(path + ": grid 'colour'"), std::string::npos) << e.what();
    return e.what();
  }
  ADD_FAILURE() << path << ": imported";
  return "";
}

}  // namespace

// The head scan at depth 8: export, import. The voxels' colours come back
// exactly; the levels above are the mean of the voxels' 8-bit colours, not
// of the build's 16-bit ones, so they may differ by a code, and a second
// trip gives the first's bytes.
TEST(VdbColour, TheHeadScanRoundTripsThroughAColourGrid) {
  const testing::ScratchDir dir("svodag-vdb-colour");
  const std::string head = buildHead(dir, 8);
  std::filesystem::create_directories(dir.file("one"));
  std::filesystem::create_directories(dir.file("two"));
  exportFile(head, dir.file("one/head.vdb"));
  importFile(dir.file("one/head.vdb"), dir.file("one/back.svdag"));

  const SvdagFile built = SvdagFile::open(head), back = SvdagFile::open(dir.file("one/back.svdag"));
  EXPECT_EQ(back.contents().levelChecksums, built.contents().levelChecksums);
  ASSERT_TRUE(back.contents().colour);
  const auto want = levelsOf(head), got = levelsOf(dir.file("one/back.svdag"));
  ASSERT_EQ(got.size(), 9u);
  EXPECT_GT(want[8].size(), 10000u);
  EXPECT_EQ(got[8], want[8]) << "the voxels' colours";
  int largest = 0;
  for (int l = 0; l < 8; ++l) {
    ASSERT_EQ(got[size_t(l)].size(), want[size_t(l)].size());
    for (size_t i = 0; i < got[size_t(l)].size(); ++i)
      for (int k = 0; k < 3; ++k)
        largest = std::max(largest, std::abs(int(got[size_t(l)][i][size_t(k)]) -
                                             int(want[size_t(l)][i][size_t(k)])));
  }
  EXPECT_LE(largest, 1) << "the levels above the voxels";

  exportFile(dir.file("one/back.svdag"), dir.file("two/head.vdb"));
  importFile(dir.file("two/head.vdb"), dir.file("two/back.svdag"));
  EXPECT_EQ(readAll(dir.file("two/back.svdag")), readAll(dir.file("one/back.svdag")));
}

TEST(VdbColour, TheColourErrorIsHonoured) {
  const testing::ScratchDir dir("svodag-vdb-colour");
  const std::string head = buildHead(dir, 7);
  exportFile(head, dir.file("head.vdb"));
  importFile(dir.file("head.vdb"), dir.file("lossless.svdag"));
  importFile(dir.file("head.vdb"), dir.file("lossy.svdag"), 8);
  const SvdagFile lossless = SvdagFile::open(dir.file("lossless.svdag")),
                  lossy = SvdagFile::open(dir.file("lossy.svdag"));
  EXPECT_EQ(lossy.contents().colour->maxError(), 8);
  const ColourError e = compareColours(*lossy.contents().colour, *lossless.contents().colour);
  EXPECT_LE(e.maxError, 8);
  EXPECT_GT(e.maxError, 0) << "the bound was not used";
  EXPECT_LT(lossy.contents().colour->bytes(), lossless.contents().colour->bytes());
  EXPECT_THROW(importFile(dir.file("head.vdb"), dir.file("bad.svdag"), 256), Error);
}

// Any linear value: rounded to 16 bits (the build's voxel precision), then
// to the nearest sRGB code; above 1 is 1. Extra colour voxels are left out.
TEST(VdbColour, AnyLinearColourIsQuantisedAsABuildsVoxel) {
  const testing::ScratchDir dir("svodag-vdb-colour");
  std::vector<openvdb::Coord> colourVoxels = kVoxels;
  colourVoxels.push_back({3, 3, 3});  // not in the mask
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> unit(0, 1);
  std::vector<openvdb::Vec3f> values;
  for (size_t i = 0; i < colourVoxels.size(); ++i)
    values.push_back({unit(rng), unit(rng), i == 2 ? 7.5f : unit(rng)});
  writeGrids(dir.file("c.vdb"), kVoxels, colourGrid<openvdb::Vec3SGrid>(colourVoxels, values));
  const ImportedVolume v = importVdb(dir.file("c.vdb"), std::nullopt, kImportMemory);
  ASSERT_EQ(v.colours.size(), kVoxels.size());
  EXPECT_EQ(v.colourGridName, "colour");
  writeImportedVolume(v, dir.file("c.vdb"), dir.file("c.svdag"));
  const SvdagFile file = SvdagFile::open(dir.file("c.svdag"));
  for (size_t i = 0; i < kVoxels.size(); ++i) {
    const openvdb::Coord& c = kVoxels[i];
    const auto got = file.contents().colour->colourAt(
        file.contents().dag.depth, {uint32_t(c.x()), uint32_t(c.y()), uint32_t(c.z())});
    ASSERT_TRUE(got);
    for (int k = 0; k < 3; ++k)
      EXPECT_EQ((*got)[size_t(k)],
                linear16ToSrgb8(uint16_t(std::lround(std::min(values[i][k], 1.0f) * 65535))))
          << "voxel " << i << " channel " << k;
  }
  EXPECT_EQ((*file.contents().colour->colourAt(3, {5, 6, 7}))[2], 255);
  // A Vec3DGrid is a colour grid too; --no-colour (nullopt) leaves it out.
  std::vector<openvdb::Vec3d> doubles(kVoxels.size(), openvdb::Vec3d(0.5, 0.25, 1));
  writeGrids(dir.file("d.vdb"), kVoxels, colourGrid<openvdb::Vec3DGrid>(kVoxels, doubles));
  EXPECT_EQ(importVdb(dir.file("d.vdb"), std::nullopt, kImportMemory).colours[0][1],
            uint16_t(std::lround(0.25 * 65535)));
  EXPECT_TRUE(
      importVdb(dir.file("d.vdb"), std::nullopt, kImportMemory, std::nullopt).colours.empty());
}

TEST(VdbColour, AColourGridThatBreaksTheRulesIsRefusedByName) {
  const testing::ScratchDir dir("svodag-vdb-colour");
  const std::string path = dir.file("bad.vdb");
  auto floats = openvdb::FloatGrid::create();
  floats->setName("colour");
  for (const openvdb::Coord& c : kVoxels) floats->tree().setValueOn(c, 0.5f);
  writeGrids(path, kVoxels, floats);
  EXPECT_NE(importError(path).find("not a colour grid"), std::string::npos);

  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  for (const float bad : {nan, inf, -inf, -0.01f}) {
    std::vector<openvdb::Vec3f> values(kVoxels.size(), openvdb::Vec3f(0.5f));
    values[2] = {0.5f, bad, 0.5f};
    writeGrids(path, kVoxels, colourGrid<openvdb::Vec3SGrid>(kVoxels, values));
    EXPECT_NE(importError(path).find("at voxel (5, 6, 7)"), std::string::npos) << bad;
  }

  // A mask voxel without a colour.
  std::vector<openvdb::Coord> fewer = kVoxels;
  fewer.pop_back();
  writeGrids(path, kVoxels,
             colourGrid<openvdb::Vec3SGrid>(fewer, std::vector<openvdb::Vec3f>(fewer.size())));
  EXPECT_NE(importError(path).find("no colour at voxel (7, 7, 7) of grid 'svodag'"),
            std::string::npos);

  // Another transform: its voxels are not the mask's.
  auto moved = colourGrid<openvdb::Vec3SGrid>(kVoxels, std::vector<openvdb::Vec3f>(kVoxels.size()));
  moved->setTransform(openvdb::math::Transform::createLinearTransform(2.0));
  writeGrids(path, kVoxels, moved);
  EXPECT_NE(importError(path).find("transform"), std::string::npos);
}

}  // namespace svodag
