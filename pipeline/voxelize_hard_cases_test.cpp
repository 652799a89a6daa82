// The hard cases of docs/robustness.md: ties on faces, edges and corners,
// degenerate triangles, far-from-origin coordinates, and the randomized
// comparison of `conservative` against the exact oracle.
#include <gtest/gtest.h>

#include <deque>
#include <random>

#include "pipeline/exact_predicates.h"
#include "pipeline/voxelize.h"
#include "tests/support/meshes.h"

namespace svodag {

namespace {

const WorldTransform kUnitGrid{{0, 0, 0}, 1.0};

TriangleMesh oneTriangle(Vec3 a, Vec3 b, Vec3 c) { return {{a, b, c}, {{0, 1, 2}}}; }

// The exact oracle on every cell of the triangle's bounding box, directly.
std::vector<uint64_t> oracle(const Vec3 v[3], int depth, uint64_t& pairs) {
  const int64_t n = int64_t{1} << depth;
  std::vector<uint64_t> keys;
  int64_t lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::max<int64_t>(0, int64_t(std::ceil(std::min({v[0][a], v[1][a], v[2][a]}))) - 1);
    hi[a] = std::min<int64_t>(n - 1, int64_t(std::floor(std::max({v[0][a], v[1][a], v[2][a]}))));
  }
  for (int64_t x = lo[0]; x <= hi[0]; ++x)
    for (int64_t y = lo[1]; y <= hi[1]; ++y)
      for (int64_t z = lo[2]; z <= hi[2]; ++z) {
        ++pairs;
        if (exactTriangleTouchesCell(v[0], v[1], v[2], {x, y, z}))
          keys.push_back(mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)}));
      }
  std::sort(keys.begin(), keys.end());
  return keys;
}

// Triangles biased toward what breaks voxelizers: vertices on grid planes,
// corners and edges, slivers, needles, repeated and collinear vertices.
Vec3 hardTriangle(std::mt19937_64& rng, int kind, double size, Vec3 out[3]) {
  std::uniform_real_distribution<double> u(0.0, size);
  std::uniform_int_distribution<int> cellOf(0, int(size));
  auto random = [&] { return Vec3{u(rng), u(rng), u(rng)}; };
  auto lattice = [&](double step) {
    return Vec3{std::round(u(rng) / step) * step, std::round(u(rng) / step) * step,
                std::round(u(rng) / step) * step};
  };
  switch (kind % 9) {
    case 0:  // generic
      out[0] = random(), out[1] = random(), out[2] = random();
      break;
    case 1:  // vertices on voxel corners
      out[0] = lattice(1), out[1] = lattice(1), out[2] = lattice(1);
      break;
    case 2:  // vertices on half-voxel lattice: edges along voxel faces and edges
      out[0] = lattice(0.5), out[1] = lattice(0.5), out[2] = lattice(0.5);
      break;
    case 3: {  // axis-aligned, exactly on a grid plane
      const int axis = kind / 9 % 3;
      const double plane = double(cellOf(rng));
      for (int k = 0; k < 3; ++k) out[k] = random(), out[k][axis] = plane;
      break;
    }
    case 4: {  // sliver: the third vertex a hair off the first edge (area down to 1e-12)
      out[0] = random(), out[1] = random();
      const double t = std::uniform_real_distribution<double>(0, 1)(rng);
      const double eps = std::pow(10.0, -std::uniform_int_distribution<int>(6, 12)(rng));
      for (int a = 0; a < 3; ++a)
        out[2][a] = out[0][a] + t * (out[1][a] - out[0][a]) + (a == 0 ? eps : 0);
      break;
    }
    case 5: {  // needle: two vertices almost the same
      out[0] = random(), out[1] = random(), out[2] = out[1];
      out[2][1] += 1e-12;
      break;
    }
    case 6:  // repeated vertices: a segment, or a point
      out[0] = lattice(0.5), out[1] = kind % 2 ? random() : out[0], out[2] = out[0];
      break;
    case 7: {  // collinear vertices on a lattice line
      const Vec3 p = lattice(1), q = lattice(1);
      for (int a = 0; a < 3; ++a)
        out[0][a] = p[a], out[1][a] = q[a], out[2][a] = p[a] + 0.5 * (q[a] - p[a]);
      break;
    }
    default: {  // touching the grid boundary, or spanning the whole grid
      out[0] = {0, u(rng), u(rng)}, out[1] = {size, 0, u(rng)}, out[2] = {u(rng), size, size};
      break;
    }
  }
  return out[0];
}

