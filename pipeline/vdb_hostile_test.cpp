// Hostile .vdb files for `svodag import --vdb` with a colour grid
// (docs/format.md, section 10; docs/robustness.md): each is written with
// OpenVDB's own API and must give a clear error naming the file and the grid,
// or the documented result, never a crash or a silently wrong import.
#include <gtest/gtest.h>
#include <openvdb/io/Stream.h>
#include <openvdb/openvdb.h>

#include <bit>
#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>

#include "core/error.h"
#include "core/morton.h"
#include "formats/colour_attribute.h"
#include "formats/compact_walk.h"
#include "formats/svdag.h"
#include "formats/vdb.h"
#include "pipeline/build.h"
#include "pipeline/octree_colours.h"
#include "tests/support/scratch_dir.h"

namespace svodag {

namespace {

constexpr uint64_t kMemory = uint64_t{256} << 20;
const std::vector<openvdb::Coord> kMaskVoxels = {{0, 0, 0}, {1, 0, 0}, {5, 6, 7}, {7, 7, 7}};

void writeFile(const std::string& path, const openvdb::GridPtrVec& grids) {
  openvdb::initialize();
  openvdb::io::File(path).write(grids);
}

template <class GridT>
typename GridT::Ptr gridOf(const std::string& name, const std::vector<openvdb::Coord>& voxels,
                           const typename GridT::ValueType& value) {
  auto grid = GridT::create();
  grid->setName(name);
  for (const openvdb::Coord& c : voxels) grid->tree().setValueOn(c, value);
  return grid;
}

openvdb::BoolGrid::Ptr mask(const std::vector<openvdb::Coord>& voxels = kMaskVoxels) {
  return gridOf<openvdb::BoolGrid>("svodag", voxels, true);
}
openvdb::Vec3SGrid::Ptr colour(const std::string& name = "colour",
                               const std::vector<openvdb::Coord>& voxels = kMaskVoxels,
                               openvdb::Vec3f value = {0.5f, 0.25f, 1.0f}) {
  return gridOf<openvdb::Vec3SGrid>(name, voxels, value);
}

// The import's error: Error(Input) whose message starts with the file's path
// and holds `part`.
void expectRefused(const std::string& path, const std::string& part,
                   const std::optional<std::string>& gridName = std::nullopt,
                   const std::optional<std::string>& colourGrid = kVdbColourGrid) {
  try {
    importVdb(path, gridName, kMemory, colourGrid);
    ADD_FAILURE() << path << ": imported, expected an error with \"" << part << "\"";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Input) << e.what();
    EXPECT_EQ(std::string(e.what()).rfind(path + ": ", 0), 0u) << e.what();
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
  }
}

uint16_t linear16(float v) { return uint16_t(std::lround(std::min(v, 1.0f) * 65535)); }

// The colour imported at index voxel `c` of a grid whose box starts at `min`.
std::array<uint16_t, 3> colourAt(const ImportedVolume& v, const openvdb::Coord& c,
                                 const openvdb::Coord& min = {0, 0, 0}) {
  const uint64_t key = mortonEncode(
      {uint32_t(c.x() - min.x()), uint32_t(c.y() - min.y()), uint32_t(c.z() - min.z())});
  uint64_t index = 0;
  for (const Brick& b : v.voxels.bricks)
    for (uint64_t m = b.mask; m; m &= m - 1) {
      if (b.key * 64 + uint64_t(std::countr_zero(m)) == key) return v.colours.at(index);
      ++index;
    }
  ADD_FAILURE() << "no voxel at " << c;
  return {};
}

}  // namespace

// OpenVDB keeps two grids of one name (the second reads as "colour[1]") and
// readGrid takes the first: which was meant is not known.
TEST(VdbHostile, TwoGridsOfTheNameAskedForAreRefused) {
  const testing::ScratchDir dir("svodag-vdb-hostile");
  const std::string path = dir.file("two.vdb");
  writeFile(path, {mask(), colour(), colour("colour", kMaskVoxels, {1, 0, 0})});
  expectRefused(path, "2 grids are named 'colour'");
  writeFile(path, {mask(), mask({{3, 3, 3}}), colour()});
  expectRefused(path, "2 grids are named 'svodag'", "svodag");
}

