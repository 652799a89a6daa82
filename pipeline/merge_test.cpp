// The out-of-core merge against the in-memory reduction: the tiles of a
// voxel set, each reduced on its own and merged, must give the DAG (and the
// file bytes) that reducing the whole set at once gives.
#include "pipeline/merge.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <random>

#include "core/error.h"
#include "core/svo.h"
#include "formats/svdag.h"
#include "core/reduce.h"
#include "tests/support/scratch_dir.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

namespace fs = std::filesystem;

const std::string kMetadata = R"({"tool":"merge_test"})";

// Test files need no fsync.
WriteOptions unflushed() {
  WriteOptions w;
  w.flushToDisk = false;
  return w;
}

std::vector<char> fileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

Dag reduce(const VoxelSet& set) { return reduceToDag(buildSvo(set)); }

// The set's voxels per tile, keyed inside the tile (empty tiles absent).
std::map<uint64_t, VoxelSet> splitIntoTiles(const VoxelSet& set, const TileGrid& grid) {
  const int localBits = 3 * (grid.tileDepth - kBrickLog2);
  std::map<uint64_t, VoxelSet> tiles;
  for (const Brick& b : set.bricks) {
    VoxelSet& tile = tiles[b.key >> localBits];
    tile.depth = grid.tileDepth;
    tile.bricks.push_back({b.key & ((uint64_t{1} << localBits) - 1), b.mask});
  }
  return tiles;
}

// Random bricks over the whole grid, `density` of them present; half of the
// masks come from a small palette, so that equal leaves and subtrees recur
// within a tile and across tiles.
VoxelSet randomBricks(int depth, double density, uint64_t palette, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::bernoulli_distribution present(density), fromPalette(0.5);
  VoxelSet set{depth, {}};
  const uint64_t bricks = uint64_t{1} << (3 * (depth - kBrickLog2));
  for (uint64_t key = 0; key < bricks; ++key) {
    if (!present(rng)) continue;
    uint64_t mask = fromPalette(rng) ? (rng() % palette) * 0x9e3779b97f4a7c15ULL : rng();
    if (mask == 0) mask = 1;
    set.bricks.push_back({key, mask});
  }
  return set;
}

class MergeTileDags : public ::testing::Test {
 protected:
  std::string path(const std::string& name) const { return dir_.file(name); }

  // Each tile of `set` reduced on its own and written as a tile file.
  std::vector<TileDagFile> writeTiles(const VoxelSet& set, const TileGrid& grid) {
    std::vector<TileDagFile> files;
    for (const auto& [tile, voxels] : splitIntoTiles(set, grid)) {
      files.push_back({tile, path("tile-" + std::to_string(tile) + ".svdag")});
      writeSvdag(files.back().path, reduce(voxels).view(), {}, kMetadata, unflushed());
    }
    return files;
  }

  MergedDag merge(const TileGrid& grid, const std::vector<TileDagFile>& tiles, int threads,
                  std::vector<int>* levelsSeen = nullptr) {
    fs::create_directories(dir_.path() / "merged");
    MergeOptions options;
    options.levelPath = [&](int g) { return path("merged/level-" + std::to_string(g)); };
    options.scratchPath = [&](const std::string& name) {
      return path("merged/" + name + ".scratch");
    };
    options.onLevel = [=](int g) {
      if (levelsSeen) levelsSeen->push_back(g);
    };
    options.threads = threads;
    return mergeTileDags(grid, tiles, options);
  }

  // The merged levels read back into a DAG in memory.
  static Dag dagOf(const MergedDag& merged, int depth) {
    Dag dag{depth, merged.topLevels, {}};
    for (size_t i = 0; i < merged.levelFiles.size(); ++i) {
      const std::vector<char> bytes = fileBytes(merged.levelFiles[i]);
      if (i + 1 < merged.levelFiles.size()) {
        dag.interior.emplace_back(bytes.size() / 4);
        std::memcpy(dag.interior.back().data(), bytes.data(), bytes.size());
      } else {
        dag.leaves.resize(bytes.size() / 8);
        std::memcpy(dag.leaves.data(), bytes.data(), bytes.size());
      }
    }
    return dag;
  }