std::vector<uint64_t> keysOf(const VoxelSet& set) { return voxelKeys(set); }

}  // namespace

TEST(HardCases, ConservativeAgreesWithTheExactOracleOnAMillionPairs) {
  std::mt19937_64 rng(2026);
  const int depth = 4;
  uint64_t pairs = 0, disagreements = 0, exactTests = 0, triangles = 0;
  for (int i = 0; pairs < 1'000'000; ++i) {
    Vec3 v[3];
    hardTriangle(rng, i, 16.0, v);
    Voxelizer voxelizer(kUnitGrid, depth, VoxelMode::Conservative);
    voxelizer.addInVoxelUnits(v);
    exactTests += voxelizer.stats().exactTests;
    const std::vector<uint64_t> fast = keysOf(voxelizer.finish());
    const std::vector<uint64_t> exact = oracle(v, depth, pairs);
    ++triangles;
    if (fast != exact) {
      ++disagreements;
      ADD_FAILURE() << "triangle " << i << " (kind " << i % 9 << "): " << fast.size()
                    << " voxels, oracle " << exact.size() << " at (" << v[0][0] << "," << v[0][1]
                    << "," << v[0][2] << ") (" << v[1][0] << "," << v[1][1] << "," << v[1][2]
                    << ") (" << v[2][0] << "," << v[2][1] << "," << v[2][2] << ")";
      if (disagreements > 5) break;
    }
  }
  EXPECT_EQ(disagreements, 0u);
  EXPECT_GE(pairs, 1'000'000u);
  EXPECT_GT(exactTests, 0u);  // the hard cases do reach the exact fallback
  std::printf(
      "%llu triangles, %llu triangle/voxel pairs, %llu sent to the exact test, 0 disagreements\n",
      (unsigned long long)triangles, (unsigned long long)pairs, (unsigned long long)exactTests);
}

TEST(HardCases, SliversWhoseComputedNormalIsNoiseStillMatchTheOracle) {
  // Area 8.2e-12: the computed normal's x part is 0 where the exact one is
  // 2.5e-15, which once tilted the candidate window off the cell (13, 2, 4).
  Vec3 v[3] = {{5.701676121417348, 15.779714664763816, 12.919305090643354},
               {13.516308911754956, 2.2872539340517903, 3.5092049118495954},
               {10.534744155444004, 7.435115192530196, 7.099498121934538}};
  uint64_t pairs = 0;
  EXPECT_EQ(keysOf(voxelizeMesh(oneTriangle(v[0], v[1], v[2]), kUnitGrid, 4)), oracle(v, 4, pairs));
  // Many more slivers of area 1e-12 across the grid.
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> u(0.0, 16.0), t(0.0, 1.0);
  for (int i = 0; i < 3000; ++i) {
    v[0] = {u(rng), u(rng), u(rng)}, v[1] = {u(rng), u(rng), u(rng)};
    const double s = t(rng);
    for (int a = 0; a < 3; ++a) v[2][a] = v[0][a] + s * (v[1][a] - v[0][a]);
    v[2][i % 3] += 1e-12;
    ASSERT_EQ(keysOf(voxelizeMesh(oneTriangle(v[0], v[1], v[2]), kUnitGrid, 4)),
              oracle(v, 4, pairs))
        << "sliver " << i;
  }
}

TEST(HardCases, FarCoordinatesAtDepth21MatchTheOracle) {
  // Tile-local coordinates near 2^20, where a double has 2^-32 voxel resolution.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 6.0);
  const Vec3 base{1048576.0 + 0.25, 1500000.0, 2000000.0 + 0.5};
  for (int i = 0; i < 400; ++i) {
    Vec3 v[3];
    for (auto& p : v) p = {base[0] + u(rng), base[1] + u(rng), base[2] + u(rng)};
    if (i % 3 == 0) v[2][2] = v[1][2] = v[0][2] = std::round(v[0][2]);  // on a grid plane
    uint64_t pairs = 0;
    ASSERT_EQ(keysOf(voxelizeMesh(oneTriangle(v[0], v[1], v[2]), kUnitGrid, 21)),
              oracle(v, 21, pairs))
        << "triangle " << i;
  }
}