// "Colour", "colour " or "COLOUR" is meant as the colour grid, but is not it:
// taken as the mask (it sorts first) or left out, the import was silently
// wrong.
TEST(VdbHostile, AGridNamedLikeTheColourGridButNotExactlyIsRefused) {
  const testing::ScratchDir dir("svodag-vdb-hostile");
  const std::string path = dir.file("near.vdb");
  for (const std::string name : {"Colour", "colour ", " colour", "COLOUR", "colour\t"}) {
    writeFile(path, {mask(), colour(name)});
    expectRefused(path, "grid '" + name + "' is named like the colour grid 'colour'");
    // Named exactly, it is the colour grid.
    const ImportedVolume v = importVdb(path, std::nullopt, kMemory, name);
    EXPECT_EQ(v.gridName, "svodag") << name;
    EXPECT_EQ(v.colourGridName, name);
    ASSERT_EQ(v.colours.size(), kMaskVoxels.size());
  }
  // The mask named by --grid may be any name.
  writeFile(path, {gridOf<openvdb::BoolGrid>("Colour", kMaskVoxels, true), colour()});
  EXPECT_EQ(importVdb(path, "Colour", kMemory).colours.size(), kMaskVoxels.size());
}

// The default mask is never the colour grid, with --no-colour too: a colour
// grid's voxels outside the mask are not voxels.
TEST(VdbHostile, TheColourGridIsNeverTheDefaultMask) {
  const testing::ScratchDir dir("svodag-vdb-hostile");
  const std::string path = dir.file("only.vdb");
  writeFile(path, {colour()});
  expectRefused(path, "no grid other than the colour grid 'colour'");
  expectRefused(path, "no grid other than the colour grid 'colour'", std::nullopt, std::nullopt);
  EXPECT_EQ(importVdb(path, "colour", kMemory).voxels.voxelCount(), kMaskVoxels.size());

  std::vector<openvdb::Coord> more = kMaskVoxels;
  more.push_back({100, 100, 100});
  writeFile(path, {mask(), colour("colour", more)});
  const ImportedVolume plain = importVdb(path, std::nullopt, kMemory, std::nullopt);
  EXPECT_EQ(plain.gridName, "svodag");
  EXPECT_EQ(plain.voxels.voxelCount(), kMaskVoxels.size());
  EXPECT_TRUE(plain.colours.empty());
}

// A colour grid whose voxel size or translation differs from the mask's by
// more than float noise puts its voxels elsewhere. OpenVDB's own comparison
// has an absolute tolerance of 1e-8, which a small voxel's drift passes.
TEST(VdbHostile, AColourGridWhoseVoxelsLieElsewhereIsRefused) {
  const testing::ScratchDir dir("svodag-vdb-hostile");
  const std::string path = dir.file("drift.vdb");
  const std::vector<openvdb::Coord> far = {{0, 0, 0}, {1000, 1000, 1000}};
  const double voxel = 1.0 / 65536;
  auto placed = [&](double size, double shift) {
    auto m = mask(far);
    m->setTransform(openvdb::math::Transform::createLinearTransform(voxel));
    auto c = colour("colour", far);
    auto xform = openvdb::math::Transform::createLinearTransform(size);
    xform->postTranslate(openvdb::Vec3d(shift, 0, 0));
    c->setTransform(xform);
    writeFile(path, {m, c});
  };
  placed(voxel * (1 + 1e-4), 0);  // 0.1 voxel off at (1000, 1000, 1000)
  expectRefused(path, "grid 'colour': its voxels are not grid 'svodag''s");
  placed(voxel, voxel / 4);  // a quarter voxel off everywhere
  expectRefused(path, "grid 'colour': its voxels are not grid 'svodag''s");
  placed(voxel, voxel * 1e-7);  // rounding noise
  EXPECT_EQ(importVdb(path, std::nullopt, kMemory).colours.size(), far.size());

  // The same map as another type of OpenVDB map is the same voxels.
  auto m = mask();
  m->setTransform(openvdb::math::Transform::createLinearTransform(0.5));
  auto c = colour();
  openvdb::Mat4d scale = openvdb::Mat4d::identity();
  for (int a = 0; a < 3; ++a) scale(a, a) = 0.5;
  c->setTransform(openvdb::math::Transform::createLinearTransform(scale));
  writeFile(path, {m, c});
  EXPECT_EQ(importVdb(path, std::nullopt, kMemory).colours.size(), kMaskVoxels.size());
  // A colour grid whose map is not linear is refused.
  c->setTransform(openvdb::math::Transform::createFrustumTransform(
      openvdb::BBoxd(openvdb::Vec3d(0), openvdb::Vec3d(10)), 0.5, 1, 0.5));
  writeFile(path, {m, c});
  expectRefused(path, "grid 'colour': its voxels are not grid 'svodag''s");
}

