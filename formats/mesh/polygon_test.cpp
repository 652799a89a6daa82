#include "formats/mesh/polygon.h"

#include <cmath>
#include <map>
#include <random>

#include "formats/mesh/mesh_test_support.h"
#include "formats/svdag.h"
#include "pipeline/build.h"

namespace svodag {

using namespace test;

namespace {

using Outline = std::vector<std::array<double, 2>>;

// An L whose first corner is next to the notch, so that the fan from it
// crosses the notch (the readers once covered it).
const Outline kL = {{2, 1}, {1, 1}, {1, 2}, {0, 2}, {0, 0}, {2, 0}};
// A comb: five teeth pointing up, a strongly concave outline.
Outline comb() {
  Outline o = {{0, 0}, {10, 0}};
  for (int t = 4; t >= 0; --t)
    o.insert(o.end(), {{2.0 * t + 2, 3}, {2.0 * t + 1.5, 3}, {2.0 * t + 1, 1}, {2.0 * t + 0.5, 1}});
  return o;
}

std::vector<Point3> placed(const Outline& outline, double z = 0) {
  std::vector<Point3> out;
  for (const auto& p : outline) out.push_back({p[0], p[1], z});
  return out;
}

PolygonTriangulation triangulated(const std::vector<Point3>& corners) {
  PolygonTriangulation t;
  triangulatePolygon(
      corners.size(), [&](uint64_t k) -> const Point3& { return corners[k]; }, t);
  return t;
}

std::vector<std::array<uint32_t, 3>> trianglesOf(const PolygonTriangulation& t, size_t corners) {
  if (!t.fan) return t.triangles;
  std::vector<std::array<uint32_t, 3>> fan;
  for (uint32_t k = 1; k + 1 < corners; ++k) fan.push_back({0, k, k + 1});
  return fan;
}

double signedArea(const Outline& o) {
  double a = 0;
  for (size_t k = 0; k < o.size(); ++k) {
    const auto& p = o[k];
    const auto& q = o[(k + 1) % o.size()];
    a += p[0] * q[1] - q[0] * p[1];
  }
  return a / 2;
}

bool insideTriangle(const std::array<double, 2>& p, const std::array<double, 2>& a,
                    const std::array<double, 2>& b, const std::array<double, 2>& c) {
  auto side = [&](const auto& u, const auto& v) {
    return (v[0] - u[0]) * (p[1] - u[1]) - (v[1] - u[1]) * (p[0] - u[0]);
  };
  return side(a, b) > 0 && side(b, c) > 0 && side(c, a) > 0;
}

bool insideOutline(const std::array<double, 2>& p, const Outline& o) {
  bool in = false;
  for (size_t k = 0, j = o.size() - 1; k < o.size(); j = k++)
    if ((o[k][1] > p[1]) != (o[j][1] > p[1]) &&
        p[0] < (o[j][0] - o[k][0]) * (p[1] - o[k][1]) / (o[j][1] - o[k][1]) + o[k][0])
      in = !in;
  return in;
}

// The triangles tile the outline: their areas add up to its area, each turns
// its way, and every sample point (off the grid lines) is in exactly one
// triangle when it is in the outline and in none when it is not.
void expectExactCover(const Outline& outline) {
  const auto t = triangulated(placed(outline));
  const auto triangles = trianglesOf(t, outline.size());
  EXPECT_FALSE(t.selfIntersecting || t.tooLarge || t.nonPlanar);
  ASSERT_EQ(triangles.size(), outline.size() - 2);
  double area = 0;
  for (const auto& tri : triangles) {
    const auto &a = outline[tri[0]], &b = outline[tri[1]], &c = outline[tri[2]];
    const double twice = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    EXPECT_GT(twice, 0);
    area += twice / 2;
  }
  EXPECT_DOUBLE_EQ(area, signedArea(outline));
  std::mt19937 rng(3);
  double hi[2] = {0, 0};
  for (const auto& p : outline) hi[0] = std::max(hi[0], p[0]), hi[1] = std::max(hi[1], p[1]);
  std::uniform_real_distribution<double> x(-0.5, hi[0] + 0.5), y(-0.5, hi[1] + 0.5);
  for (int s = 0; s < 20000; ++s) {
    const std::array<double, 2> p = {x(rng), y(rng)};
    int covering = 0;
    for (const auto& tri : triangles)
      covering += insideTriangle(p, outline[tri[0]], outline[tri[1]], outline[tri[2]]);
    ASSERT_EQ(covering, insideOutline(p, outline) ? 1 : 0) << p[0] << " " << p[1];
  }
}

// The voxels of one OBJ built in memory at depth 7: their count and the
// DAG's levels (the metadata, which names the input, left out).
struct Voxels {
  uint64_t count = 0;
  std::vector<uint64_t> levelChecksums;
  bool operator==(const Voxels&) const = default;
};

Voxels built(const std::string& obj, const std::string& name) {
  const std::string in = writeFile(name + ".obj", obj), out = tempPath(name + ".svdag");
  BuildOptions o;
  o.inputs = {in};
  o.output = out;
  o.depth = 7;
  buildInMemory(o);
  const SvdagFile file = SvdagFile::open(out);
  return {file.contents().voxelCount, file.contents().levelChecksums};
}

// A wall of 4x3 with a 2x1 window, as one polygon whose outline runs in
// through a cut and around the window (what exporters write for a face with
// a hole), and the same wall as triangles drawn by hand.
const std::vector<Point3> kWall = {{0, 0, 0}, {4, 0, 0}, {4, 3, 0}, {0, 3, 0}, {0, 0, 0},
                                   {1, 1, 0}, {1, 2, 0}, {3, 2, 0}, {3, 1, 0}, {1, 1, 0}};
const std::vector<std::vector<uint32_t>> kWallByHand = {{0, 1, 8}, {0, 8, 5}, {1, 2, 7}, {1, 7, 8},
                                                        {2, 3, 6}, {2, 6, 7}, {3, 0, 5}, {3, 5, 6}};

}  // namespace

TEST(Polygon, ConvexPolygonsKeepTheFan) {
  const auto square = triangulated(placed({{0, 0}, {1, 0}, {1, 1}, {0, 1}}));
  EXPECT_TRUE(square.fan);
  EXPECT_FALSE(square.nonPlanar);
  // Straight corners and repeated ones do not stop the fan.
  EXPECT_TRUE(triangulated(placed({{0, 0}, {1, 0}, {2, 0}, {2, 2}, {2, 2}, {0, 2}})).fan);
  // A concave outline whose first corner sees all the others: the fan is right.
  EXPECT_TRUE(triangulated(placed({{0, 0}, {2, 0}, {2, 1}, {1, 1}, {1, 2}, {0, 2}})).fan);
  // Wound the other way, or in another plane, the same.
  EXPECT_TRUE(triangulated({{0, 0, 0}, {0, 0, 1}, {0, 1, 1}, {0, 1, 0}}).fan);
}

TEST(Polygon, ConcaveOutlinesAreCoveredExactly) {
  expectExactCover(kL);
  expectExactCover(comb());
  // The L wound clockwise still turns its own way in its projection.
  Outline reversed(kL.rbegin(), kL.rend());
  const auto t = triangulated(placed(reversed));
  EXPECT_FALSE(t.fan);
  EXPECT_EQ(t.triangles.size(), 4u);
}

TEST(Polygon, AWallWithAHoleKeepsTheHoleOpen) {
  const auto t = triangulated(kWall);
  ASSERT_FALSE(t.fan);
  EXPECT_FALSE(t.selfIntersecting);
  double area = 0;
  for (const auto& tri : t.triangles) {
    const Point3 &a = kWall[tri[0]], &b = kWall[tri[1]], &c = kWall[tri[2]];
    area += ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])) / 2;
  }
  EXPECT_DOUBLE_EQ(area, 12.0 - 2.0);
}

