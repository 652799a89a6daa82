// `svodag render` of a file with colour: each hit takes its cell's colour
// from the file's colour attribute (Tracer::colourAt through setColours).
#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <filesystem>

#include "core/dag.h"
#include "core/morton.h"
#include "core/voxel_set.h"
#include "formats/compact.h"
#include "formats/svdag.h"
#include "pipeline/build.h"
#include "render/compact_trace.h"
#include "render/render.h"

namespace svodag {
namespace {

std::string scratch(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("svodag-colour-render-" + std::to_string(::getpid()) + "-" + name))
      .string();
}

// The bunny at depth 7, its cells red where x is in the lower half of the
// grid and blue in the upper, at every level (the root red); with
// `byCoordinates`, each cell's colour its coordinates (x red, y green, z
// blue), which every cube transform changes. Written with compact levels
// under `group` (0: plain).
std::string colouredBunny(bool byCoordinates = false, int group = 0) {
  BuildOptions o;
  o.inputs = {std::string(SVODAG_SOURCE_DIR) + "/data/bunny.ply"};
  o.output = scratch("plain.svdag");
  o.depth = 7;
  o.threads = 2;
  buildInMemory(o);
  const SvdagFile plain = SvdagFile::open(o.output);
  const DagView dag = plain.contents().dag;
  const std::vector<uint64_t> keys = voxelKeys(decodeDag(dag));
  std::vector<std::vector<uint8_t>> levels(size_t(dag.depth + 1));
  for (int k = 0; k <= dag.depth; ++k) {
    const int shift = 3 * (dag.depth - k);
    uint64_t last = ~uint64_t{0};
    for (uint64_t key : keys) {
      const uint64_t cell = key >> shift;
      if (cell == last) continue;
      last = cell;
      const VoxelCoord v = mortonDecode(cell);
      const bool low = k == 0 || v.x < (1u << (k - 1));
      uint8_t rgb[3] = {uint8_t(low ? 255 : 0), 0, uint8_t(low ? 0 : 255)};
      if (byCoordinates)
        for (int a = 0; a < 3; ++a)
          rgb[a] = uint8_t(k == 0 ? 128 : (std::array{v.x, v.y, v.z}[size_t(a)] * 255u >> k));
      levels[size_t(k)].insert(levels[size_t(k)].end(), rgb, rgb + 3);
    }
  }
  WriteOptions write;
  for (const auto& level : levels)
    write.colourLevels.push_back({.bytes = level, .file = "", .cells = level.size() / 3});
  const std::string path = scratch("coloured-" + std::to_string(group) + ".svdag");
  if (group)
    writeCompactSvdag(path, dag, SymmetryGroup(group), plain.contents().transform, "{}", write);
  else
    writeSvdag(path, dag, plain.contents().transform, "{}", write);
  std::filesystem::remove(o.output);
  return path;
}

TEST(ColourRender, HitsTakeTheColourOfTheirCellFromTheFile) {
  const std::string path = colouredBunny();
  const SvdagFile file = SvdagFile::open(path);
  ASSERT_TRUE(file.contents().colour);
  for (const bool colours : {true, false}) {
    Scene scene;
    scene.width = 64, scene.height = 64;
    scene.threads = 2;
    scene.effects.colours = colours;
    const Image image = render(*makeFileTracer(file.contents()), file.contents().transform, scene);
    int red = 0, blue = 0, grey = 0;
    for (size_t p = 0; p < image.alpha.size(); ++p) {
      if (image.alpha[p] < 1) continue;  // the background shows through an edge
      const float r = image.rgb[3 * p], g = image.rgb[3 * p + 1], b = image.rgb[3 * p + 2];
      if (g == 0 && b == 0 && r > 0)
        ++red;
      else if (g == 0 && r == 0 && b > 0)
        ++blue;
      else if (g > 0)
        ++grey;
    }
    if (colours) {
      EXPECT_GT(red, 50);
      EXPECT_GT(blue, 50);
      EXPECT_EQ(grey, 0);
    } else {
      EXPECT_EQ(red + blue, 0);
      EXPECT_GT(grey, 100);
    }
  }
  std::filesystem::remove(path);
}

// A compact coloured file, traced in place and expanded, gives the plain
// coloured file's pixels: every hit's colour found through the transforms.
TEST(ColourRender, ACompactFileRendersThePlainFilesColours) {
  const std::string plainPath = colouredBunny(true);
  const SvdagFile plain = SvdagFile::open(plainPath);
  Scene scene;
  scene.width = 64, scene.height = 64;
  scene.threads = 2;
  const Image want = render(*makeFileTracer(plain.contents()), plain.contents().transform, scene);
  int coloured = 0;
  for (size_t p = 0; p < want.alpha.size(); ++p)
    coloured += want.alpha[p] == 1 && want.rgb[3 * p] != want.rgb[3 * p + 1];
  EXPECT_GT(coloured, 200);
  for (const int group : {8, 48}) {
    const std::string path = colouredBunny(true, group);
    const SvdagFile file = SvdagFile::open(path);
    ASSERT_TRUE(file.contents().colour);
    for (const DagLayout layout : {DagLayout::InPlace, DagLayout::Tracing}) {
      const Image got =
          render(*makeFileTracer(file.contents(), layout), file.contents().transform, scene);
      EXPECT_EQ(got.rgb, want.rgb) << "group " << group;
      EXPECT_EQ(got.depth, want.depth);
    }
    std::filesystem::remove(path);
  }
  std::filesystem::remove(plainPath);
}

}  // namespace
}  // namespace svodag
