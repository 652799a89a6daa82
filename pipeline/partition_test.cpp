// The partition against an exact reference: a triangle must reach every tile
// (or column of tiles) whose closed box, widened by one cell, it touches, so
// that every tile sees each triangle that can set one of its voxels; and it
// may reach only tiles whose box widened by two cells it touches (no
// triangle goes where it cannot matter). Vertices lie on a lattice of 1/8
// cell, so the reference decides in integers, exactly.
#include "pipeline/partition.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <random>
#include <set>

#include <signal.h>
#include <sys/resource.h>

#include "core/error.h"
#include "pipeline/voxelize.h"
#include "tests/support/scratch_dir.h"

namespace svodag {

namespace {

namespace fs = std::filesystem;

constexpr int64_t kLattice = 8;  // reference coordinates: eighths of a cell
const WorldTransform kTransform{{-3.5, 10.25, 7.0}, 0.5};  // dyadic: voxel units convert exactly

using Lattice = std::array<std::array<int64_t, 3>, 3>;  // a triangle in eighths of a cell
using TriangleKey = std::array<uint64_t, 9>;  // a triangle's bytes, to find it in the bins

Triangle toWorld(const Lattice& t) {
  Triangle w;
  for (int i = 0; i < 3; ++i)
    for (int a = 0; a < 3; ++a)
      w.v[i][a] = kTransform.origin[a] + double(t[i][a]) / kLattice * kTransform.voxelSize;
  return w;
}

TriangleKey keyOf(const Triangle& t) {
  TriangleKey key;
  for (int i = 0; i < 3; ++i)
    for (int a = 0; a < 3; ++a) key[size_t(3 * i + a)] = std::bit_cast<uint64_t>(t.v[i][a]);
  return key;
}

// Exact separating-axis test of a triangle (lattice units) against the
// closed box [lo, hi] (lattice units), over `dims` axes (3, or 2 for the
// projection along z). Zero axes separate nothing: a zero-area triangle is
// tested as its segment or point, which these axes decide exactly too.
bool touchesBox(const Lattice& t, const std::array<int64_t, 3>& lo,
                const std::array<int64_t, 3>& hi, int dims) {
  std::array<int64_t, 3> centre2, half2;  // doubled, to stay in integers
  for (int a = 0; a < 3; ++a) centre2[a] = lo[a] + hi[a], half2[a] = hi[a] - lo[a];
  auto separated = [&](const std::array<int64_t, 3>& axis) {
    if (axis == std::array<int64_t, 3>{0, 0, 0}) return false;
    __int128 mn = 0, mx = 0, radius = 0;
    for (int i = 0; i < 3; ++i) {
      __int128 p = 0;
      for (int a = 0; a < dims; ++a) p += __int128(axis[a]) * (2 * t[i][a] - centre2[a]);
      mn = i == 0 ? p : std::min(mn, p), mx = i == 0 ? p : std::max(mx, p);
    }
    for (int a = 0; a < dims; ++a) radius += __int128(std::abs(axis[a])) * half2[a];
    return mn > radius || mx < -radius;
  };
  std::array<std::array<int64_t, 3>, 3> e;
  for (int i = 0; i < 3; ++i)
    for (int a = 0; a < 3; ++a) e[i][a] = t[(i + 1) % 3][a] - t[i][a];
  for (int a = 0; a < dims; ++a) {
    std::array<int64_t, 3> axis{0, 0, 0};
    axis[a] = 1;
    if (separated(axis)) return false;
  }
  if (dims == 2) {
    for (const auto& d : e)
      if (separated({-d[1], d[0], 0})) return false;
    return true;
  }
  const std::array<int64_t, 3> normal = {e[0][1] * e[1][2] - e[0][2] * e[1][1],
                                         e[0][2] * e[1][0] - e[0][0] * e[1][2],
                                         e[0][0] * e[1][1] - e[0][1] * e[1][0]};
  if (separated(normal)) return false;
  for (const auto& d : e)
    for (const std::array<int64_t, 3>& axis :
         {std::array<int64_t, 3>{0, -d[2], d[1]}, {d[2], 0, -d[0]}, {-d[1], d[0], 0}})
      if (separated(axis)) return false;
  return true;
}

// The bins of a partition read back: each bin's triangles by their bytes.
struct ReadBins {
  PartitionSummary summary;
  std::map<uint64_t, std::multiset<TriangleKey>> bins;
  uint64_t records = 0;
};

class Partition : public ::testing::Test {
 protected:
  ReadBins partition(const TileGrid& grid, BinBy by, const std::vector<Triangle>& triangles,
                     uint64_t bufferBytes, size_t batch = 97) {
    const std::string path = dir_.file("bins");
    TrianglePartitioner partitioner(grid, kTransform, by, path, bufferBytes);
    for (size_t i = 0; i < triangles.size(); i += batch)
      partitioner.add(std::span(triangles).subspan(i, std::min(batch, triangles.size() - i)));
    ReadBins out;
    out.summary = partitioner.finish();
    const TriangleBins bins(path);
    bins.verify();
    EXPECT_EQ(bins.indexChecksum(), out.summary.indexChecksum);
    EXPECT_EQ(out.summary.binBytes, fs::file_size(path));
    const std::vector<uint64_t> ids = bins.bins();
    EXPECT_TRUE(std::is_sorted(ids.begin(), ids.end()));
    for (const uint64_t bin : ids) {
      auto& in = out.bins[bin];
      bins.read(bin, [&](std::span<const Triangle> batch) {
        for (const Triangle& t : batch) in.insert(keyOf(t));
      });
      EXPECT_FALSE(in.empty()) << "bin " << bin << " is listed but holds no triangle";
      EXPECT_EQ(bins.triangles(bin), in.size());
      out.records += in.size();
    }
    EXPECT_EQ(bins.triangles(by == BinBy::Column ? grid.tilesPerAxis() * grid.tilesPerAxis()
                                                 : grid.tileCount()),
              0u);
    EXPECT_EQ(out.summary.triangles, triangles.size());
    EXPECT_EQ(out.summary.records, out.records);
    EXPECT_EQ(out.summary.bins, ids.size());
    return out;
  }

