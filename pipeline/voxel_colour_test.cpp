// The voxel colours against a brute-force oracle (docs/colour.md): each
// triangle clipped to each voxel's closed cube by a clipper of its own, the
// colour integrated densely on the texels, and the sums' independence of
// triangle order, windows (tiles) and threads.
#include <gtest/gtest.h>

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <bit>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>

#include "core/error.h"
#include "pipeline/voxel_colour.h"
#include "pipeline/voxelize.h"

namespace svodag {

namespace {

struct ColouredMesh {
  std::vector<Triangle> triangles;  // in voxel units (the transform is the identity)
  std::vector<SurfaceColour> colours;
};

const WorldTransform kIdentity{{0, 0, 0}, 1.0};

// Random triangles in a grid of `size` voxels, of about `span` voxels each.
// Well shaped (`wellShaped`): corners at radius `span` about the centre, a
// third of a turn apart (give or take a tenth), in a random plane.
// Texture coordinates over `uvSpan` (from -0.25), that many times the texture.
ColouredMesh randomMesh(uint32_t seed, int count, double size, double span, bool textured,
                        bool wellShaped = false, double uvSpan = 1.5) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> where(0.5, size - 0.5), offset(-span, span), unit(0, 1);
  ColouredMesh mesh;
  for (int t = 0; t < count; ++t) {
    Triangle tri;
    const Vec3 centre{where(rng), where(rng), where(rng)};
    if (wellShaped) {
      const Vec3 d{offset(rng), offset(rng), offset(rng)}, e{offset(rng), offset(rng), offset(rng)};
      const Vec3 x = normalize(d), y = normalize(sub(e, scale(x, dot(e, x))));
      for (int k = 0; k < 3; ++k) {
        const double angle = 2 * M_PI * (k / 3.0 + 0.1 * (unit(rng) - 0.5));
        const Vec3 p =
            add(centre, scale(add(scale(x, std::cos(angle)), scale(y, std::sin(angle))), span));
        for (int a = 0; a < 3; ++a) tri.v[size_t(k)][a] = std::clamp(p[a], 0.0, size);
      }
    }
    for (auto& p : tri.v)
      for (int a = 0; a < 3 && !wellShaped; ++a)
        p[a] = std::clamp(centre[a] + offset(rng), 0.0, size);
    SurfaceColour c;
    c.coloured = true;
    for (auto& corner : c.corner)
      for (float& x : corner) x = float(textured ? 0.5 + 0.5 * unit(rng) : unit(rng));
    if (textured) {
      c.texture = 0;
      for (auto& uv : c.uv)
        uv = {float(unit(rng) * uvSpan - 0.25), float(unit(rng) * uvSpan - 0.25)};
    }
    mesh.triangles.push_back(tri);
    mesh.colours.push_back(c);
  }
  return mesh;
}

// A smooth texture (no period shorter than 8 texels) of 64 x 32 texels.
Texture smoothTexture() {
  const int w = 64, h = 32;
  std::vector<float> rgb(size_t(w) * h * 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < 3; ++k)
        rgb[(size_t(y) * w + size_t(x)) * 3 + size_t(k)] =
            float(0.5 + 0.25 * std::sin(2 * M_PI * (x + 3 * k) / 16.0) +
                  0.2 * std::cos(2 * M_PI * (y + 5 * k) / 8.0));
  return Texture(w, h, std::move(rgb), WrapMode::Repeat, WrapMode::Repeat);
}

// --- the oracle -------------------------------------------------------------

std::vector<Vec3> clipToCube(std::vector<Vec3> poly, const std::array<int64_t, 3>& cell) {
  for (int a = 0; a < 3; ++a)
    for (int side = 0; side < 2; ++side) {
      const double bound = double(cell[size_t(a)] + side), sign = side ? -1 : 1;
      std::vector<Vec3> out;
      for (size_t i = 0; i < poly.size(); ++i) {
        const Vec3 &p = poly[i], &q = poly[(i + 1) % poly.size()];
        const double dp = sign * (p[a] - bound), dq = sign * (q[a] - bound);
        if (dp >= 0) out.push_back(p);
        if ((dp < 0) != (dq < 0)) {
          const double t = dp / (dp - dq);
          out.push_back(add(p, scale(sub(q, p), t)));
        }
      }
      poly = out;
    }
  return poly;
}

double triangleArea(const Vec3& a, const Vec3& b, const Vec3& c) {
  return 0.5 * length(cross(sub(b, a), sub(c, a)));
}

// The colour at x of triangle t: barycentrics from areas, the texture on its texels.
std::array<double, 3> oracleColourAt(const Triangle& t, const SurfaceColour& c, const Vec3& x,
                                     const Texture* texture) {
  const double whole = triangleArea(t.v[0], t.v[1], t.v[2]);
  const double b[3] = {triangleArea(x, t.v[1], t.v[2]) / whole,
                       triangleArea(t.v[0], x, t.v[2]) / whole,
                       triangleArea(t.v[0], t.v[1], x) / whole};
  std::array<double, 3> out{};
  for (int k = 0; k < 3; ++k)
    out[size_t(k)] = b[0] * c.corner[0][size_t(k)] + b[1] * c.corner[1][size_t(k)] +
                     b[2] * c.corner[2][size_t(k)];
  if (!texture) return out;
  const double u = b[0] * c.uv[0][0] + b[1] * c.uv[1][0] + b[2] * c.uv[2][0];
  const double v = b[0] * c.uv[0][1] + b[1] * c.uv[1][1] + b[2] * c.uv[2][1];
  const LinearRgb s = texture->sample(u, v, 0);
  for (int k = 0; k < 3; ++k) out[size_t(k)] *= s[size_t(k)];
  return out;
}

struct OracleVoxel {
  double area = 0;
  std::array<double, 3> integral{};
};

// Every triangle against every cell of the grid, each piece cut into m^2
// triangles with the colour taken at their centroids.
std::map<uint64_t, OracleVoxel> oracle(const ColouredMesh& mesh, int64_t size,
                                       const Texture* texture, int m) {
  std::map<uint64_t, OracleVoxel> voxels;
  for (size_t i = 0; i < mesh.triangles.size(); ++i) {
    const Triangle& t = mesh.triangles[i];
    // The cells of the triangle's bounding box (every other cell misses it).
    int64_t lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::max<int64_t>(
          0, int64_t(std::floor(std::min({t.v[0][a], t.v[1][a], t.v[2][a]}))) - 1);
      hi[a] = std::min<int64_t>(size - 1,
                                int64_t(std::floor(std::max({t.v[0][a], t.v[1][a], t.v[2][a]}))));
    }
    for (int64_t x = lo[0]; x <= hi[0]; ++x)
      for (int64_t y = lo[1]; y <= hi[1]; ++y)
        for (int64_t z = lo[2]; z <= hi[2]; ++z) {
          const std::vector<Vec3> piece = clipToCube({t.v[0], t.v[1], t.v[2]}, {x, y, z});
          if (piece.size() < 3) continue;
          OracleVoxel& out = voxels[mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)})];
          for (size_t f = 1; f + 1 < piece.size(); ++f) {
            const Vec3 &p0 = piece[0], a = scale(sub(piece[f], p0), 1.0 / m),
                       b = scale(sub(piece[f + 1], p0), 1.0 / m);
            const double small = triangleArea(p0, add(p0, a), add(p0, b));
            for (int s = 0; s < m; ++s)
              for (int r = 0; s + r < m; ++r)
                for (int up = 0; up < (s + r + 1 < m ? 2 : 1); ++up) {
                  const double cs = s + (up ? 2.0 / 3 : 1.0 / 3), cr = r + (up ? 2.0 / 3 : 1.0 / 3);
                  const std::array<double, 3> c = oracleColourAt(
                      t, mesh.colours[i], add(p0, add(scale(a, cs), scale(b, cr))), texture);
                  out.area += small;
                  for (int k = 0; k < 3; ++k) out.integral[size_t(k)] += small * c[size_t(k)];
                }
          }
        }
  }
  return voxels;
}