// Active tiles are voxels in the mask and colours in the colour grid.
TEST(VdbHostile, TilesInEitherGridAreVoxels) {
  const testing::ScratchDir dir("svodag-vdb-hostile");
  const std::string path = dir.file("tiles.vdb");
  auto m = mask({{0, 0, 0}});
  m->tree().addTile(1, openvdb::Coord(8, 8, 8), true, true);  // 8^3 voxels at (8..15)^3
  auto c = colour("colour", {});
  c->tree().addTile(2, openvdb::Coord(0, 0, 0), openvdb::Vec3f(0.25f, 0.5f, 2.0f), true);
  writeFile(path, {m, c});
  const ImportedVolume v = importVdb(path, std::nullopt, kMemory);
  ASSERT_EQ(v.voxels.voxelCount(), 513u);
  ASSERT_EQ(v.colours.size(), 513u);
  for (const auto& rgb : v.colours)
    EXPECT_EQ(rgb, (std::array<uint16_t, 3>{linear16(0.25f), linear16(0.5f), 65535}));

  // A mask tile coloured voxel by voxel.
  auto perVoxel = colour("colour", {{0, 0, 0}});
  for (int i = 8; i < 16; ++i)
    for (int j = 8; j < 16; ++j)
      for (int k = 8; k < 16; ++k)
        perVoxel->tree().setValueOn({i, j, k}, openvdb::Vec3f(float(i) / 16, float(j) / 16, 0));
  writeFile(path, {m, perVoxel});
  const ImportedVolume w = importVdb(path, std::nullopt, kMemory);
  EXPECT_EQ(colourAt(w, {9, 14, 8}),
            (std::array<uint16_t, 3>{linear16(9.0f / 16), linear16(14.0f / 16), 0}));
  // A mask tile with a hole in its colours.
  perVoxel->tree().setValueOff({12, 13, 14});
  writeFile(path, {m, perVoxel});
  expectRefused(path, "grid 'colour': no colour at voxel (12, 13, 14) of grid 'svodag'");
}