  // Merges the tiles of `set` on 1 and 3 threads and expects, each time, the
  // whole set's DAG, its node counts, and the bytes of its file.
  void expectMergeEqualsReduction(const VoxelSet& set, const TileGrid& grid) {
    ASSERT_FALSE(set.bricks.empty());
    const Dag expected = reduce(set);
    const WorldTransform transform{{-2.5, 1.0, 4.0}, 0.125};
    const std::string reference = path("reference.svdag");
    writeSvdag(reference, expected.view(), transform, kMetadata, unflushed());
    const std::vector<TileDagFile> tiles = writeTiles(set, grid);
    for (const int threads : {1, 3}) {
      SCOPED_TRACE("depth " + std::to_string(grid.depth) + ", tile depth " +
                   std::to_string(grid.tileDepth) + ", " + std::to_string(tiles.size()) +
                   " tiles, " + std::to_string(threads) + " threads");
      std::vector<int> levelsSeen;
      const MergedDag merged = merge(grid, tiles, threads, &levelsSeen);
      EXPECT_EQ(merged.topLevels.size(), size_t(grid.tileLevels()));
      EXPECT_EQ(merged.nodesPerLevel, dagNodesPerLevel(expected.view()));
      EXPECT_EQ(dagOf(merged, grid.depth), expected);
      const std::string output = path("merged.svdag");
      writeSvdagLevels(output, grid.depth, merged.levels(), transform, set.voxelCount(), kMetadata,
                       unflushed());
      EXPECT_EQ(fileBytes(output), fileBytes(reference));
      // onLevel follows the levels below the tiles, from the leaves up.
      std::vector<int> below;
      for (int g = grid.depth - 2; g >= grid.tileLevels(); --g) below.push_back(g);
      EXPECT_EQ(levelsSeen, below);
      // Only the merged levels are left: the scratch files are removed.
      for (const auto& entry : fs::directory_iterator(dir_.path() / "merged"))
        EXPECT_EQ(entry.path().extension(), "") << entry.path() << " left behind";
      fs::remove_all(dir_.path() / "merged");
    }
  }

  testing::ScratchDir dir_{"svodag-merge"};
};

}  // namespace

TEST_F(MergeTileDags, EqualsReducingTheWholeSetAtOnce) {
  for (uint64_t seed = 1; seed <= 2; ++seed)
    for (const auto& [depth, tileDepth] : {std::pair{6, 3}, {7, 4}, {8, 5}, {8, 3}, {7, 6}}) {
      SCOPED_TRACE("seed " + std::to_string(seed));
      expectMergeEqualsReduction(testing::randomSurfaceVoxels(depth, seed),
                                 TileGrid{depth, tileDepth});
    }
}

TEST_F(MergeTileDags, OneTileIsTheWholeGrid) {
  // No levels above the tiles: the merge copies the tile's levels.
  for (const int depth : {3, 6})
    expectMergeEqualsReduction(testing::randomSurfaceVoxels(depth, 7), TileGrid{depth, depth});
}

TEST_F(MergeTileDags, OneNonEmptyTileAmongMany) {
  // Voxels in the last tile only (the far corner), and in the first only.
  const TileGrid grid{7, 4};
  for (const VoxelCoord corner : {VoxelCoord{127, 127, 127}, VoxelCoord{0, 0, 0}}) {
    VoxelSet set = testing::voxelsAt(7, {corner, {corner.x ^ 3u, corner.y, corner.z ^ 5u}});
    ASSERT_EQ(splitIntoTiles(set, grid).size(), 1u);
    expectMergeEqualsReduction(set, grid);
  }
}