TEST(HardCases, SolidFillSkipsRaysThatCrossAnOpenMeshOddly) {
  // One triangle: every ray through it crosses once, so nothing is inside.
  // (Its computed normal has z = 0 where the exact one does not: no crossing
  // height may be infinite.)
  const TriangleMesh lone = oneTriangle({3.750712602863697, 13.638376608578426, 15.2130678671482},
                                        {11.249287397136303, 9.361623391421574, 6.1316795790077325},
                                        {8.954870898706124, 10.67022581393177, 9.832033891564798});
  VoxelizeStats stats;
  EXPECT_EQ(
      voxelizeMesh(lone, kUnitGrid, 4, VoxelMode::Conservative, Fill::Solid, &stats).voxelCount(),
      0u);
  // An open box (its top removed) has no inside either.
  TriangleMesh open = testing::box({2, 2, 2}, {12, 12, 12});
  open.triangles.erase(open.triangles.begin() + 2, open.triangles.begin() + 4);  // the z = 12 face
  EXPECT_EQ(
      voxelizeMesh(open, kUnitGrid, 4, VoxelMode::Conservative, Fill::Solid, &stats).voxelCount(),
      0u);
  EXPECT_EQ(stats.openRays, 100u);
}

TEST(HardCases, ExactModeIsTheOracle) {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 300; ++i) {
    Vec3 v[3];
    hardTriangle(rng, i, 8.0, v);
    uint64_t pairs = 0;
    EXPECT_EQ(keysOf(voxelizeMesh(oneTriangle(v[0], v[1], v[2]), kUnitGrid, 3, VoxelMode::Exact)),
              oracle(v, 3, pairs))
        << i;
  }
}

TEST(HardCases, TriangleAlongAVoxelEdgeTouchesAllFourCells) {
  // The segment x = 2, y = 3 (a voxel edge), z from 1.5 to 2.5, as a degenerate triangle.
  const VoxelSet set = voxelizeMesh(oneTriangle({2, 3, 1.5}, {2, 3, 2.5}, {2, 3, 2}), kUnitGrid, 3);
  EXPECT_EQ(set.voxelCount(), 4u * 2u);
  // A vertex exactly on a voxel corner touches the eight cells around it.
  EXPECT_EQ(voxelizeMesh(oneTriangle({4, 4, 4}, {4, 4, 4}, {4, 4, 4}), kUnitGrid, 3).voxelCount(),
            8u);
}

TEST(HardCases, SliverOfAreaOneTrillionthStillTouchesItsCells) {
  const Vec3 a{0.25, 0.25, 0.25}, b{7.75, 6.5, 5.25};
  Vec3 c{0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])};
  c[2] += 1e-12;
  const VoxelSet sliver = voxelizeMesh(oneTriangle(a, b, c), kUnitGrid, 3);
  const VoxelSet segment = voxelizeMesh(oneTriangle(a, b, b), kUnitGrid, 3);
  EXPECT_GT(segment.voxelCount(), 7u);
  const std::vector<uint64_t> sliverKeys = voxelKeys(sliver);
  for (uint64_t key : voxelKeys(segment))
    EXPECT_TRUE(std::binary_search(sliverKeys.begin(), sliverKeys.end(), key));
}

TEST(HardCases, GridBoundaryAndWholeGridTriangles) {
  // A face on the grid's outer plane x = 0 touches only the cells x = 0 inside the grid:
  // the (y, z) cells with y + z <= 8, that is 8 + 8 + 7 + 6 + 5 + 4 + 3 + 2.
  EXPECT_EQ(voxelizeMesh(oneTriangle({0, 0, 0}, {0, 8, 0}, {0, 0, 8}), kUnitGrid, 3).voxelCount(),
            43u);
  // The far plane x = 8: the cells x = 7 only.
  EXPECT_EQ(voxelizeMesh(oneTriangle({8, 0, 0}, {8, 8, 0}, {8, 0, 8}), kUnitGrid, 3).voxelCount(),
            43u);
  // A triangle far larger than the grid cuts it as its plane does.
  const VoxelSet big =
      voxelizeMesh(oneTriangle({-1e6, -1e6, 4}, {1e6, -1e6, 4}, {0, 1e6, 4}), kUnitGrid, 3);
  EXPECT_EQ(big.voxelCount(), 2u * 64u);
}