TEST(Polygon, NonPlanarPolygonsAreFlaggedAndKeepTheirWholeOutline) {
  EXPECT_TRUE(triangulated({{0, 0, 0}, {1, 0, 0}, {1, 1, 0.5}, {0, 1, 0}}).nonPlanar);
  EXPECT_FALSE(triangulated({{0, 0, 0}, {1, 0, 0}, {1, 1, 1e-6}, {0, 1, 0}}).nonPlanar);
  // A square with a fifth corner raised over one side (trimesh's polygonfaces.obj): seen along
  // the normal's largest axis the raised corner lies on the square's side. Its triangle has no
  // area there but has in space, and is kept: 3 triangles whose edges are the outline's once
  // and the diagonals' twice, a surface bounded by the whole outline.
  const std::vector<Point3> raised = {
      {-500, 0, 500}, {500, 0, 500}, {500, 0, -500}, {-500, 0, -500}, {0, 500, -500}};
  const auto t = triangulated(raised);
  EXPECT_TRUE(t.nonPlanar);
  const auto triangles = trianglesOf(t, raised.size());
  ASSERT_EQ(triangles.size(), 3u);
  std::map<std::pair<uint32_t, uint32_t>, int> edges;
  for (const auto& tri : triangles)
    for (int k = 0; k < 3; ++k) ++edges[std::minmax(tri[k], tri[(k + 1) % 3])];
  for (uint32_t k = 0; k < raised.size(); ++k)
    EXPECT_EQ((edges[std::minmax(k, (k + 1) % 5)]), 1) << k;
  for (const auto& [edge, uses] : edges)
    if (edge.second - edge.first != 1 && edge != std::pair<uint32_t, uint32_t>{0, 4}) {
      EXPECT_EQ(uses, 2) << edge.first << "-" << edge.second;
    }
}