// The voxelizer's sums, on `threads` shares, each share's triangles in
// `order`, the grid cut into windows of `tile` voxels per axis.
std::vector<ColourSum> voxelizerSums(const ColouredMesh& mesh, int depth,
                                     const std::vector<Texture>& textures, int threads = 1,
                                     int64_t tile = 0, uint32_t shuffle = 0) {
  std::vector<size_t> order(mesh.triangles.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  if (shuffle) std::shuffle(order.begin(), order.end(), std::mt19937(shuffle));
  const int64_t size = int64_t{1} << depth;
  if (tile == 0) tile = size;
  std::vector<ColourSum> all;
  for (int64_t x = 0; x < size; x += tile)
    for (int64_t y = 0; y < size; y += tile)
      for (int64_t z = 0; z < size; z += tile) {
        std::vector<Voxelizer> shares;
        for (int s = 0; s < threads; ++s) {
          shares.emplace_back(kIdentity, depth, VoxelMode::Conservative);
          shares.back().enableColour(textures);
          shares.back().setWindow({x, y, z}, {x + tile - 1, y + tile - 1, z + tile - 1});
        }
        for (size_t i = 0; i < order.size(); ++i) {
          const size_t t = order[i];
          shares[i % size_t(threads)].add(std::span(&mesh.triangles[t], 1),
                                          std::span(&mesh.colours[t], 1));
        }
        Voxelizer::finishTogether(shares, nullptr);
        const std::vector<ColourSum> part = Voxelizer::takeColourSumsTogether(shares);
        all.insert(all.end(), part.begin(), part.end());
      }
  std::sort(all.begin(), all.end(),
            [](const ColourSum& a, const ColourSum& b) { return a.key < b.key; });
  return all;
}

// The largest per-channel difference (in linear light) over voxels whose
// surface inside is at least `minArea` voxel^2.
double largestError(const std::vector<ColourSum>& sums,
                    const std::map<uint64_t, OracleVoxel>& expected, double minArea) {
  std::map<uint64_t, ColourSum> byKey;
  for (const ColourSum& s : sums) byKey[s.key] = s;
  double worst = 0;
  int compared = 0;
  for (const auto& [key, voxel] : expected) {
    if (voxel.area < minArea) continue;
    const auto found = byKey.find(key);
    EXPECT_NE(found, byKey.end()) << "voxel " << key << " has surface but no colour";
    if (found == byKey.end()) continue;
    const std::array<uint16_t, 3> mean = meanColour(found->second);
    for (int k = 0; k < 3; ++k)
      worst = std::max(
          worst, std::abs(mean[size_t(k)] / 65535.0 - voxel.integral[size_t(k)] / voxel.area));
    ++compared;
  }
  EXPECT_GT(compared, 20);
  return worst;
}

}  // namespace