TEST(HardCases, FarFromTheOriginGivesTheSameVoxels) {
  // Millimetre detail (voxel 1/1024 m) in projected coordinates. float32 vertices
  // and whole-voxel moves are exact in double, so the voxels must be identical.
  TriangleMesh scan = testing::sphere({0.1, 0.2, 0.05}, 0.07, 30, 50);
  for (auto& v : scan.vertices)
    for (double& c : v) c = double(float(c));
  const double voxel = 1.0 / 1024;
  const WorldTransform near{{0.0, 0.0, -0.125}, voxel};
  TriangleMesh moved = scan;
  const Vec3 shift{500000.0, 5000000.0, 0.0};
  for (auto& v : moved.vertices)
    for (int a = 0; a < 3; ++a) v[a] += shift[a];
  const WorldTransform far{
      {near.origin[0] + shift[0], near.origin[1] + shift[1], near.origin[2] + shift[2]}, voxel};
  for (VoxelMode mode : {VoxelMode::Conservative, VoxelMode::Thin, VoxelMode::Sample}) {
    const VoxelSet a = voxelizeMesh(scan, near, 8, mode), b = voxelizeMesh(moved, far, 8, mode);
    EXPECT_GT(a.voxelCount(), 1000u);
    EXPECT_EQ(a, b) << modeName(mode);
  }
}

TEST(HardCases, SolidCubeOfNVoxelsHasExactlyNCubed) {
  for (double offset : {0.0, 0.5}) {  // faces on grid planes, then faces through voxel centres
    const double o = 3 + offset;
    const TriangleMesh cube = testing::box({o, o, o}, {o + 10, o + 10, o + 10});
    for (VoxelMode mode : {VoxelMode::Conservative, VoxelMode::Thin})
      EXPECT_EQ(voxelizeMesh(cube, kUnitGrid, 5, mode, Fill::Solid).voxelCount(), 1000u)
          << "offset " << offset;
  }
}

TEST(HardCases, SolidFillOfASphereMatchesItsVolume) {
  const TriangleMesh ball = testing::sphere({32.3, 31.7, 32.1}, 20, 60, 90);
  const VoxelSet solid = voxelizeMesh(ball, kUnitGrid, 6, VoxelMode::Conservative, Fill::Solid);
  const double volume =
      4.0 / 3.0 * M_PI * 20 * 20 * 20;  // bumps average out to within a few percent
  EXPECT_NEAR(double(solid.voxelCount()), volume, 0.05 * volume);
  // No holes: every voxel strictly inside a smaller ball is set.
  const auto keys = voxelKeys(solid);
  for (int x = 20; x < 44; ++x)
    for (int y = 20; y < 44; ++y)
      for (int z = 20; z < 44; ++z) {
        const double dx = x + 0.5 - 32.3, dy = y + 0.5 - 31.7, dz = z + 0.5 - 32.1;
        if (dx * dx + dy * dy + dz * dz < 17.0 * 17.0) {
          ASSERT_TRUE(std::binary_search(keys.begin(), keys.end(),
                                         mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)})));
        }
      }
}