// A box across the whole depth with two voxels costs two voxels; one past it
// is refused. The voxels' colours follow them through the shift to (0, 0, 0).
TEST(VdbHostile, AHugeSparseBoxCostsItsVoxelsNotItsBox) {
  const testing::ScratchDir dir("svodag-vdb-hostile");
  const std::string path = dir.file("huge.vdb");
  const int side = 1 << kMaxDepth;
  const openvdb::Coord low(-side / 2, -side / 2, -side / 2), high(side / 2 - 1, side / 2 - 1, 0);
  auto c = colour("colour", {low});
  c->tree().setValueOn(high, openvdb::Vec3f(1, 0, 0));
  writeFile(path, {mask({low, high}), c});
  const ImportedVolume v = importVdb(path, std::nullopt, kMemory);
  EXPECT_EQ(v.voxels.depth, kMaxDepth);
  EXPECT_EQ(v.voxels.voxelCount(), 2u);
  EXPECT_EQ(colourAt(v, high, low), (std::array<uint16_t, 3>{65535, 0, 0}));
  EXPECT_EQ(writeImportedVolume(v, path, dir.file("huge.svdag")), 2u);
  const SvdagFile file = SvdagFile::open(dir.file("huge.svdag"));
  EXPECT_EQ(*file.contents().colour->colourAt(
                kMaxDepth, {uint32_t(side - 1), uint32_t(side - 1), uint32_t(side / 2)}),
            (Srgb8{255, 0, 0}));

  writeFile(path, {mask({low, high.offsetBy(1, 0, 0)}), c});
  expectRefused(path, "grid 'svodag': active voxels span " + std::to_string(side + 1));
}

// A large grid beside the ones taken is skipped, not read: 16 Mi random
// floats (64 MB) beside a coloured mask of 4 voxels import under a limit of
// 16 MiB (the whole file was read, and the reader failed past the limit). A
// file without grid offsets (io::Stream's) is read in order, alike.
TEST(VdbHostile, AGridNotTakenIsSkippedNotRead) {
  const testing::ScratchDir dir("svodag-vdb-hostile");
  auto big = openvdb::FloatGrid::create(0.0f);
  big->setName("big");
  std::mt19937 random(7);
  auto access = big->getAccessor();
  for (int x = 0; x < 256; ++x)
    for (int y = 0; y < 256; ++y)
      for (int z = 0; z < 256; ++z) access.setValue({x, y, z}, float(random()));
  const std::string path = dir.file("big.vdb");
  writeFile(path, {big, mask(), colour()});
  const ImportedVolume v = importVdb(path, "svodag", uint64_t{16} << 20);
  EXPECT_EQ(v.voxels.voxelCount(), kMaskVoxels.size());
  EXPECT_EQ(colourAt(v, {5, 6, 7}),
            (std::array<uint16_t, 3>{linear16(0.5f), linear16(0.25f), linear16(1.0f)}));
  // Without offsets: every grid is read, the small ones give the same import.
  const std::string streamed = dir.file("streamed.vdb");
  {
    std::ofstream out(streamed, std::ios::binary);
    openvdb::io::Stream(out).write(openvdb::GridPtrVec{mask(), colour()});
  }
  const ImportedVolume w = importVdb(streamed, std::nullopt, kMemory);
  EXPECT_EQ(w.voxels.bricks, v.voxels.bricks);
  EXPECT_EQ(w.colours, v.colours);
}

// svodag's metadata in a file not svodag wrote: a depth too small for the
// box, of another type or out of range is not used; a world scale that is no
// positive number is refused.
TEST(VdbHostile, MetadataThatLiesIsCheckedBeforeItIsUsed) {
  const testing::ScratchDir dir("svodag-vdb-hostile");
  const std::string path = dir.file("meta.vdb");
  const std::vector<openvdb::Coord> voxels = {{-3, 5, 7}, {100, 5, 7}};
  auto c = colour("colour", {voxels[0]});
  c->tree().setValueOn(voxels[1], openvdb::Vec3f(0, 1, 0));
  for (int lie = 0; lie < 3; ++lie) {
    auto m = mask(voxels);
    if (lie == 0) m->insertMeta("svodag_depth", openvdb::Int32Metadata(3));
    if (lie == 1) m->insertMeta("svodag_depth", openvdb::Int32Metadata(99));
    if (lie == 2) m->insertMeta("svodag_depth", openvdb::StringMetadata("21"));
    writeFile(path, {m, c});
    const ImportedVolume v = importVdb(path, std::nullopt, kMemory);
    EXPECT_EQ(v.voxels.depth, 7) << lie;
    EXPECT_EQ(colourAt(v, voxels[1], voxels[0]), (std::array<uint16_t, 3>{0, 65535, 0})) << lie;
  }
  // A colour grid that says its values are not linear light.
  auto srgb = colour("colour", voxels);
  srgb->insertMeta("svodag_colour", openvdb::StringMetadata("srgb"));
  writeFile(path, {mask(voxels), srgb});
  expectRefused(path, "grid 'colour': svodag_colour is 'srgb': only linear light is read");
  for (const double scale : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN(),
                             std::numeric_limits<double>::infinity()}) {
    auto m = mask(voxels);
    m->insertMeta("svodag_world_scale", openvdb::DoubleMetadata(scale));
    writeFile(path, {m, c});
    expectRefused(path, "grid 'svodag': svodag_world_scale");
  }
}