TEST(VoxelColour, VertexColoursMatchTheOracle) {
  // Bound: each cell's part of a triangle is exact where the triangle covers
  // part of the column (its colour at the part's centroid: exact for linear
  // colour), its area exact over a whole column, its colour there at the
  // point of the middle of the cell's heights (about the part's centroid);
  // so the error is a fraction of the colour's change across a voxel. Random
  // corner colours over well-shaped triangles of radius 2.5 voxels (a colour
  // change of up to about 0.3 a voxel): 0.04 of full scale; of radius 12:
  // 0.025; on voxels with 1e-3 voxel^2 of surface or more.
  struct Case {
    double radius;
    int depth;
    double bound;
  };
  for (const Case& c : {Case{2.5, 3, 0.04}, Case{12, 6, 0.025}}) {
    const int64_t size = int64_t{1} << c.depth;
    const ColouredMesh mesh = randomMesh(7, 40, double(size), c.radius, false, true);
    const double error =
        largestError(voxelizerSums(mesh, c.depth, {}), oracle(mesh, size, nullptr, 4), 1e-3);
    EXPECT_LT(error, c.bound) << "radius " << c.radius;
  }
}

TEST(VoxelColour, TexturedColoursMatchTheOracle) {
  // Bound: one texture sample per cell (per column where the cell has the
  // whole square), read on the level whose texels are as large as a voxel's
  // step along the triangle, against the oracle's texels at 16 samples per
  // edge of each exact piece. Where a voxel spans at most about a texel (the
  // head scan's 1024^2 texture from depth 10 on): 0.03 of full scale (8 of
  // 255 in linear units) on this smooth 64 x 32 texture, triangles of radius
  // 24 voxels over up to 32 texels. With many texels in a voxel the sample
  // is the pyramid's box mean, not the piece's own mean: 0.2-0.3 at 4-20
  // texels a voxel on this texture (docs/colour.md).
  const std::vector<Texture> textures{smoothTexture()};
  const ColouredMesh mesh = randomMesh(11, 12, 64, 24, true, true, 0.5);
  const double error =
      largestError(voxelizerSums(mesh, 6, textures), oracle(mesh, 64, &textures[0], 16), 1e-3);
  EXPECT_LT(error, 0.03);
}