namespace {

// Cells reachable from `start` through 6-connected steps that avoid the set.
bool reaches6Connected(const VoxelSet& set, VoxelCoord start, VoxelCoord goal) {
  const int64_t n = int64_t{1} << set.depth;
  std::vector<uint8_t> blocked(size_t(n * n * n), 0), seen(size_t(n * n * n), 0);
  for (uint64_t key : voxelKeys(set)) {
    const VoxelCoord c = mortonDecode(key);
    blocked[(c.x * n + c.y) * n + c.z] = 1;
  }
  std::deque<VoxelCoord> queue{start};
  seen[(start.x * n + start.y) * n + start.z] = 1;
  while (!queue.empty()) {
    const VoxelCoord c = queue.front();
    queue.pop_front();
    if (c == goal) return true;
    const int step[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
    for (const auto& s : step) {
      const int64_t x = c.x + s[0], y = c.y + s[1], z = c.z + s[2];
      if (x < 0 || y < 0 || z < 0 || x >= n || y >= n || z >= n) continue;
      const size_t i = size_t((x * n + y) * n + z);
      if (blocked[i] || seen[i]) continue;
      seen[i] = 1;
      queue.push_back({uint32_t(x), uint32_t(y), uint32_t(z)});
    }
  }
  return false;
}

}  // namespace

TEST(HardCases, ThinSurfacesLeaveNoGapsForSixConnectedPaths) {
  // Two triangles sharing an edge, a tilted plane that crosses the whole grid.
  TriangleMesh quad;
  quad.vertices = {{-1, -1, 3.3}, {17, -1, 9.1}, {17, 17, 12.7}, {-1, 17, 6.2}};
  quad.triangles = {{0, 1, 2}, {0, 2, 3}};
  const VoxelSet thin = voxelizeMesh(quad, kUnitGrid, 4, VoxelMode::Thin);
  EXPECT_FALSE(reaches6Connected(thin, {0, 0, 0}, {15, 15, 15}));
  EXPECT_LT(thin.voxelCount(),
            voxelizeMesh(quad, kUnitGrid, 4, VoxelMode::Conservative).voxelCount());
  // A closed bumpy sphere: the outside never reaches the centre.
  const VoxelSet shell =
      voxelizeMesh(testing::sphere({16.2, 15.9, 16.4}, 11, 24, 36), kUnitGrid, 5, VoxelMode::Thin);
  EXPECT_FALSE(reaches6Connected(shell, {0, 0, 0}, {16, 16, 16}));
}

TEST(HardCases, SampleVoxelsTouchTheirTriangle) {
  std::mt19937_64 rng(3);
  for (int i = 0; i < 200; ++i) {
    Vec3 v[3];
    hardTriangle(rng, i, 8.0, v);
    const TriangleMesh mesh = oneTriangle(v[0], v[1], v[2]);
    const auto conservative = keysOf(voxelizeMesh(mesh, kUnitGrid, 3, VoxelMode::Conservative));
    for (uint64_t key : keysOf(voxelizeMesh(mesh, kUnitGrid, 3, VoxelMode::Sample)))
      EXPECT_TRUE(std::binary_search(conservative.begin(), conservative.end(), key))
          << "triangle " << i;
  }
  // A triangle between voxel centres is missed by sampling: the documented cost of the mode.
  EXPECT_EQ(voxelizeMesh(oneTriangle({1.1, 1.1, 1.2}, {1.4, 1.1, 1.3}, {1.1, 1.4, 1.4}), kUnitGrid,
                         3, VoxelMode::Sample)
                .voxelCount(),
            0u);
}

}  // namespace svodag

namespace svodag {

namespace {

// Conservative against the oracle, triangle by triangle; the exact tests it needed.
uint64_t expectOracleVoxels(const TriangleMesh& mesh, const WorldTransform& grid, int depth,
                            const std::string& what) {
  uint64_t exactTests = 0;
  for (const auto& t : mesh.triangles) {
    Vec3 v[3];
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a)
        v[k][a] = (mesh.vertices[t[k]][a] - grid.origin[a]) / grid.voxelSize;
    Voxelizer voxelizer(kUnitGrid, depth, VoxelMode::Conservative);
    voxelizer.addInVoxelUnits(v);
    exactTests += voxelizer.stats().exactTests;
    uint64_t pairs = 0;
    EXPECT_EQ(keysOf(voxelizer.finish()), oracle(v, depth, pairs))
        << what << ": (" << v[0][0] << "," << v[0][1] << "," << v[0][2] << ") (" << v[1][0] << ","
        << v[1][1] << "," << v[1][2] << ") (" << v[2][0] << "," << v[2][1] << "," << v[2][2] << ")";
  }
  return exactTests;
}

}  // namespace

