// The compact stage of the tiled build (pipeline/compact_stage.h): a build
// with compact levels must be the bytes of the plain build converted
// (writeCompactSvdag, what `svodag convert --encoding compact` runs), for
// every tiling, thread count, memory budget, fill and group.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <numeric>

#include "core/error.h"
#include "core/symmetry.h"
#include "formats/compact.h"
#include "formats/mesh/mesh.h"
#include "formats/svdag.h"
#include "pipeline/build.h"
#include "pipeline/compact_stage.h"
#include "tests/support/meshes.h"

namespace svodag {

namespace {

namespace fs = std::filesystem;

std::string scratch(const std::string& name) {
  return (fs::temp_directory_path() / ("svodag-compact-" + std::to_string(::getpid()) + "-" + name))
      .string();
}

std::vector<char> bytesOf(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

// A plain DAG's levels as the merge hands them to the stage, root first.
std::vector<LevelSource> plainLevelsOf(const DagView& dag) {
  std::vector<LevelSource> plain;
  for (const auto& level : dag.interior)
    plain.push_back({{reinterpret_cast<const uint8_t*>(level.data()), level.size_bytes()},
                     {},
                     interiorNodeCount(level)});
  plain.push_back({{reinterpret_cast<const uint8_t*>(dag.leaves.data()), dag.leaves.size_bytes()},
                   {},
                   dag.leaves.size()});
  return plain;
}

// Bit k set when some interior level has layout k (docs/format.md, section 14).
template <class Levels>
int layoutsOf(const Levels& levels) {
  int seen = 0;
  for (size_t l = 0; l + 1 < levels.size(); ++l) seen |= 1 << levels[l][compact::kLayoutByte];
  return seen;
}
constexpr int kBothLayouts =
    1 << compact::kLayoutFollows | 1 << compact::kLayoutWidthsInParentOrder;

class CompactBuild : public ::testing::Test {
 protected:
  void TearDown() override {
    std::error_code error;
    const std::string prefix = "svodag-compact-" + std::to_string(::getpid());
    for (const auto& entry : fs::directory_iterator(fs::temp_directory_path(), error))
      if (entry.path().filename().string().rfind(prefix, 0) == 0)
        fs::remove_all(entry.path(), error);
  }

  // The stage alone at `depth` (StageGivesTheInMemoryEncodingInMemoryAndSpilling).
  void expectStageBytes(int depth);

  // The plain file converted, then the compact build at every tile depth
  // down to 1/512 of the grid, on 1 and 2 threads: the same bytes.
  // `bothLayouts`: the file must mix layouts 1 and 2 (docs/format.md, section 14).
  void expectConvertBytes(BuildOptions o, const std::string& name, SymmetryGroup group,
                          bool bothLayouts = false) {
    o.output = scratch(name + "-plain.svdag");
    buildInMemory(o);
    const std::string converted = scratch(name + "-converted.svdag");
    {
      const SvdagFile plain = SvdagFile::open(o.output);
      writeCompactSvdag(converted, plain.contents().dag, group, plain.contents().transform,
                        plain.contents().metadataJson);
    }
    const auto expected = bytesOf(converted);
    ASSERT_FALSE(expected.empty());
    if (bothLayouts) {
      EXPECT_EQ(layoutsOf(SvdagFile::open(converted).contents().compactLevels), kBothLayouts)
          << name;
    }
    for (int tileDepth = o.depth; tileDepth >= std::max(3, o.depth - 3); --tileDepth)
      for (int threads : {1, 2}) {
        BuildOptions t = o;
        t.symmetry = groupSize(group);
        t.tileDepth = tileDepth;
        t.threads = threads;
        t.output = scratch(name + "-compact-" + std::to_string(tileDepth) + "-" +
                           std::to_string(threads) + ".svdag");
        build(t);
        EXPECT_EQ(bytesOf(t.output), expected)
            << name << ": group " << groupSize(group) << ", tile depth " << tileDepth << ", "
            << threads << " threads";
      }
  }
};

}  // namespace

TEST_F(CompactBuild, BunnyEqualsTheConvertedPlainBuild) {
  BuildOptions o;
  o.inputs = {std::string(SVODAG_SOURCE_DIR) + "/data/bunny.ply"};
  o.depth = 8;
  for (SymmetryGroup group : {SymmetryGroup::Reflections, SymmetryGroup::Full})
    // Under the 48 transforms the lowest level keeps three widths (layout 2), the others follow.
    expectConvertBytes(o, "bunny-" + std::to_string(groupSize(group)), group,
                       group == SymmetryGroup::Full);
}

// The smallest grids: the root level directly above the leaves, and one between.
TEST_F(CompactBuild, TinyGridsEqualTheConvertedPlainBuild) {
  for (int depth : {3, 4}) {
    BuildOptions o;
    o.inputs = {std::string(SVODAG_SOURCE_DIR) + "/data/bunny.ply"};
    o.depth = depth;
    expectConvertBytes(o, "tiny-" + std::to_string(depth), SymmetryGroup::Full);
  }
}

// Symmetric shapes: many nodes equal to their own mirror images (stabilizers
// above one), the case where a reference's transform has a choice.
TEST_F(CompactBuild, SymmetricShapesSurfaceAndSolid) {
  const std::string path = scratch("shapes.ply");
  TriangleMesh m = testing::box({8, 8, 8}, {56, 56, 56});
  const TriangleMesh ball = testing::sphere({32, 32, 32}, 20, 24, 48);
  for (const auto& v : ball.vertices) m.vertices.push_back(v);
  for (auto t : ball.triangles) {
    for (auto& i : t) i += 8;
    m.triangles.push_back(t);
  }
  writeBinaryPly(m, path);
  for (const char* fill : {"surface", "solid"}) {
    BuildOptions o;
    o.inputs = {path};
    o.depth = 7;
    o.fill = fill;
    expectConvertBytes(o, std::string("shapes-") + fill, SymmetryGroup::Full);
  }
}

TEST_F(CompactBuild, SmallMemoryBudgetGivesTheSameBytes) {
  BuildOptions o;
  o.inputs = {std::string(SVODAG_SOURCE_DIR) + "/data/bunny.ply"};
  o.depth = 10;
  o.symmetry = 48;
  o.output = scratch("budget-a.svdag");
  build(o);
  BuildOptions small = o;
  small.output = scratch("budget-b.svdag");
  small.memoryBudget = uint64_t{64} << 20;
  small.threads = 1;
  build(small);
  EXPECT_EQ(bytesOf(small.output), bytesOf(o.output));
  const SvdagFile file = SvdagFile::open(small.output);  // every byte validated
  EXPECT_EQ(file.contents().symmetryGroup, 48);
}

// The stage on its own, over levels in memory: the levels of encodeCompact
// (the in-memory reduction), in memory and spilling to disk at limits below
// the in-memory need (the least one merges its runs in rounds), and a clear
// Limit error below what the spilling needs.
// Depths 3 and 4: the root directly above the leaves, and one level between.
// And spilling from each level on, the levels below it reduced in memory
// and handed over: the same bytes, each level reduced once.
// The stage runs its fold, sort and encoder on the build's threads: its
// bytes are the same on every thread count, in memory and spilling, the
// stage alone and the whole build (--threads 1 and 3).
TEST_F(CompactBuild, SameBytesOnEveryThreadCount) {
  BuildOptions o;
  o.inputs = {std::string(SVODAG_SOURCE_DIR) + "/data/bunny.ply"};
  o.depth = 10;  // levels of many batches, runs and sorted parts at 3 threads
  o.output = scratch("threads-plain.svdag");
  buildInMemory(o);
  const SvdagFile file = SvdagFile::open(o.output);
  const DagView& dag = file.contents().dag;
  const std::vector<LevelSource> plain = plainLevelsOf(dag);
  const CompactLevels expected = encodeCompact(symmetricDagOf(dag, SymmetryGroup::Full));
  for (const bool spill : {false, true})
    for (int threads : {1, 2, 3, 5}) {
      CompactStageOptions options;
      options.threads = threads;
      options.spill = spill;
      if (spill) options.memoryLimit = uint64_t{16} << 20;  // the sorts' share of it
      const std::string name = std::to_string(threads) + (spill ? "-spill" : "");
      options.levelPath = [&](int g) {
        return scratch("threads-" + name + "-" + std::to_string(g));
      };
      options.spillPath = [&](const std::string& n) { return scratch("threads-" + name + n); };
      const CompactedDag compacted = compactMergedLevels(dag.depth, plain, options);
      ASSERT_EQ(compacted.levels.size(), expected.levels.size());
      for (size_t l = 0; l < expected.levels.size(); ++l) {
        const auto bytes = bytesOf(compacted.levels[l].file);
        EXPECT_EQ(std::vector<uint8_t>(bytes.begin(), bytes.end()), expected.levels[l])
            << "level " << l << ", " << threads << " threads" << (spill ? ", spilling" : "");
      }
    }
  std::vector<std::vector<char>> built;
  for (int threads : {1, 3}) {
    BuildOptions t = o;
    t.symmetry = 48;
    t.threads = threads;
    t.output = scratch("threads-" + std::to_string(threads) + ".svdag");
    build(t);
    built.push_back(bytesOf(t.output));
  }
  ASSERT_FALSE(built[0].empty());
  EXPECT_EQ(built[1], built[0]) << "--threads 3 against --threads 1";
}

TEST_F(CompactBuild, StageGivesTheInMemoryEncodingInMemoryAndSpilling) {
  for (int depth : {3, 4, 10}) expectStageBytes(depth);
}

void CompactBuild::expectStageBytes(int depth) {
  BuildOptions o;
  o.inputs = {std::string(SVODAG_SOURCE_DIR) + "/data/bunny.ply"};
  o.depth = depth;
  o.output = scratch("stage-" + std::to_string(depth) + ".svdag");
  buildInMemory(o);
  const SvdagFile file = SvdagFile::open(o.output);
  const DagView& dag = file.contents().dag;
  const std::vector<LevelSource> plain = plainLevelsOf(dag);
  for (SymmetryGroup group : {SymmetryGroup::Reflections, SymmetryGroup::Full}) {
    const CompactLevels expected = encodeCompact(symmetricDagOf(dag, group));
    // The writer's layouts: children that follow (code 3) on the upper levels, three
    // widths where the references go into shared nodes; both in the one file.
    ASSERT_EQ(expected.levels[0][compact::kLayoutByte], compact::kLayoutFollows);
    if (depth >= 7) {
      ASSERT_EQ(layoutsOf(expected.levels), kBothLayouts);
    }
    CompactStageOptions options;
    options.group = group;
    options.threads = 2;
    options.levelPath = [&](int g) { return scratch("stage-level-" + std::to_string(g)); };
    options.spillPath = [&](const std::string& name) { return scratch("stage-" + name); };
    const CompactedDag inMemory = compactMergedLevels(dag.depth, plain, options);
    auto expectBytes = [&](const std::string& how) {
      std::vector<int> reported;  // each level once, from the leaves up (the crash points)
      // A copy: options outlives this call, and its onLevel would go on
      // pushing into this frame's `reported` after it is gone.
      CompactStageOptions counted = options;
      counted.onLevel = [&](int g) { reported.push_back(g); };
      const CompactedDag compacted = compactMergedLevels(dag.depth, plain, counted);
      std::vector<int> levels(size_t(dag.depth - 1));
      std::iota(levels.rbegin(), levels.rend(), 0);
      EXPECT_EQ(reported, levels) << how;
      EXPECT_EQ(compacted.reductions, dag.depth - 1) << how << ": a level reduced twice";
      EXPECT_LE(compacted.peakBytes, options.memoryLimit) << how;
      EXPECT_EQ(compacted.nodes, inMemory.nodes) << how;
      ASSERT_EQ(compacted.levels.size(), expected.levels.size());
      for (size_t l = 0; l < expected.levels.size(); ++l) {
        const auto bytes = bytesOf(compacted.levels[l].file);
        EXPECT_EQ(std::vector<uint8_t>(bytes.begin(), bytes.end()), expected.levels[l])
            << "depth " << depth << ", level " << l << ", group " << groupSize(group) << ", "
            << how;
        EXPECT_EQ(compacted.levels[l].nodes, expected.nodes[l]);
      }
    };
    // In memory; spilling at the least limit that allows it; spilling in
    // runs of 64 KiB, merged two at a time in rounds.
    for (const uint64_t sortBytes : {uint64_t{1}, uint64_t{0}, uint64_t{64} << 10}) {
      options.spill = sortBytes != 1;
      options.spillSortBytes = sortBytes == 1 ? 0 : sortBytes;
      options.memoryLimit = options.spill ? uint64_t{16} << 20 : UINT64_MAX;
      expectBytes("limit " + std::to_string(options.memoryLimit) + ", sort bytes " +
                  std::to_string(sortBytes));
    }
    // The levels below g reduced in memory, then spilling from g on: the
    // spilling path takes them over (the leaves waiting for their order, or
    // an interior level and the references below it).
    options.spill = false;
    options.memoryLimit = uint64_t{16} << 20;
    for (int g = dag.depth - 3; g >= 0; --g) {
      options.spillAtLevel = g;
      options.spillSortBytes = 0;
      expectBytes("spilling from level " + std::to_string(g));
    }
    options.spillAtLevel = -1;
    options.memoryLimit = inMemory.peakBytes / 2;  // below the in-memory need, and 16 MiB
    options.spill = false;
    options.spillSortBytes = 0;
    try {
      compactMergedLevels(dag.depth, plain, options);
      ADD_FAILURE() << "a limit below the spilling's need was not refused";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Limit);
      EXPECT_NE(std::string(e.what()).find("give more --memory"), std::string::npos) << e.what();
    }
  }
}

}  // namespace svodag
