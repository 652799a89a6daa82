#include "pipeline/voxelize.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"

namespace svodag {

namespace {

// Every voxel of the grid through the separating-axis reference.
VoxelSet bruteForce(const TriangleMesh& mesh, int depth) {
  const int64_t n = int64_t{1} << depth;
  std::vector<uint64_t> keys;
  for (const auto& t : mesh.triangles)
    for (int64_t x = 0; x < n; ++x)
      for (int64_t y = 0; y < n; ++y)
        for (int64_t z = 0; z < n; ++z)
          if (triangleTouchesVoxel(mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]],
                                   {x, y, z}))
            keys.push_back(mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)}));
  return voxelSetFromKeys(depth, keys);
}

TriangleMesh oneTriangle(Vec3 a, Vec3 b, Vec3 c) { return {{a, b, c}, {{0, 1, 2}}}; }

const WorldTransform kUnitGrid{{0, 0, 0}, 1.0};

}  // namespace

TEST(Voxelize, MatchesTheSeparatingAxisReferenceOnRandomTriangles) {
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> coord(-1.0, 9.0);
  for (int i = 0; i < 300; ++i) {
    // Every fourth triangle snaps its vertices to the grid: ties on faces, edges and corners.
    const bool snap = i % 4 == 0;
    auto vertex = [&] {
      Vec3 v{coord(rng), coord(rng), coord(rng)};
      if (snap)
        for (double& c : v) c = std::round(c);
      return v;
    };
    const TriangleMesh mesh = oneTriangle(vertex(), vertex(), vertex());
    EXPECT_EQ(voxelizeMesh(mesh, kUnitGrid, 3), bruteForce(mesh, 3)) << "triangle " << i;
  }
}

TEST(Voxelize, AxisAlignedFaceOnAGridPlaneTouchesBothSides) {
  // z = 4 exactly: the closed cubes of layers 3 and 4 both touch it.
  const TriangleMesh mesh = oneTriangle({1, 1, 4}, {3, 1, 4}, {1, 3, 4});
  const VoxelSet set = voxelizeMesh(mesh, kUnitGrid, 3);
  EXPECT_EQ(set, bruteForce(mesh, 3));
  for (uint64_t key : voxelKeys(set)) {
    const VoxelCoord c = mortonDecode(key);
    EXPECT_TRUE(c.z == 3 || c.z == 4);
  }
  // The closed triangle x, y >= 1, x + y <= 4 touches 4 + 4 + 3 + 2 columns (px = 0..3), in 2
  // layers.
  EXPECT_EQ(set.voxelCount(), 2u * 13u);
}

TEST(Voxelize, DegenerateTrianglesStillTouchTheirVoxels) {
  const TriangleMesh point = oneTriangle({2.5, 2.5, 2.5}, {2.5, 2.5, 2.5}, {2.5, 2.5, 2.5});
  EXPECT_EQ(voxelizeMesh(point, kUnitGrid, 3).voxelCount(), 1u);
  const TriangleMesh segment = oneTriangle({0.5, 0.5, 0.5}, {6.5, 6.5, 6.5}, {3.5, 3.5, 3.5});
  const VoxelSet set = voxelizeMesh(segment, kUnitGrid, 3);
  EXPECT_EQ(set, bruteForce(segment, 3));
  // The 7 diagonal cells, and at each of the corners (k, k, k), k = 1..6, the 6 other cells meeting
  // there.
  EXPECT_EQ(set.voxelCount(), 7u + 6u * 6u);
}

TEST(Voxelize, GeometryOutsideTheGridIsClipped) {
  const TriangleMesh mesh = oneTriangle({-5, -5, 1.5}, {20, -5, 1.5}, {-5, 20, 1.5});
  const VoxelSet set = voxelizeMesh(mesh, kUnitGrid, 3);
  EXPECT_EQ(set, bruteForce(mesh, 3));
  EXPECT_EQ(set.voxelCount(), 64u);  // the whole z = 1 layer
}