  // Partitions `triangles` (distinct, in lattice units) through a small and
  // a large buffer and checks every triangle's bins against the reference.
  void expectExactBins(const TileGrid& grid, BinBy by, const std::vector<Lattice>& triangles) {
    std::vector<Triangle> world;
    for (const Lattice& t : triangles) world.push_back(toWorld(t));
    const ReadBins small =
        partition(grid, by, world, 0);  // many runs: a bin's triangles in many extents
    const ReadBins large = partition(grid, by, world, uint64_t{64} << 20, world.size());
    EXPECT_EQ(small.bins, large.bins) << "the bins depend on the buffer";
    EXPECT_EQ(small.summary.records, large.summary.records);

    // Each triangle's bins, from the file.
    std::map<TriangleKey, std::set<uint64_t>> binsOf;
    for (const auto& [bin, keys] : small.bins)
      for (const TriangleKey& k : keys) {
        EXPECT_EQ(keys.count(k), 1u) << "a triangle twice in bin " << bin;
        binsOf[k].insert(bin);
      }
    const int64_t edge = grid.tileEdge() * kLattice;
    const int64_t perAxis = grid.tilesPerAxis();
    const int dims = by == BinBy::Column ? 2 : 3;
    auto box = [&](int64_t tx, int64_t ty, int64_t tz, int64_t widen, std::array<int64_t, 3>& lo,
                   std::array<int64_t, 3>& hi) {
      const int64_t t[3] = {tx, ty, tz};
      for (int a = 0; a < 3; ++a)
        lo[a] = t[a] * edge - widen * kLattice, hi[a] = (t[a] + 1) * edge + widen * kLattice;
    };
    uint64_t checked = 0;
    for (size_t i = 0; i < triangles.size(); ++i) {
      const Lattice& t = triangles[i];
      const std::set<uint64_t>& got = binsOf[keyOf(world[i])];
      // No bin it cannot matter to: each one's box widened by two cells is touched.
      for (const uint64_t bin : got) {
        std::array<int64_t, 3> lo, hi;
        if (by == BinBy::Column) {
          box(int64_t(bin) / perAxis, int64_t(bin) % perAxis, 0, 2, lo, hi);
        } else {
          const VoxelCoord c = grid.tileCoord(bin);
          box(c.x, c.y, c.z, 2, lo, hi);
        }
        EXPECT_TRUE(touchesBox(t, lo, hi, dims))
            << "triangle " << i << " in bin " << bin << ", more than two cells away";
      }
      // Every bin it can matter to: those whose box widened by one cell it
      // touches (only tiles near its bounding box can be).
      int64_t first[3], last[3];
      for (int a = 0; a < 3; ++a) {
        const int64_t mn = std::min({t[0][a], t[1][a], t[2][a]}),
                      mx = std::max({t[0][a], t[1][a], t[2][a]});
        first[a] = std::clamp<int64_t>((mn - kLattice) / edge - 1, 0, perAxis - 1);
        last[a] = std::clamp<int64_t>((mx + kLattice) / edge + 1, 0, perAxis - 1);
      }
      if (by == BinBy::Column) first[2] = last[2] = 0;
      for (int64_t tx = first[0]; tx <= last[0]; ++tx)
        for (int64_t ty = first[1]; ty <= last[1]; ++ty)
          for (int64_t tz = first[2]; tz <= last[2]; ++tz) {
            std::array<int64_t, 3> lo, hi;
            box(tx, ty, tz, 1, lo, hi);
            if (!touchesBox(t, lo, hi, dims)) continue;
            const uint64_t bin =
                by == BinBy::Column ? uint64_t(tx * perAxis + ty) : grid.tileIndex(tx, ty, tz);
            EXPECT_TRUE(got.count(bin)) << "triangle " << i << " is missing from bin " << bin;
            ++checked;
          }
    }
    EXPECT_GE(checked, triangles.size()) << "every triangle here is in the grid, so in a bin";
  }