TEST(VdbHostile, EmptyGridsAndOtherTypesAreRefusedByName) {
  const testing::ScratchDir dir("svodag-vdb-hostile");
  const std::string path = dir.file("empty.vdb");
  writeFile(path, {mask({}), colour()});
  expectRefused(path, "grid 'svodag': the grid has no active voxels");
  writeFile(path, {mask(), colour("colour", {})});
  expectRefused(path, "grid 'colour': no colour at voxel (0, 0, 0) of grid 'svodag'");
  writeFile(path, {mask(), gridOf<openvdb::Vec3IGrid>("colour", kMaskVoxels, {1, 1, 1})});
  expectRefused(path, "grid 'colour': type 'vec3i' is not a colour grid");
  writeFile(path, {mask(), gridOf<openvdb::BoolGrid>("colour", kMaskVoxels, true)});
  expectRefused(path, "grid 'colour': type 'bool' is not a colour grid");
  // A Vec3d colour above 1 and at the largest double is 1.
  writeFile(path,
            {mask(), gridOf<openvdb::Vec3DGrid>("colour", kMaskVoxels,
                                                {std::numeric_limits<double>::max(), 1e300, 0.5})});
  EXPECT_EQ(importVdb(path, std::nullopt, kMemory).colours[0],
            (std::array<uint16_t, 3>{65535, 65535, linear16(0.5f)}));
}

// Bit flips and truncations of a coloured file svodag wrote: the file's
// fault, named, never a crash or another kind of error.
TEST(VdbHostile, CorruptColouredFilesAreTheFilesFault) {
  const testing::ScratchDir dir("svodag-vdb-hostile");
  const std::string good = dir.file("good.vdb");
  std::mt19937_64 random(19);
  std::vector<openvdb::Coord> voxels;
  for (int i = 0; i < 300; ++i)
    voxels.push_back({int(random() % 40), int(random() % 40), int(random() % 40)});
  auto c = colour("colour", {});
  for (const openvdb::Coord& v : voxels)
    c->tree().setValueOn(v, openvdb::Vec3f(float(random() % 256) / 255, 0.5f, 0.25f));
  writeFile(good, {mask(voxels), c});
  std::ifstream in(good, std::ios::binary);
  const std::string original((std::istreambuf_iterator<char>(in)), {});
  const std::string mutant = dir.file("mutant.vdb");
  int refused = 0;
  for (int i = 0; i < 60; ++i) {
    std::string bytes = original;
    const bool cut = i % 4 == 3;
    if (cut)
      bytes.resize(random() % bytes.size());
    else
      for (int flips = 1 + int(random() % 3); flips > 0; --flips)
        bytes[random() % bytes.size()] ^= char(1 << (random() % 8));
    std::ofstream(mutant, std::ios::binary | std::ios::trunc) << bytes;
    try {
      writeImportedVolume(importVdb(mutant, std::nullopt, kMemory), mutant, dir.file("m.svdag"));
    } catch (const Error& e) {
      ++refused;
      EXPECT_TRUE(e.kind() == ErrorKind::Input || e.kind() == ErrorKind::Usage)
          << i << ": " << e.what();
      EXPECT_EQ(std::string(e.what()).rfind(mutant + ": ", 0), 0u) << i << ": " << e.what();
      // Said at the first read past the end: OpenVDB took such a read's
      // garbage as a size, and an 87 KB cut took 18 s and 9 GB to fail.
      if (cut) {
        EXPECT_NE(std::string(e.what()).find("it ends before its grids do"), std::string::npos)
            << i << ": " << e.what();
      }
    }
  }
  EXPECT_GT(refused, 15);
}