TEST(VoxelColour, SumsDoNotDependOnOrderTilesOrThreads) {
  const std::vector<Texture> textures{smoothTexture()};
  for (const bool textured : {false, true}) {
    const ColouredMesh mesh = randomMesh(textured ? 3 : 5, 300, 16, 3, textured);
    const std::vector<ColourSum> reference = voxelizerSums(mesh, 4, textures);
    ASSERT_GT(reference.size(), 100u);
    EXPECT_EQ(voxelizerSums(mesh, 4, textures, 3, 0, 99), reference);
    EXPECT_EQ(voxelizerSums(mesh, 4, textures, 1, 4, 5), reference);
    EXPECT_EQ(voxelizerSums(mesh, 4, textures, 2, 8, 17), reference);
  }
}

TEST(VoxelColour, TheSampleScansKeepTheirSums) {
  // Digests (colourSumsDigest) of each scan's sums, made when the colour
  // became one sample per cell of each column (before: the exact pieces,
  // whose digests these replace): any change to a voxel's sums shows; on
  // one thread and on two shares of alternate triangles in 8 windows.
  const std::string root = std::string(SVODAG_SOURCE_DIR) + "/data/colour/";
  struct Case {
    std::string mesh;
    int depth;
    size_t voxels;
    uint64_t digest;
  };
  const Case cases[] = {
      {"lee-perry-smith/LeePerrySmith.obj", 8, 185279, 0x16313d720bb46264ULL},
      // Depth 10: 3 M voxels, more than a compaction of the buckets waits for.
      {"lee-perry-smith/LeePerrySmith.ply", 10, 2972485, 0xdf23a91202ac5e8fULL},
      {"avocado/Avocado_lite.obj", 8, 130767, 0x82f2f24c4984b88bULL},
      {"avocado/Avocado_lite.ply", 8, 130767, 0x81c083c72b433b8dULL},
      {"avocado/Avocado_lite.gltf", 6, 8116, 0x13d24139880961e4ULL},
  };
  for (const Case& c : cases) {
    const WholeColouredMesh mesh = readWholeColouredMesh(root + c.mesh);
    const std::vector<Triangle>& triangles = mesh.triangles;
    const std::vector<SurfaceColour>& colours = mesh.colours;
    const std::vector<Texture> textures = readTextures(mesh.textures, SVODAG_TEXTURE_READER);
    const WorldTransform grid = fitGrid(mesh.bounds, c.depth, c.mesh);
    Voxelizer whole(grid, c.depth, VoxelMode::Conservative);
    whole.enableColour(textures);
    whole.add(triangles, colours);
    whole.finish();
    const std::vector<ColourSum> sums = whole.takeColourSums();
    EXPECT_EQ(sums.size(), c.voxels) << c.mesh;
    EXPECT_EQ(colourSumsDigest(sums), c.digest) << c.mesh;
    std::vector<ColourSum> tiled;
    const int64_t half = int64_t{1} << (c.depth - 1);
    for (int64_t x = 0; x < 2 * half; x += half)
      for (int64_t y = 0; y < 2 * half; y += half)
        for (int64_t z = 0; z < 2 * half; z += half) {
          std::vector<Voxelizer> shares;
          for (int s = 0; s < 2; ++s) {
            shares.emplace_back(grid, c.depth, VoxelMode::Conservative);
            shares.back().enableColour(textures);
            shares.back().setWindow({x, y, z}, {x + half - 1, y + half - 1, z + half - 1});
          }
          for (size_t i = 0; i < triangles.size(); ++i)
            shares[i % 2].add(std::span(&triangles[i], 1), std::span(&colours[i], 1));
          Voxelizer::finishTogether(shares, nullptr);
          const std::vector<ColourSum> tile = Voxelizer::takeColourSumsTogether(shares);
          tiled.insert(tiled.end(), tile.begin(), tile.end());
        }
    std::sort(tiled.begin(), tiled.end(),
              [](const ColourSum& a, const ColourSum& b) { return a.key < b.key; });
    EXPECT_EQ(colourSumsDigest(tiled), c.digest) << c.mesh << " in tiles";
  }
}