TEST(Voxelize, FitGridCoversTheBounds) {
  Bounds b{{-1, 2, 3}, {3, 4, 5}};
  const WorldTransform t = fitGrid(b, 4, "mesh");
  EXPECT_EQ(t.origin, b.min);
  EXPECT_DOUBLE_EQ(t.voxelSize, 4.0 / 16.0);
  EXPECT_EQ(depthForVoxelSize(b, 0.25, "mesh"), 4);
  EXPECT_EQ(depthForVoxelSize(b, 0.26, "mesh"), 4);
  EXPECT_EQ(depthForVoxelSize(b, 0.24, "mesh"), 5);
  EXPECT_THROW(fitGrid(Bounds{{1, 1, 1}, {1, 1, 1}}, 4, "point"), Error);
  EXPECT_THROW(depthForVoxelSize(b, 1e-9, "mesh"), Error);
}

TEST(Voxelize, ScalesThatLosePrecisionAreRefusedAndNormalScalesGiveTheSameVoxels) {
  const TriangleMesh unit{{{0.1, 0.2, 0.05}, {0.9, 0.3, 0.2}, {0.4, 0.8, 0.1}, {0.35, 0.4, 0.95}},
                          {{0, 1, 2}, {0, 3, 1}, {1, 3, 2}, {2, 3, 0}}};
  auto scaled = [&](double scale) {
    TriangleMesh m = unit;
    for (auto& v : m.vertices)
      for (double& c : v) c *= scale;
    return m;
  };
  const int depth = 6;
  auto voxels = [&](const TriangleMesh& m) {
    return voxelizeMesh(m, fitGrid(meshBounds(m, "tetrahedron"), depth, "tetrahedron"), depth);
  };
  const VoxelSet reference = voxels(unit);
  EXPECT_GT(reference.voxelCount(), 1000u);
  // Powers of two scale exactly: the same mesh, so the same voxels, from near the smallest normal
  // voxel to near the largest.
  for (int exponent : {-1000, -600, -20, 20, 600, 1000})
    EXPECT_EQ(voxels(scaled(std::ldexp(1.0, exponent))), reference) << exponent;
  // 5e-308 makes the voxel size subnormal: the grid would be rounded (once 11 912 voxels where 13
  // 682 were right).
  for (double scale : {5e-308, std::ldexp(1.0, -1020), 1e-310}) {
    try {
      voxels(scaled(scale));
      ADD_FAILURE() << "scale " << scale << " was not refused";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Input);
      EXPECT_NE(std::string(e.what()).find("tetrahedron: the voxel size"), std::string::npos)
          << e.what();
      EXPECT_NE(std::string(e.what()).find("smallest normal double"), std::string::npos)
          << e.what();
    }
  }
  // Voxels finer than the doubles at the coordinates: refused too.
  TriangleMesh far = unit;
  for (auto& v : far.vertices) v[0] += 1e12;
  EXPECT_THROW(fitGrid(meshBounds(far, "far"), 21, "far"), Error);
}

TEST(Voxelize, PairsDecidedExactlyAreNeverMoreThanTheCandidates) {
  // Zero-area triangles go to the oracle directly; their pairs are candidates too.
  const TriangleMesh mesh{{{0.3, 0.4, 0.7},
                           {6.6, 7.1, 5.2},
                           {1.5, 6.5, 2.5},
                           {2.5, 1.5, 6.25},
                           {4.5, 4.5, 4.5},
                           {1.2, 2.2, 3.3}},
                          {{0, 1, 1}, {2, 3, 2}, {4, 4, 4}, {0, 1, 5}, {5, 5, 5}}};
  for (VoxelMode mode : {VoxelMode::Conservative, VoxelMode::Exact}) {
    VoxelizeStats stats;
    voxelizeMesh(mesh, kUnitGrid, 3, mode, Fill::Surface, &stats);
    EXPECT_GT(stats.exactTests, 0u) << modeName(mode);
    EXPECT_LE(stats.exactTests, stats.candidatePairs) << modeName(mode);
  }
}

}  // namespace svodag