TEST(HardCases, FacesOnGridPlanesMatchTheOracleWithoutExactTests) {
  // Boxes and walls whose faces lie on grid planes, or a fraction of a voxel
  // off them, at several depths: the plane test is exact there, and the
  // projected square test too, so no pair needs the oracle's predicate.
  for (int depth : {3, 5}) {
    const double n = double(int64_t{1} << depth);
    for (double offset : {0.0, 1.0, 0.5, 0.25, 1.0 / 3}) {
      const std::string at =
          "depth " + std::to_string(depth) + ", offset " + std::to_string(offset);
      const TriangleMesh shapes[] = {
          testing::box({offset, offset, offset},
                       {n - 1 + offset / 2, n / 2 + offset, n - 2}),  // a box
          testing::box({offset, 1, 0}, {offset + 1, n - 1, n / 2}),   // a wall one voxel thick
          testing::box({2 + offset, 1, 1},
                       {2 + offset, n - 1 + offset, n - 3}),  // a wall of no thickness
          testing::box({0, 0, 0}, {n, n, n}),                 // the grid's own faces
      };
      for (const TriangleMesh& shape : shapes) {
        EXPECT_EQ(expectOracleVoxels(shape, kUnitGrid, depth, at), 0u) << at;
      }
      // A box turned in its own plane: its faces stay on grid planes, its edges leave the grid
      // lines.
      TriangleMesh slab = testing::box({1, 1, 2 + offset}, {n - 2, n - 3, 3});
      for (auto& v : slab.vertices) v = {v[0] + 0.3 * (v[1] - 1), v[1] - 0.2 * (v[0] - 1), v[2]};
      expectOracleVoxels(slab, kUnitGrid, depth, at + ", turned in its plane");
    }
  }
}

TEST(HardCases, ZeroAreaTrianglesOnGridLinesAndPlanesMatchTheOracle) {
  // Segments along voxel edges, on voxel faces and across them (repeated
  // vertices, as a fan of a polygon with repeated corners makes them).
  const TriangleMesh segments{
      {{2, 3, 1},
       {2, 3, 6.5},
       {2, 1.5, 1},
       {7.5, 3, 1},
       {4.25, 0, 4},
       {4.25, 8, 4},
       {1, 1, 5},
       {6, 4.5, 5}},
      {{0, 1, 0}, {0, 0, 1}, {2, 3, 2}, {4, 5, 4}, {6, 7, 7}, {0, 3, 3}, {1, 2, 2}, {3, 3, 3}}};
  EXPECT_EQ(expectOracleVoxels(segments, kUnitGrid, 3, "segments"), 0u);
  // Off the grid planes they still go to the oracle (and match it).
  const TriangleMesh off{{{1.1, 2.3, 0.7}, {6.2, 5.9, 3.3}}, {{0, 1, 1}}};
  EXPECT_GT(expectOracleVoxels(off, kUnitGrid, 3, "off the planes"), 0u);
}

TEST(HardCases, ASliverAlongTheGridDiagonalHasCandidatesNearItsVoxels) {
  // The diagonal with its third vertex 1e-11 off the middle: the computed
  // normal is rounding noise, and the plane bounds each column's cells only
  // loosely. The triangle clipped to each column bounds them instead.
  for (int depth : {5, 12}) {
    const double n = double(int64_t{1} << depth);
    Vec3 v[3] = {{0, 0, 0}, {n, n, n}, {n / 2, n / 2, n / 2 + 1e-11 * n}};
    Voxelizer voxelizer(kUnitGrid, depth, VoxelMode::Conservative);
    voxelizer.addInVoxelUnits(v);
    const VoxelSet set = voxelizer.finish();
    const VoxelizeStats stats = voxelizer.stats();
    EXPECT_EQ(set.voxelCount(), uint64_t(7 * n - 6))
        << depth;  // the diagonal's cells and the six more at each corner
    EXPECT_LE(stats.candidatePairs, 4 * set.voxelCount()) << depth;
    if (depth == 5) {
      uint64_t pairs = 0;
      EXPECT_EQ(keysOf(set), oracle(v, depth, pairs));
    }
  }
  // Slivers 1e-11 off lines in other directions: the same bound on candidates, the oracle's voxels.
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0.0, 32.0), t(0.05, 0.95);
  for (int i = 0; i < 200; ++i) {
    Vec3 v[3];
    v[0] = {u(rng), u(rng), u(rng)}, v[1] = {u(rng), u(rng), u(rng)};
    const double s = t(rng);
    for (int a = 0; a < 3; ++a) v[2][a] = v[0][a] + s * (v[1][a] - v[0][a]);
    v[2][i % 3] += 1e-11;
    Voxelizer voxelizer(kUnitGrid, 5, VoxelMode::Conservative);
    voxelizer.addInVoxelUnits(v);
    const std::vector<uint64_t> keys = keysOf(voxelizer.finish());
    uint64_t pairs = 0;
    ASSERT_EQ(keys, oracle(v, 5, pairs)) << "sliver " << i;
    EXPECT_LE(voxelizer.stats().candidatePairs, 4 * keys.size()) << "sliver " << i;
  }
}

}  // namespace svodag