TEST(VoxelColour, EveryVoxelOfTheShapeHasAColour) {
  const ColouredMesh mesh = randomMesh(13, 200, 16, 3, false);
  Voxelizer v(kIdentity, 4, VoxelMode::Conservative);
  const std::vector<Texture> none;
  v.enableColour(none);
  v.add(mesh.triangles, mesh.colours);
  const std::vector<uint64_t> keys = voxelKeys(v.finish());
  const std::vector<ColourSum> sums = v.takeColourSums();
  std::vector<uint64_t> coloured;
  for (const ColourSum& s : sums) coloured.push_back(s.key);
  // The sums may reach a few more cells (a piece found by rounding where the exact test says no).
  EXPECT_TRUE(std::includes(coloured.begin(), coloured.end(), keys.begin(), keys.end()));
}

TEST(VoxelColour, ColourSumsBeyondTheMemoryShareThrow) {
  // 64 planes of a 64^3 grid fill 4096 bricks, within a 1 MiB share's 16384
  // bricks; their 262144 voxels' colour sums (32 bytes each) are 8 MiB.
  ColouredMesh mesh;
  SurfaceColour grey;
  grey.coloured = true;
  grey.corner = {LinearRgb{0.5f, 0.5f, 0.5f}, LinearRgb{0.5f, 0.5f, 0.5f},
                 LinearRgb{0.5f, 0.5f, 0.5f}};
  for (int z = 0; z < 64; ++z) {
    const double h = z + 0.5;
    mesh.triangles.push_back(Triangle{{Point3{0, 0, h}, Point3{64, 0, h}, Point3{64, 64, h}}});
    mesh.triangles.push_back(Triangle{{Point3{0, 0, h}, Point3{64, 64, h}, Point3{0, 64, h}}});
    mesh.colours.insert(mesh.colours.end(), 2, grey);
  }
  const std::vector<Texture> none;
  Voxelizer plain(kIdentity, 6, VoxelMode::Conservative);
  plain.setMemoryLimit(1 << 20);
  plain.add(mesh.triangles);
  EXPECT_EQ(plain.finish().voxelCount(), 64u * 64 * 64);
  Voxelizer coloured(kIdentity, 6, VoxelMode::Conservative);
  coloured.enableColour(none);
  coloured.setMemoryLimit(1 << 20);
  EXPECT_THROW(
      {
        coloured.add(mesh.triangles, mesh.colours);
        coloured.finish();
        coloured.takeColourSums();
      },
      MemoryShareExceeded);
}

// Adds a random piece to `sums` and the same to `expected`, summed by key.
template <class Random>
void addRandomPiece(ColourSums& sums, std::map<uint64_t, ColourSum>& expected, uint64_t key,
                    Random& random) {
  const uint64_t weight = random() % 1000 + 1;
  const std::array<uint64_t, 3> rgb = {random() % 65536, random() % 65536, random() % 65536};
  sums.add(key, weight, rgb);
  ColourSum& e = expected[key];
  e.key = key;
  e.weight += weight;
  for (int k = 0; k < 3; ++k) e.rgb[k] += weight * rgb[size_t(k)];
}

// The voxels' keys of `bricks` (brick 5 with bit 2 clear, no brick 7) in
// order, then two strays: a cell of no brick and one outside brick 5's mask.
std::vector<uint64_t> voxelKeysThenStrays(const std::vector<Brick>& bricks) {
  std::vector<uint64_t> keys;
  for (const Brick& b : bricks)
    for (int bit = 0; bit < 64; ++bit)
      if (b.mask >> bit & 1) keys.push_back(b.key << 6 | uint64_t(bit));
  keys.push_back(7 << 6 | 3);
  keys.push_back(5 << 6 | 2);
  return keys;
}

TEST(VoxelColour, SumsBesideTheVoxelsTakeADenseSlotEachAndKeepTheStrays) {
  // Two bricks of voxels; pieces in random order to voxels, to a cell of
  // neither brick and to a cell of a brick outside its mask (strays), some
  // before the index: the same sums as summed by key, in key order.
  const std::vector<Brick> bricks = {{5, 0x8000000000000f01ULL}, {9, ~uint64_t{0}}};
  std::vector<uint64_t> keys = voxelKeysThenStrays(bricks);
  const size_t voxels = keys.size() - 2;
  std::mt19937 random(3);
  std::map<uint64_t, ColourSum> expected;
  ColourSums sums(8);
  auto addPiece = [&](uint64_t key) { addRandomPiece(sums, expected, key, random); };
  addPiece(keys[0]);
  addPiece(keys.back());
  sums.index(bricks);
  // The dense sums: 32 bytes a voxel, 24 a brick (no cache, buckets or
  // sort), and the two pieces of before as strays.
  EXPECT_EQ(sums.bytes(), 32 * voxels + 24 * bricks.size() + 2 * sizeof(ColourSum));
  for (int i = 0; i < 5000; ++i) addPiece(keys[random() % keys.size()]);
  std::vector<ColourSum> want;
  for (const auto& [key, sum] : expected) want.push_back(sum);
  EXPECT_EQ(sums.takeSorted(), want);
  EXPECT_TRUE(sums.takeSorted().empty());
}