  testing::ScratchDir dir_{"svodag-partition"};
};

// Random triangles in [-1, 2^depth + 1] cells per axis (within a cell of the
// grid), in lattice units: small, tile-sized and grid-sized ones; vertices
// snapped to tile planes, edges and corners, or just beside them; and zero
// area ones (points, segments, collinear vertices). `largestCells` (0: the
// grid) bounds how far the other vertices lie from the first.
std::vector<Lattice> randomTriangles(const TileGrid& grid, int count, uint64_t seed,
                                     int64_t largestCells = 0) {
  std::mt19937_64 rng(seed);
  const int64_t size = (int64_t{1} << grid.depth) * kLattice, edge = grid.tileEdge() * kLattice;
  auto uniform = [&](int64_t lo, int64_t hi) {
    return std::uniform_int_distribution<int64_t>(lo, hi)(rng);
  };
  auto clampToRange = [&](int64_t v) { return std::clamp<int64_t>(v, -kLattice, size + kLattice); };
  // The tile plane nearest `v`, or a lattice step, a cell or two from it.
  auto nearPlane = [&](int64_t v) {
    const int64_t offsets[] = {
        0, 0, 0, 1, -1, kLattice, -kLattice, 2 * kLattice, -2 * kLattice, 2 * kLattice + 1};
    return clampToRange((v + edge / 2) / edge * edge + offsets[uniform(0, 9)]);
  };
  std::set<Lattice> out;
  while (int(out.size()) < count) {
    Lattice t;
    const int kind = int(uniform(0, 9));
    const int64_t spread = std::min(kind < 3   ? 3 * kLattice
                                    : kind < 6 ? 2 * edge
                                               : size,
                                    largestCells > 0 ? largestCells * kLattice : size);
    for (int a = 0; a < 3; ++a) t[0][a] = uniform(-kLattice, size + kLattice);
    for (int i = 1; i < 3; ++i)
      for (int a = 0; a < 3; ++a) t[i][a] = clampToRange(t[0][a] + uniform(-spread, spread));
    if (kind == 6 || kind == 7) {
      for (auto& v : t)
        for (int a = 0; a < 3; ++a)
          if (uniform(0, 2) > 0) v[a] = nearPlane(std::max<int64_t>(v[a], 0));
    }
    if (kind == 8) t[2] = t[uniform(0, 1)];  // a segment, or a point when the first two agree
    if (kind == 8 && uniform(0, 3) == 0) t[1] = t[2] = t[0];
    if (kind == 9) {  // three collinear vertices
      const int64_t k = uniform(-2, 3);
      for (int a = 0; a < 3; ++a) t[2][a] = t[0][a] + k * (t[1][a] - t[0][a]);
      bool inRange = true;
      for (int a = 0; a < 3; ++a) inRange = inRange && t[2][a] == clampToRange(t[2][a]);
      if (!inRange) continue;
    }
    out.insert(t);
  }
  return {out.begin(), out.end()};
}

std::vector<uint64_t> binsOfOne(const ReadBins& bins) {
  std::vector<uint64_t> out;
  for (const auto& [bin, keys] : bins.bins) out.push_back(bin);
  return out;
}

}  // namespace

TEST_F(Partition, RandomTrianglesReachExactlyTheTilesTheyTouch) {
  for (const auto& [depth, tileDepth] : {std::pair{6, 3}, {6, 4}, {7, 5}}) {
    SCOPED_TRACE("depth " + std::to_string(depth) + ", tile depth " + std::to_string(tileDepth));
    const TileGrid grid{depth, tileDepth};
    expectExactBins(grid, BinBy::Tile,
                    randomTriangles(grid, 1500, uint64_t(depth * 10 + tileDepth)));
  }
}

TEST_F(Partition, RandomTrianglesReachExactlyTheColumnsTheyCross) {
  // Solid fill: columns of tiles, and the projection along z decides.
  for (const auto& [depth, tileDepth] : {std::pair{6, 3}, {7, 4}}) {
    SCOPED_TRACE("depth " + std::to_string(depth) + ", tile depth " + std::to_string(tileDepth));
    const TileGrid grid{depth, tileDepth};
    expectExactBins(grid, BinBy::Column,
                    randomTriangles(grid, 1500, uint64_t(depth * 10 + tileDepth + 1)));
  }
}

TEST_F(Partition, OneTileTakesEveryTriangleInTheGrid) {
  const TileGrid grid{5, 5};
  expectExactBins(grid, BinBy::Tile, randomTriangles(grid, 300, 3));
  expectExactBins(grid, BinBy::Column, randomTriangles(grid, 300, 4));
}

TEST_F(Partition, TileCountAtTheBuildLimit) {
  // 128 tiles per axis (2^21 tiles, the most a build makes).
  const TileGrid grid{10, 3};
  std::vector<Lattice> triangles =
      randomTriangles(grid, 400, 9, 32);  // the reference walks the tiles near each
  const int64_t far = (int64_t{1} << 10) * kLattice;
  triangles.push_back(
      {{{far, far, far}, {far, far, far}, {far, far, far}}});  // the grid's far corner
  // Across the whole grid in x and y (within two tiles in z, so that the
  // reference's walk over nearby tiles stays short).
  triangles.push_back({{{0, 0, 20}, {far, far, 20}, {far, 0, 28}}});
  expectExactBins(grid, BinBy::Tile, triangles);
  expectExactBins(grid, BinBy::Column, triangles);
}

TEST_F(Partition, TrianglesOnTileFacesEdgesAndCorners) {
  const TileGrid grid{6, 3};  // tiles of 8 cells
  const int64_t c = 8 * kLattice;
  const std::vector<Lattice> triangles = {
      {{{c, c, c}, {c, c, c}, {c, c, c}}},              // a point where eight tiles meet
      {{{c, c, 0}, {c, c, 4 * c}, {c, c, 2 * c}}},      // a segment along a tile edge
      {{{0, c, 1}, {6 * c, c, 5}, {3 * c, c, 7 * c}}},  // in the plane between two rows of tiles
      {{{c + 8, 2, 2}, {2 * c - 8, 3, 3}, {c + 9, c - 8, 4}}},  // one cell inside a tile's faces
      {{{c - 16, 2, 2}, {c - 16, 30, 3}, {c - 16, 2, 50}}},     // two cells before a tile plane
      {{{c - 17, 2, 2}, {c - 17, 30, 3}, {c - 17, 2, 50}}},     // a little further
      {{{0, 0, 0}, {8 * c, 8 * c, 8 * c}, {8 * c, 8 * c, 8 * c}}},  // the grid's diagonal
  };
  expectExactBins(grid, BinBy::Tile, triangles);
  expectExactBins(grid, BinBy::Column, triangles);
  // The point where eight tiles meet reaches those eight only.
  const ReadBins corner = partition(grid, BinBy::Tile, {toWorld(triangles[0])}, 0);
  std::vector<uint64_t> eight;
  for (int64_t i = 0; i < 8; ++i) eight.push_back(grid.tileIndex(i & 1, (i >> 1) & 1, i >> 2));
  std::sort(eight.begin(), eight.end());
  EXPECT_EQ(binsOfOne(corner), eight);
}

TEST_F(Partition, TrianglesOutsideTheGridReachNoBin) {
  // Beyond each face of the grid by one cell and a lattice step: no bin;
  // moved in by that step, within one cell of the face: the nearest tiles.
  const TileGrid grid{6, 4};
  const int64_t size = 64 * kLattice;
  for (int a = 0; a < 3; ++a)
    for (const int side : {-1, 1}) {
      SCOPED_TRACE("axis " + std::to_string(a) + ", side " + std::to_string(side));
      Lattice t = {{{5, 9, 100}, {300, 40, 7}, {20, 500, 260}}};
      const int64_t away[3] = {0, 7, 20};  // the vertices' distances beyond the plane
      const int64_t plane = side < 0 ? -(kLattice + 1) : size + kLattice + 1;
      for (int i = 0; i < 3; ++i) t[i][a] = plane + side * away[i];
      const ReadBins none = partition(grid, BinBy::Tile, {toWorld(t)}, 0);
      EXPECT_TRUE(none.bins.empty());
      EXPECT_EQ(none.summary.records, 0u);
      for (auto& v : t) v[a] -= side;
      expectExactBins(grid, BinBy::Tile, {t});
      expectExactBins(grid, BinBy::Column, {t});
    }
}

TEST_F(Partition, TrianglesWithANonFiniteVertexReachNoBin) {
  // The readers refuse them; the partition drops any that come, rather than
  // binning the triangle by its finite vertices.
  const TileGrid grid{6, 4};
  const double nan = std::numeric_limits<double>::quiet_NaN(),
               inf = std::numeric_limits<double>::infinity();
  std::vector<Triangle> bad;
  for (const double value : {nan, inf, -inf})
    for (int i = 0; i < 3; ++i) {
      Triangle t = toWorld(Lattice{{{8, 8, 8}, {80, 8, 8}, {8, 80, 8}}});
      t.v[i][i] = value;
      bad.push_back(t);
    }
  for (const BinBy by : {BinBy::Tile, BinBy::Column}) {
    const ReadBins none = partition(grid, by, bad, 0);
    EXPECT_TRUE(none.bins.empty());
    EXPECT_EQ(none.summary.records, 0u);
    EXPECT_EQ(none.summary.triangles, bad.size());
  }
}

TEST_F(Partition, EveryTileSeesTheTrianglesThatSetItsVoxels) {
  // The promise the tile builds rest on, in every mode: voxelized over the
  // whole grid, each triangle sets voxels only in tiles whose bin holds it.
  const TileGrid grid{6, 3};
  const std::vector<Lattice> triangles = randomTriangles(grid, 120, 21);
  std::vector<Triangle> world;
  for (const Lattice& t : triangles) world.push_back(toWorld(t));
  const ReadBins bins = partition(grid, BinBy::Tile, world, 0);
  const int localBits = 3 * grid.tileDepth;
  uint64_t voxels = 0;
  for (const VoxelMode mode :
       {VoxelMode::Conservative, VoxelMode::Thin, VoxelMode::Sample, VoxelMode::Exact})
    for (size_t i = 0; i < world.size(); ++i) {
      Voxelizer voxelizer(kTransform, grid.depth, mode);
      voxelizer.add(std::span(&world[i], 1));
      std::set<uint64_t> tiles;
      for (const uint64_t key : voxelKeys(voxelizer.finish()))
        tiles.insert(key >> localBits), ++voxels;
      for (const uint64_t tile : tiles) {
        const auto it = bins.bins.find(tile);
        EXPECT_TRUE(it != bins.bins.end() && it->second.count(keyOf(world[i])))
            << modeName(mode) << ": triangle " << i << " sets voxels in tile " << tile
            << " but is not in its bin";
      }
    }
  EXPECT_GT(voxels, 1000u);
}

TEST_F(Partition, DamagedBinsAreRefusedNamingTheFileAndThePlace) {
  const TileGrid grid{6, 3};
  std::vector<Triangle> world;
  for (const Lattice& t : randomTriangles(grid, 200, 8)) world.push_back(toWorld(t));
  partition(grid, BinBy::Tile, world, 0);
  const std::string path = dir_.file("bins");
  const std::string intact = dir_.file("intact");
  fs::copy_file(path, intact);
  const uint64_t size = fs::file_size(path);
  auto expectFormatError = [&](const std::function<void()>& use, const std::string& says) {
    try {
      use();
      ADD_FAILURE() << "damaged bins were used; expected: " << says;
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Format) << e.what();
      EXPECT_NE(std::string(e.what()).find(path + ": "), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
  };
  auto flipByte = [&](uint64_t at) {
    fs::copy_file(intact, path, fs::copy_options::overwrite_existing);
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(std::streamoff(at));
    f.put(char(0x5a));
  };
  // A triangle's byte: the index opens, the extent holding it is refused
  // before any of it is used.
  flipByte(3);
  {
    const TriangleBins bins(path);
    expectFormatError([&] { bins.verify(); }, "checksum mismatch");
    int refused = 0;
    for (const uint64_t bin : bins.bins()) {
      uint64_t used = 0;
      try {
        bins.read(bin, [&](std::span<const Triangle> t) { used += t.size(); });
      } catch (const Error& e) {
        ++refused;
        EXPECT_NE(std::string(e.what()).find(path + ": bytes 0.."), std::string::npos) << e.what();
        EXPECT_EQ(used, 0u) << "triangles of the damaged extent were used";
      }
    }
    EXPECT_EQ(refused, 1) << "only the bin of the damaged extent";
  }
  // The index's bytes, or the file cut short.
  flipByte(size - 40);
  expectFormatError([&] { TriangleBins{path}; }, "bin index checksum mismatch");
  fs::resize_file(path, size - 1);
  expectFormatError([&] { TriangleBins{path}; }, "bin index");
  fs::resize_file(path, 20);
  expectFormatError([&] { TriangleBins{path}; }, "too short to hold a bin index");
}

// A write that fails between two pieces of an extent (here past the file
// size limit, as `ulimit -f` sets it) is an I/O error naming the bins. The
// extent's checksum state was freed by hand after the writes and leaked
// here: LeakSanitizer reports it at the exit of a sanitized build
// (docs/robustness.md, "Sanitizers"); a normal build only sees the error.
TEST_F(Partition, AWriteThatFailsMidExtentIsAnIoErrorNamingTheBins) {
  const TileGrid grid{6, 6};  // one tile: every triangle in one extent of many pieces
  std::vector<Triangle> world;
  for (const Lattice& t : randomTriangles(grid, 40000, 8)) world.push_back(toWorld(t));
  const std::string path = dir_.file("bins");
  rlimit before{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &before), 0);
  const auto oldHandler = ::signal(SIGXFSZ, SIG_IGN);  // the write fails with EFBIG instead
  rlimit lowered = before;
  lowered.rlim_cur = 1 << 20;  // a few of the extent's pieces of 16384 triangles
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &lowered), 0);
  std::string message;
  try {
    TrianglePartitioner partitioner(grid, kTransform, BinBy::Tile, path, uint64_t(256) << 20);
    partitioner.add(world);
    partitioner.finish();
  } catch (const Error& e) {
    message = e.what();
    EXPECT_EQ(e.kind(), ErrorKind::Io) << message;
  }
  ::setrlimit(RLIMIT_FSIZE, &before);
  ::signal(SIGXFSZ, oldHandler);
  EXPECT_NE(message.find(path), std::string::npos) << message;
  EXPECT_NE(message.find("write failed at byte"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(path)) << "a failed partition left its bins";
}

TEST_F(Partition, NothingAddedGivesAnEmptyIndex) {
  const ReadBins empty = partition(TileGrid{6, 3}, BinBy::Tile, {}, 0);
  EXPECT_TRUE(empty.bins.empty());
  EXPECT_EQ(empty.summary.records, 0u);
}

}  // namespace svodag