namespace svodag {

namespace {

// Slivers 1e-11 off lines (the grid's diagonal, then lines in random
// directions), every other one 0.7 voxels off instead, so that sampling rays hit it.
std::vector<std::array<Vec3, 3>> slivers(int depth, int count) {
  const double n = double(int64_t{1} << depth);
  std::vector<std::array<Vec3, 3>> out{{{{0, 0, 0}, {n, n, n}, {n / 2, n / 2, n / 2 + 1e-11 * n}}}};
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(0.0, n), t(0.05, 0.95);
  for (int i = 0; i < count; ++i) {
    std::array<Vec3, 3> v;
    v[0] = {u(rng), u(rng), u(rng)}, v[1] = {u(rng), u(rng), u(rng)};
    const double s = t(rng);
    for (int a = 0; a < 3; ++a) v[2][a] = v[0][a] + s * (v[1][a] - v[0][a]);
    v[2][i % 3] += i % 2 == 0 ? 1e-11 * n : 0.7;
    out.push_back(v);
  }
  return out;
}

// A closed thin tetrahedron on the diagonal sliver, for solid fill.
TriangleMesh sliverTetrahedron(int depth) {
  const double n = double(int64_t{1} << depth);
  return {{{0, 0, 0},
           {n, n, n},
           {n / 2, n / 2, n / 2 + 1e-11 * n},
           {n / 2 + 2.5, n / 2 - 1.5, n / 2 + 0.7}},
          {{0, 1, 2}, {0, 3, 1}, {1, 3, 2}, {2, 3, 0}}};
}

uint64_t digest(const std::vector<uint64_t>& keys) {
  uint64_t h = 1469598103934665603ull;  // FNV-1a over the sorted keys
  for (uint64_t k : keys) h = (h ^ k) * 1099511628211ull;
  return h;
}

struct ModeCase {
  const char* name;
  VoxelMode mode;
  Fill fill;
  int depth;
};

const ModeCase kModeCases[] = {{"thin", VoxelMode::Thin, Fill::Surface, 9},
                               {"sample", VoxelMode::Sample, Fill::Surface, 9},
                               {"solid", VoxelMode::Conservative, Fill::Solid, 9},
                               {"exact", VoxelMode::Exact, Fill::Surface, 6}};

}  // namespace

TEST(HardCases, SliverVoxelsOfEveryModeAreThoseOfTheBoundingBoxLoop) {
  // Digests of the voxels each mode gave when it visited every column of the
  // bounding box (commit 2c55a57): bounding the columns by the triangle
  // changed the work, not one voxel.
  const struct {
    uint64_t voxels, digest;
  } before[] = {{21170, 3296658820929195250ull},
                {3622, 3913957331786592691ull},
                {31231, 4292953302686490601ull},
                {4949, 17449807073651963665ull}};
  for (size_t m = 0; m < std::size(kModeCases); ++m) {
    const ModeCase& mc = kModeCases[m];
    std::vector<uint64_t> all;
    for (const auto& v : slivers(mc.depth, 60)) {
      Voxelizer voxelizer(kUnitGrid, mc.depth, mc.mode, mc.fill);
      if (mc.fill == Fill::Solid) {
        const TriangleMesh tetra = sliverTetrahedron(mc.depth);
        for (const auto& t : tetra.triangles) {
          const Vec3 w[3] = {tetra.vertices[t[0]], tetra.vertices[t[1]], tetra.vertices[t[2]]};
          voxelizer.addInVoxelUnits(w);
        }
      }
      voxelizer.addInVoxelUnits(v.data());
      const std::vector<uint64_t> keys = keysOf(voxelizer.finish());
      all.push_back(keys.size());
      all.push_back(digest(keys));
    }
    uint64_t voxels = 0;
    for (size_t i = 0; i < all.size(); i += 2) voxels += all[i];
    EXPECT_EQ(voxels, before[m].voxels) << mc.name;
    EXPECT_EQ(digest(all), before[m].digest) << mc.name;
  }
}

TEST(HardCases, EveryModesCandidatesFollowTheSliversVoxels) {
  // The work of every mode (cells, columns or rays examined) within a small
  // factor of the voxels the triangle touches, where the bounding box had
  // n^2 columns: the diagonal sliver, then slivers in other directions.
  // (Off the middle along z its projection onto (x, y) has no area, and
  // solid fill skips it; along x it has.)
  for (int depth : {7, 12}) {
    const double n = double(int64_t{1} << depth);
    for (int off : {2, 0}) {
      Vec3 v[3] = {{0, 0, 0}, {n, n, n}, {n / 2, n / 2, n / 2}};
      v[2][off] += 1e-11 * n;
      Voxelizer touched(kUnitGrid, depth, VoxelMode::Conservative);
      touched.addInVoxelUnits(v);
      const uint64_t voxels = touched.finish().voxelCount();
      for (const ModeCase& mc : kModeCases) {
        Voxelizer voxelizer(kUnitGrid, depth, mc.mode, mc.fill);
        voxelizer.addInVoxelUnits(v);
        voxelizer.finish();
        ASSERT_LE(voxelizer.stats().candidatePairs, 4 * voxels)
            << mc.name << " at depth " << depth << ", off along " << off;
      }
    }
  }
  for (const auto& v : slivers(6, 200)) {
    Voxelizer touched(kUnitGrid, 6, VoxelMode::Conservative);
    touched.addInVoxelUnits(v.data());
    const uint64_t voxels = touched.finish().voxelCount();
    for (const ModeCase& mc : kModeCases) {
      Voxelizer voxelizer(kUnitGrid, 6, mc.mode, mc.fill);
      voxelizer.addInVoxelUnits(v.data());
      voxelizer.finish();
      ASSERT_LE(voxelizer.stats().candidatePairs, 4 * voxels + 8) << mc.name;
    }
  }
}

TEST(HardCases, SliversInTilesCostWhatTheyTouchThere) {
  // A tile's window cuts a sliver's bounding box in tiles the sliver never
  // reaches (8^3 tiles of 64^3 voxels here): each mode's work over all the
  // tiles follows its voxels, and the tiles' voxels together are the grid's.
  constexpr int kDepth = 9, kTile = 64, kTiles = (1 << kDepth) / kTile;
  const double n = double(1 << kDepth);
  std::vector<std::array<Vec3, 3>> shapes = slivers(kDepth, 12);
  shapes.push_back({{{0, 0, 0}, {n, n, n}, {n / 2 + 1e-11 * n, n / 2, n / 2}}});
  std::vector<ModeCase> modes(std::begin(kModeCases), std::end(kModeCases));
  modes.push_back({"conservative", VoxelMode::Conservative, Fill::Surface, kDepth});
  for (const auto& v : shapes) {
    Voxelizer touched(kUnitGrid, kDepth, VoxelMode::Conservative);
    touched.addInVoxelUnits(v.data());
    const uint64_t voxels = touched.finish().voxelCount();
    for (const ModeCase& mc : modes) {
      Voxelizer whole(kUnitGrid, kDepth, mc.mode, mc.fill);
      whole.addInVoxelUnits(v.data());
      const std::vector<uint64_t> expected = keysOf(whole.finish());
      std::vector<uint64_t> tiled;
      uint64_t candidates = 0, rows = 0;
      for (int x = 0; x < kTiles; ++x)
        for (int y = 0; y < kTiles; ++y)
          for (int z = 0; z < kTiles; ++z) {
            Voxelizer tile(kUnitGrid, kDepth, mc.mode, mc.fill);
            tile.setWindow({x * kTile, y * kTile, z * kTile},
                           {x * kTile + kTile - 1, y * kTile + kTile - 1, z * kTile + kTile - 1});
            tile.addInVoxelUnits(v.data());
            for (uint64_t key : keysOf(tile.finish())) tiled.push_back(key);
            candidates += tile.stats().candidatePairs;
            rows += tile.stats().rows;
          }
      std::sort(tiled.begin(), tiled.end());
      ASSERT_EQ(tiled, expected) << mc.name;
      // Solid fill tests each ray once in every tile along it: parity needs every crossing.
      const uint64_t along = mc.fill == Fill::Solid ? kTiles : 1;
      ASSERT_LE(candidates, along * (6 * voxels + 64)) << mc.name;
      // Rows: about one per voxel column of the sliver in each tile it reaches, not one per row of
      // every tile.
      ASSERT_LE(rows, along * (6 * voxels + 64)) << mc.name;
    }
  }
}

}  // namespace svodag