TEST_F(MergeTileDags, EqualTilesFoldIntoOneNode) {
  // Every one of the 64 tiles present, each a copy of one of three patterns
  // picked by its octant: the tiles' roots fold into three nodes, and the
  // eight nodes above them (each the same eight patterns) into one.
  const TileGrid grid{7, 5};
  std::vector<VoxelSet> patterns;
  for (uint64_t seed = 11; seed <= 13; ++seed)
    patterns.push_back(testing::randomSurfaceVoxels(5, seed, 1, 20));
  VoxelSet set{7, {}};
  for (uint64_t tile = 0; tile < grid.tileCount(); ++tile)
    for (const Brick& b : patterns[(tile & 7) % 3].bricks)
      set.bricks.push_back({tile << (3 * (5 - kBrickLog2)) | b.key, b.mask});
  ASSERT_EQ(splitIntoTiles(set, grid).size(), grid.tileCount());
  expectMergeEqualsReduction(set, grid);
  const MergedDag merged = merge(grid, writeTiles(set, grid), 2);
  EXPECT_EQ(merged.nodesPerLevel[2], 3u);
  EXPECT_EQ(merged.nodesPerLevel[1], 1u);
  EXPECT_EQ(merged.topLevels[1].size(), 9u) << "one node: a header and eight references";
}

TEST_F(MergeTileDags, TileCountAtTheBuildLimit) {
  // Seven levels above the tiles (2^21 tiles, the most a build makes):
  // the first tile, the last, and scattered ones between.
  {
    const TileGrid grid{10, 3};
    std::mt19937_64 rng(3);
    std::vector<uint64_t> keys = {0, (uint64_t{1} << 30) - 1};
    for (int i = 0; i < 300; ++i) keys.push_back(rng() % (uint64_t{1} << 30));
    const VoxelSet set = voxelSetFromKeys(10, keys);
    EXPECT_GT(splitIntoTiles(set, grid).size(), 250u);
    expectMergeEqualsReduction(set, grid);
  }
  // The deepest grid, keys of 63 bits.
  {
    const TileGrid grid{kMaxDepth, kMaxDepth - 7};
    const uint32_t last = (1u << kMaxDepth) - 1;
    const VoxelSet set = testing::voxelsAt(kMaxDepth, {{0, 0, 0},
                                                       {last, last, last},
                                                       {last, 0, last},
                                                       {1u << 20, 12345, 1u << 14},
                                                       {last - 1, last, last}});
    expectMergeEqualsReduction(set, grid);
  }
}

TEST_F(MergeTileDags, LargeTilesStreamThroughTheirBuffers) {
  // Eight tiles whose levels are megabytes each: the merge reads and maps
  // them through buffers far smaller than a level.
  const VoxelSet set = randomBricks(9, 0.3, 40000, 17);
  expectMergeEqualsReduction(set, TileGrid{9, 8});
}

TEST_F(MergeTileDags, RefusesWhatNoBuildGives) {
  const TileGrid grid{6, 4};
  const std::vector<TileDagFile> tiles = writeTiles(testing::randomSurfaceVoxels(6, 2), grid);
  ASSERT_GE(tiles.size(), 2u);
  EXPECT_THROW(merge(grid, {}, 1), Error);
  EXPECT_THROW(merge(grid, {tiles[1], tiles[0]}, 1), Error);
  EXPECT_THROW(merge(grid, {tiles[0], tiles[0]}, 1), Error);
  auto expectRefused = [&](const TileGrid& g, const std::vector<TileDagFile>& t, ErrorKind kind,
                           const std::string& naming) {
    try {
      merge(g, t, 1);
      ADD_FAILURE() << "merged; expected an error naming " << naming;
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), kind) << e.what();
      EXPECT_NE(std::string(e.what()).find(naming), std::string::npos) << e.what();
    }
  };
  expectRefused(TileGrid{7, 5}, tiles, ErrorKind::Format,
                tiles[0].path);  // tiles of depth 4, the grid's are 5
  // A tile damaged or gone since it was built: named, never merged.
  std::vector<TileDagFile> damaged = tiles;
  damaged[1].path = path("damaged.svdag");
  fs::copy_file(tiles[1].path, damaged[1].path);
  fs::resize_file(damaged[1].path, fs::file_size(damaged[1].path) - 1);
  expectRefused(grid, damaged, ErrorKind::Format, damaged[1].path);
  damaged[1].path = path("missing.svdag");
  expectRefused(grid, damaged, ErrorKind::Io, damaged[1].path);
}

}  // namespace svodag