// export --vdb, then import --vdb, of every coloured mesh in data/colour: the
// same voxels and the same voxel colours.
TEST(VdbHostile, EveryColouredTestMeshRoundTrips) {
  const testing::ScratchDir dir("svodag-vdb-hostile");
  const std::string data = std::string(SVODAG_SOURCE_DIR) + "/data/colour/";
  for (const std::string mesh :
       {"avocado/Avocado_lite.obj", "avocado/Avocado_lite.ply", "avocado/Avocado_lite.gltf",
        "lee-perry-smith/LeePerrySmith.obj", "lee-perry-smith/LeePerrySmith.ply",
        "lee-perry-smith/LeePerrySmith_plain.glb"}) {
    BuildOptions o;
    o.inputs = {data + mesh};
    o.output = dir.file("built.svdag");
    o.depth = 6;
    o.threads = 2;
    o.textureReader = SVODAG_TEXTURE_READER;
    std::filesystem::remove(o.output);
    build(o);
    const SvdagFile built = SvdagFile::open(o.output);
    const SvdagContents& b = built.contents();
    ASSERT_TRUE(b.colour) << mesh;
    std::filesystem::remove(dir.file("built.vdb"));
    exportVdb(decodeDag(b.dag), b.transform, dir.file("built.vdb"), "svodag", VdbGridType::Bool,
              b.colour->levelColours(b.dag.depth));
    std::filesystem::remove(dir.file("back.svdag"));
    writeImportedVolume(importVdb(dir.file("built.vdb"), std::nullopt, kMemory),
                        dir.file("built.vdb"), dir.file("back.svdag"));
    const SvdagFile back = SvdagFile::open(dir.file("back.svdag"));
    EXPECT_EQ(back.contents().levelChecksums, b.levelChecksums) << mesh;
    EXPECT_EQ(back.contents().colour->levelColours(6), b.colour->levelColours(6)) << mesh;
  }
}

// The same for every valid coloured file of the reader's corpus (lossless,
// bounded, compact): the voxels and their 8-bit colours come back.
TEST(VdbHostile, EveryColouredCorpusFileRoundTrips) {
  const testing::ScratchDir dir("svodag-vdb-hostile");
  const std::string corpus = std::string(SVODAG_SOURCE_DIR) + "/tests/corpus/svdag/";
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(corpus)) {
    const std::string name = entry.path().filename().string();
    if (!name.starts_with("valid-colour-")) continue;
    ++files;
    const SvdagFile file = SvdagFile::open(entry.path().string());
    const SvdagContents& c = file.contents();
    ASSERT_TRUE(c.colour) << name;
    const VoxelSet voxels =
        c.compactLevels.empty() ? decodeDag(c.dag) : decodeCompactDag(c.dag.depth, c.compactLevels);
    const std::vector<Srgb8> colours = c.colour->levelColours(c.dag.depth);
    const std::string vdb = dir.file(name + ".vdb");
    exportVdb(voxels, c.transform, vdb, "svodag", VdbGridType::Bool, colours);
    const ImportedVolume back = importVdb(vdb, std::nullopt, kMemory);
    EXPECT_EQ(back.voxels, voxels) << name;
    ASSERT_EQ(back.colours.size(), colours.size()) << name;
    for (size_t i = 0; i < colours.size(); ++i)
      for (size_t k = 0; k < 3; ++k)
        ASSERT_EQ(linear16ToSrgb8(back.colours[i][k]), colours[i][k]) << name << " voxel " << i;
  }
  EXPECT_GE(files, 4);
}

}  // namespace svodag