TEST(VoxelColour, TheDenseSumsAreEachVoxelsSumInTheSetsOrder) {
  // The same pieces as above, some before the index: takeDense gives one sum
  // per voxel of the bricks, in their order, the strays on voxels added in
  // and those elsewhere dropped; a voxel no piece reached has weight 0.
  const std::vector<Brick> bricks = {{5, 0x8000000000000f01ULL}, {9, 0x00ff00000000ff0fULL}};
  std::vector<uint64_t> keys = voxelKeysThenStrays(bricks);
  const size_t voxels = keys.size() - 2;
  std::mt19937 random(5);
  std::map<uint64_t, ColourSum> expected;
  ColourSums sums(8);
  auto addPiece = [&](uint64_t key) { addRandomPiece(sums, expected, key, random); };
  addPiece(keys[0]);
  addPiece(keys[voxels - 1]);
  addPiece(keys.back());
  sums.index(bricks);
  for (int i = 0; i < 300; ++i) addPiece(keys[random() % keys.size()]);
  const std::vector<VoxelSums> dense = sums.takeDense();
  ASSERT_EQ(dense.size(), voxels);
  for (size_t i = 0; i < voxels; ++i) {
    const auto found = expected.find(keys[i]);
    const ColourSum want = found == expected.end() ? ColourSum{} : found->second;
    EXPECT_EQ(dense[i].weight, want.weight) << i;
    for (int k = 0; k < 3; ++k) EXPECT_EQ(dense[i].rgb[k], want.rgb[k]) << i;
  }
  EXPECT_TRUE(sums.takeDense().empty());
}

TEST(VoxelColour, TheMeanIsTheRoundedQuotientInEveryRange) {
  // meanColour's double division against the integer one: random sums of
  // random weights, the largest colours, halves, and weights from 2^32 on
  // (the integer path).
  auto integerMean = [](uint64_t w, uint64_t x) { return uint16_t((x + w / 2) / w); };
  std::mt19937_64 random(17);
  auto check = [&](uint64_t w, uint64_t r, uint64_t g, uint64_t b) {
    const uint64_t rgb[3] = {r, g, b};
    const std::array<uint16_t, 3> mean = meanColour(w, rgb);
    for (int k = 0; k < 3; ++k)
      ASSERT_EQ(mean[size_t(k)], integerMean(w, rgb[k])) << w << " " << rgb[k];
  };
  for (int i = 0; i < 200000; ++i) {
    const uint64_t w = 1 + (random() >> (random() % 64)) % ((uint64_t{1} << 36));
    const uint64_t c = random() % 65536, q = random() % 65535;
    // Near a half: the quotient q + 1/2 and its neighbours.
    const uint64_t half = q * w + w / 2;
    check(w, c * w, half, half > 0 ? half - 1 : 0);
    check(w, std::min(65535 * w, half + 1), 65535 * w, random() % (65535 * w + 1));
  }
  for (uint64_t w : {uint64_t{1}, uint64_t{2}, uint64_t{3}, (uint64_t{1} << 32) - 1,
                     uint64_t{1} << 32, (uint64_t{1} << 36) + 1})
    for (uint64_t q : {uint64_t{0}, uint64_t{1}, uint64_t{32767}, uint64_t{65534}}) {
      check(w, q * w + w / 2, q * w + (w - 1) / 2, q * w + w - 1);
      check(w, 65535 * w, (q + 1) * w - 1, q * w);
    }
}