TEST(Polygon, SelfIntersectingOutlinesEndWithoutHanging) {
  // A bow tie and a pentagram have no triangulation; they are split anyway.
  EXPECT_FALSE(triangulated(placed({{0, 0}, {2, 2}, {2, 0}, {0, 2}, {-1, 1}})).tooLarge);
  Outline star;
  for (int k = 0; k < 5; ++k)
    star.push_back({std::cos(4 * M_PI * k / 5), std::sin(4 * M_PI * k / 5)});
  const auto t = triangulated(placed(star));
  EXPECT_FALSE(t.tooLarge);
  EXPECT_LE(t.triangles.size(), 3u);
}

TEST(Polygon, ConcaveFacesVoxelizeAsTheirTrianglesDrawnByHand) {
  // The L, and the wall with its window, against the same shapes as triangles.
  const std::vector<Point3> l =
      placed({{20, 10}, {10, 10}, {10, 20}, {0, 20}, {0, 0}, {20, 0}}, 0.5);
  const Voxels lAsPolygon = built(objOf(l, {{0, 1, 2, 3, 4, 5}}), "l-polygon");
  EXPECT_EQ(lAsPolygon, built(objOf(l, {{4, 5, 0}, {4, 0, 1}, {4, 1, 3}, {1, 2, 3}}), "l-by-hand"));
  // The fan from its first corner covers half the notch: 14431 voxels for the L's 12415.
  const Voxels lFan = built(objOf(l, {{0, 1, 2}, {0, 2, 3}, {0, 3, 4}, {0, 4, 5}}), "l-fan");
  EXPECT_EQ(lAsPolygon.count, 12415u);
  EXPECT_EQ(lFan.count, 14431u);
  std::vector<uint32_t> wall(kWall.size());
  for (uint32_t k = 0; k < wall.size(); ++k) wall[k] = k;
  EXPECT_EQ(built(objOf(kWall, {wall}), "wall-polygon"),
            built(objOf(kWall, kWallByHand), "wall-by-hand"));
}

}  // namespace svodag

namespace svodag {

namespace {

// K petals (P, A_i, B_i) that all touch at one centre P, the outline
// started at A_1 so that the fan from corner 0 does not cover it.
std::vector<Point3> flower(int petals) {
  std::vector<Point3> corners;
  const double pi = std::acos(-1.0);
  for (int i = 0; i < petals; ++i) {
    const double t = 2 * pi * i / petals, d = 0.8 * pi / petals;
    corners.push_back({0, 0, 0});
    corners.push_back({std::cos(t - d), std::sin(t - d), 0});
    corners.push_back({std::cos(t + d), std::sin(t + d), 0});
  }
  std::rotate(corners.begin(), corners.begin() + 1, corners.end());
  return corners;
}

}  // namespace

TEST(Polygon, CornersOnTheEarAreCountedAsWorkSoAFlowerIsBoundedToo) {
  // Every petal's ear test walked the other petals' copies of the centre
  // and skipped them uncounted: 1.2 M corners (a 40 MB OBJ) ran past 2
  // minutes under the bound; counted, it is refused in 2 s.
  const PolygonTriangulation small = triangulated(flower(500));
  EXPECT_FALSE(small.tooLarge);
  // Every corner walked past counts: 878 739 steps, of which 627 988 were counted before.
  EXPECT_EQ(small.work, 878739u);
  EXPECT_EQ(small.triangles.size(), 3u * 500 - 2);
  const PolygonTriangulation large = triangulated(flower(12000));
  EXPECT_TRUE(large.tooLarge);
  EXPECT_TRUE(large.triangles.empty());
}

}  // namespace svodag
