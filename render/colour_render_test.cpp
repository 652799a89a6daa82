// `svodag render` of a file with colour: each hit takes its cell's colour
// from the file's colour attribute (Tracer::colourAt through setColours).
#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <bit>
#include <cmath>
#include <filesystem>

#include "core/dag.h"
#include "core/morton.h"
#include "core/voxel_set.h"
#include "formats/colour_attribute.h"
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

// Each hit's rank from its walk's path (traceManyRanked) is the rank the
// colour attribute finds from the root, for the plain and compact levels,
// one ray at a time or four interleaved, exact rays and cones (hits at
// coarser levels), rays in raster order (consecutive hits share their
// paths' upper part) and scattered.
TEST(ColourRender, RanksFromTheWalksPathAreThoseFromTheRoot) {
  for (const int group : {0, 8, 48}) {
    const std::string path = colouredBunny(true, group);
    const SvdagFile file = SvdagFile::open(path, false);
    const SvdagContents& c = file.contents();
    ASSERT_TRUE(c.colour);
    const int depth = c.dag.depth;
    const double size = double(1 << depth);
    for (const int ways : {1, 4}) {
      std::unique_ptr<Tracer> tracer = group ? makeCompactTracer(depth, c.compactLevels, ways)
                                             : makeDagTracer(c.dag, DagLayout::InPlace, ways);
      tracer->setColours(c.colour);
      uint64_t ranked = 0, levelsSeen = 0;
      // Directions reach the grid's middle at t = 1: cones stop at cubes
      // 2, 4 and 16 voxels wide there (a voxel's level, the bricks', above).
      for (const double cone : {0.0, 2.5, 5.0, 20.0})
        for (int view = 0; view < 6; ++view) {
          const std::array<double, 3> eye = {size * (0.5 + 1.3 * std::cos(view)),
                                             size * (0.3 + 0.2 * view),
                                             size * (0.5 + 1.3 * std::sin(view))};
          std::vector<std::array<double, 3>> directions;
          for (int y = 0; y < 32; ++y)
            for (int x = 0; x < 32; ++x) {
              // Raster order in the first views, a scattered order in the others.
              const int k = view < 3 ? y * 32 + x : (y * 32 + x) * 389 % 1024;
              const std::array<double, 3> at = {size * (0.2 + 0.6 * (k % 32) / 31.0),
                                                size * (0.2 + 0.6 * (k / 32) / 31.0), size * 0.5};
              directions.push_back({at[0] - eye[0], at[1] - eye[1], at[2] - eye[2]});
            }
          std::vector<RayHit> hits(directions.size());
          tracer->traceManyRanked(RayBatch(std::span(&eye, 1), directions), kNoLimit, cone, 0,
                                  hits);
          for (const RayHit& h : hits) {
            if (!h.hit) continue;
            const int up = std::countr_zero(uint64_t(h.cubeSize));
            const VoxelCoord cell{uint32_t(h.voxel[0] >> up), uint32_t(h.voxel[1] >> up),
                                  uint32_t(h.voxel[2] >> up)};
            ASSERT_NE(h.rank, RayHit::kNoRank) << "group " << group;
            ASSERT_EQ(h.rank, *c.colour->rank(depth - up, cell))
                << "group " << group << " ways " << ways << " cone " << cone << " level "
                << depth - up;
            ++ranked;
            levelsSeen |= uint64_t{1} << (depth - up);
          }
        }
      EXPECT_GT(ranked, 5000u);
      EXPECT_GE(std::popcount(levelsSeen), 4) << "cones stop at coarser levels";
    }
    std::filesystem::remove(path);
  }
}

}  // namespace
}  // namespace svodag