TEST(VoxelColour, EveryPieceFindsItsBrickAmongManyInAnyOrder) {
  // 3000 bricks (far more than the cache of recent bricks: most adds search)
  // with gaps between them; pieces to their voxels in random order, in sweeps
  // up and down the keys and in jumps between the ends: each finds its dense
  // sum (no stray: the bytes of the dense sums only); then pieces to every
  // cell between too: the same sums as summed by key.
  std::mt19937_64 random(11);
  std::vector<Brick> bricks;
  uint64_t brickKey = 0;
  size_t voxels = 0;
  for (int i = 0; i < 3000; ++i) {
    brickKey += 1 + random() % 5;
    bricks.push_back({brickKey, random() | 1});
    voxels += size_t(std::popcount(bricks.back().mask));
  }
  std::vector<uint64_t> keys;  // the voxels'
  for (const Brick& b : bricks)
    for (int bit = 0; bit < 64; ++bit)
      if (b.mask >> bit & 1) keys.push_back(b.key << 6 | uint64_t(bit));
  std::map<uint64_t, ColourSum> expected;
  ColourSums sums(12);
  sums.index(bricks);
  auto addPiece = [&](uint64_t key) { addRandomPiece(sums, expected, key, random); };
  for (int i = 0; i < 20000; ++i) addPiece(keys[random() % keys.size()]);
  for (size_t i = 0; i < keys.size(); i += 1 + random() % 200) addPiece(keys[i]);
  for (size_t i = keys.size(); i-- > 0;) {
    addPiece(keys[i]);
    i -= std::min<size_t>(i, random() % 200);
  }
  for (int i = 0; i < 2000; ++i) addPiece(i % 2 ? keys.front() : keys.back());
  EXPECT_EQ(sums.bytes(), 32 * voxels + 24 * bricks.size());
  for (int i = 0; i < 20000; ++i) addPiece(random() % ((brickKey + 2) << 6));
  std::vector<ColourSum> want;
  for (const auto& [key, sum] : expected) want.push_back(sum);
  EXPECT_EQ(sums.takeSorted(), want);
}

TEST(VoxelColour, SolidFillRefusesColour) {
  Voxelizer v(kIdentity, 4, VoxelMode::Conservative, Fill::Solid);
  const std::vector<Texture> none;
  EXPECT_THROW(v.enableColour(none), Error);
}

TEST(TextureReader, ReadsAPngThroughTheModuleAndNamesTheMtlLineOnAFault) {
  const std::string dir =
      (std::filesystem::temp_directory_path() / ("svodag-tex-" + std::to_string(::getpid())))
          .string();
  std::filesystem::create_directories(dir);
  const std::string png = dir + "/t.png";
  const uint8_t texels[2 * 2 * 3] = {255, 0, 0, 0, 255, 0, 0, 0, 255, 128, 128, 128};
  auto out = OIIO::ImageOutput::create(png);
  ASSERT_TRUE(out && out->open(png, OIIO::ImageSpec(2, 2, 3, OIIO::TypeDesc::UINT8)) &&
              out->write_image(OIIO::TypeDesc::UINT8, texels) && out->close());
  const std::vector<Texture> read =
      readTextures({TextureRef{png, "m.mtl:3"}}, SVODAG_TEXTURE_READER);
  ASSERT_EQ(read.size(), 1u);
  EXPECT_EQ(read[0].width(), 2);
  EXPECT_EQ(read[0].levelCount(), 2);
  // The top-left texel (u 0, v 1 is the top row), decoded from sRGB; the bottom right.
  EXPECT_EQ(read[0].sample(0.25, 0.75, 0), (LinearRgb{1, 0, 0}));
  EXPECT_EQ(read[0].sample(0.75, 0.25, 0),
            (LinearRgb{srgb8ToLinear(128), srgb8ToLinear(128), srgb8ToLinear(128)}));
  std::ofstream(dir + "/bad.png") << "not an image";
  try {
    readTextures({TextureRef{dir + "/bad.png", "m.mtl:7"}}, SVODAG_TEXTURE_READER);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Input);
    EXPECT_EQ(std::string(e.what()).rfind("m.mtl:7: texture " + dir + "/bad.png: ", 0), 0u)
        << e.what();
  }
  try {
    readTextures({TextureRef{png, "m.mtl:3"}}, dir + "/no-such-module.so");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Usage);
    EXPECT_NE(std::string(e.what()).find("cannot load the texture reader"), std::string::npos)
        << e.what();
  }
  std::filesystem::remove_all(dir);
}

}  // namespace svodag
