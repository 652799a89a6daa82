// Slabs (render/slab.h): every voxel of a node lies in the node's slab, the
// slabs of surfaces are thin, and rays traced with them hit exactly the
// voxels they hit without them, in fewer steps.
#include "render/slab.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>

#include "core/morton.h"
#include "core/svo.h"
#include "core/voxel_set.h"
#include "core/dag.h"
#include "core/reduce.h"
#include "render/trace.h"

namespace svodag {

namespace {

using detail::decodeSlab;
using detail::kNoSlab;
using detail::Slab;

double dot(const std::array<double, 3>& a, const std::array<double, 3>& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// Voxels within `thickness` of a surface given by its signed distance, in
// a grid of 2^depth.
template <class Distance>
std::vector<std::array<int64_t, 3>> voxelsNear(int depth, double thickness, Distance distance) {
  std::vector<std::array<int64_t, 3>> voxels;
  const int64_t size = int64_t{1} << depth;
  for (int64_t x = 0; x < size; ++x)
    for (int64_t y = 0; y < size; ++y)
      for (int64_t z = 0; z < size; ++z)
        if (std::abs(distance(double(x) + 0.5, double(y) + 0.5, double(z) + 0.5)) < thickness) voxels.push_back({x, y, z});
  return voxels;
}

Dag dagOf(int depth, const std::vector<std::array<int64_t, 3>>& voxels) {
  std::vector<uint64_t> keys;
  for (const auto& v : voxels) keys.push_back(mortonEncode({uint32_t(v[0]), uint32_t(v[1]), uint32_t(v[2])}));
  std::sort(keys.begin(), keys.end());
  return reduceToDag(buildSvo(voxelSetFromKeys(depth, keys)));
}

// The word of the header of the node at interior level `level` that holds
// voxel v (a set voxel).
uint32_t nodeWord(const DagView& dag, const std::array<int64_t, 3>& v, int level) {
  uint32_t word = 0;
  for (int l = 0; l < level; ++l) {
    const int shift = dag.depth - 1 - l;
    const int octant = int((v[0] >> shift & 1) | (v[1] >> shift & 1) << 1 | (v[2] >> shift & 1) << 2);
    const uint32_t* node = dag.interior[size_t(l)].data() + word;
    const uint32_t mask = childMaskOf(node[0]);
    EXPECT_TRUE(mask >> octant & 1);
    word = node[1 + std::popcount(mask & ((1u << octant) - 1))];
  }
  return word;
}

}  // namespace

TEST(Slab, EncodingRoundsOutwardsAndAllZeroBitsAreTheWholeCube) {
  const Slab whole = decodeSlab(kNoSlab);
  EXPECT_EQ(whole.n, (std::array<double, 3>{-1, 0, 0}));
  EXPECT_EQ(whole.lo, -1);
  EXPECT_EQ(whole.hi, 0);
  // The axes are exact normals.
  for (const std::array<double, 3>& axis : {std::array<double, 3>{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0, -1, 0}}) {
    const std::array<double, 3> n = detail::slabNormal(detail::slabNormalCode(axis));
    EXPECT_EQ(std::abs(dot(n, axis)), 1.0);
  }
  std::mt19937_64 random(31);
  std::uniform_real_distribution<double> unit(-1, 1), fraction(0, 1);
  for (int i = 0; i < 20000; ++i) {
    const uint32_t code = detail::slabNormalCode({unit(random), unit(random), unit(random)});
    const Slab cube = decodeSlab(code);
    EXPECT_NEAR(std::abs(cube.n[0]) + std::abs(cube.n[1]) + std::abs(cube.n[2]), 1.0, 1e-15);
    // Any interval inside the cube's range of n.x, and past its ends.
    double lo = cube.lo + 1.2 * fraction(random) - 0.1, hi = cube.lo + 1.2 * fraction(random) - 0.1;
    if (lo > hi) std::swap(lo, hi);
    if (hi < cube.lo || lo > cube.hi) continue;  // no n.x in the cube there
    const uint32_t bits = detail::encodeSlab(code, lo, hi);
    if (bits == kNoSlab) {  // the whole cube: no slab
      EXPECT_LE(lo, cube.lo + 1.0 / 63);
      EXPECT_GE(hi, cube.hi - 1.0 / 63);
      continue;
    }
    EXPECT_EQ(bits & 0xfff, code);
    const Slab slab = decodeSlab(bits);
    // n.x is never outside the cube's range: within it, the bounds are at
    // most a step of 1/63 (and the margin) wider at each end.
    const double innerLo = std::clamp(lo, cube.lo, cube.hi), innerHi = std::clamp(hi, cube.lo, cube.hi);
    EXPECT_LE(slab.lo, innerLo);
    EXPECT_GE(slab.hi, innerHi);
    EXPECT_GE(slab.lo, innerLo - 1.0 / 63 - 1e-6);
    EXPECT_LE(slab.hi, innerHi + 1.0 / 63 + 1e-6);
  }
  EXPECT_EQ(detail::encodeSlab(0, -1, 0), kNoSlab);
  EXPECT_EQ(detail::encodeSlab(0, 1, 0), kNoSlab);  // no interval
  EXPECT_EQ(detail::encodeSlab(0, std::nan(""), 0), kNoSlab);
}

TEST(Slab, TheLargestValueInACubeCutByASlabIsBoundedTightly) {
  std::mt19937_64 random(32);
  std::uniform_real_distribution<double> unit(-1, 1), fraction(0, 1);
  for (int i = 0; i < 300; ++i) {
    const std::array<double, 3> n = {unit(random), unit(random), unit(random)};
    const uint32_t code = detail::slabNormalCode({unit(random), unit(random), unit(random)});
    const Slab cube = decodeSlab(code);
    const double lo = cube.lo + 0.8 * fraction(random), hi = std::min(cube.hi, lo + 0.3 * fraction(random) + 0.02);
    const Slab slab = decodeSlab(detail::encodeSlab(code, lo, hi));
    const double bound = detail::largestInSlab(n, slab);
    // The exact largest value, at a corner of the cut cube: a corner of the
    // cube between the planes, or where an edge of the cube meets a plane.
    double largest = -1e300;
    for (int corner = 0; corner < 8; ++corner) {
      const std::array<double, 3> y = {double(corner & 1), double(corner >> 1 & 1), double(corner >> 2 & 1)};
      const double m = dot(slab.n, y);
      if (m >= slab.lo && m <= slab.hi) largest = std::max(largest, dot(n, y));
      for (int a = 0; a < 3; ++a) {  // the edge from this corner along axis a
        if (corner >> a & 1 || slab.n[size_t(a)] == 0) continue;
        for (double plane : {slab.lo, slab.hi}) {
          const double s = (plane - m) / slab.n[size_t(a)];
          if (s < 0 || s > 1) continue;
          std::array<double, 3> p = y;
          p[size_t(a)] = s;
          largest = std::max(largest, dot(n, p));
        }
      }
    }
    ASSERT_GT(largest, -1e300) << i;  // the slab meets the cube
    EXPECT_NEAR(bound, largest, 1e-12) << i;
    // And no point of the cut cube lies above it.
    for (int k = 0; k < 2000; ++k) {
      const std::array<double, 3> y = {fraction(random), fraction(random), fraction(random)};
      const double m = dot(slab.n, y);
      if (m >= slab.lo && m <= slab.hi) {
        EXPECT_LE(dot(n, y), bound + 1e-12) << i;
      }
    }
  }
}

TEST(Slab, EveryVoxelLiesInTheSlabOfEveryNodeThatHoldsItAndSurfacesGetThinSlabs) {
  const int depth = 7;
  const double c = 64;
  struct Shape {
    const char* name;
    std::vector<std::array<int64_t, 3>> voxels;
    bool surface;
  };
  std::mt19937_64 random(33);
  std::uniform_int_distribution<int64_t> coordinate(0, 127);
  std::vector<std::array<int64_t, 3>> scattered;
  for (int i = 0; i < 3000; ++i) scattered.push_back({coordinate(random), coordinate(random), coordinate(random)});
  const std::vector<Shape> shapes = {
      {"tilted plane", voxelsNear(depth, 0.9, [](double x, double y, double z) { return (0.3 * x + 0.5 * y + 0.81 * z - 70) / 1.0; }), true},
      {"sphere", voxelsNear(depth, 0.9, [&](double x, double y, double z) { return std::hypot(x - c, y - c, z - c) - 50; }), true},
      {"scattered", scattered, false},
  };
  for (const Shape& shape : shapes) {
    const Dag dag = dagOf(depth, shape.voxels);
    const DagView view = dag.view();
    const std::vector<std::vector<uint32_t>> slabs = detail::nodeSlabs(view);
    int thin = 0, nodes = 0;
    for (int level = 1; level <= depth - 3; ++level) {
      const int64_t size = int64_t{1} << (depth - level);
      for (const auto& v : shape.voxels) {
        const std::array<int64_t, 3> corner = {v[0] & -size, v[1] & -size, v[2] & -size};
        const Slab slab = decodeSlab(slabs[size_t(level)][nodeWord(view, v, level)]);
        // The voxel's cube, in the node's units: its extreme corners along n.
        double least = 0, most = 0;
        for (int a = 0; a < 3; ++a) {
          const double lower = double(v[size_t(a)] - corner[size_t(a)]) / double(size), upper = lower + 1.0 / double(size);
          least += slab.n[size_t(a)] * (slab.n[size_t(a)] > 0 ? lower : upper);
          most += slab.n[size_t(a)] * (slab.n[size_t(a)] > 0 ? upper : lower);
        }
        ASSERT_GE(least, slab.lo - 1e-12) << shape.name << " size " << size;
        ASSERT_LE(most, slab.hi + 1e-12) << shape.name << " size " << size;
      }
      if (size < 16 || size > 32) continue;
      // Thin: less than 0.4 of the node's width between the planes (every
      // node of the level, once however often it occurs).
      const std::span<const uint32_t> words = view.interior[size_t(level)];
      for (size_t w = 0; w < words.size(); w += 1 + size_t(std::popcount(childMaskOf(words[w])))) {
        const Slab slab = decodeSlab(slabs[size_t(level)][w]);
        ++nodes;
        thin += (slab.hi - slab.lo) / std::sqrt(dot(slab.n, slab.n)) < 0.4;
      }
    }
    if (shape.surface) {
      EXPECT_GT(thin, nodes * 17 / 20) << shape.name;  // about 90% on both
    }
  }
}

TEST(Slab, RaysHitTheSameVoxelsWithTheTracingLayoutsSlabsInFewerSteps) {
  // A sphere and a tilted plane, and rays that graze them: aimed at points
  // just off the surface, along it.
  const int depth = 8;
  const double c = 128;
  auto sphere = [&](double x, double y, double z) { return std::hypot(x - c, y - c, z - c) - 90; };
  std::vector<std::array<int64_t, 3>> voxels = voxelsNear(depth, 0.9, sphere);
  for (const auto& v : voxelsNear(depth, 0.9, [](double x, double y, double z) { return 0.2 * x - 0.6 * y + 0.77 * z - 10; }))
    voxels.push_back(v);
  std::sort(voxels.begin(), voxels.end());
  voxels.erase(std::unique(voxels.begin(), voxels.end()), voxels.end());
  const Dag dag = dagOf(depth, voxels);
  const auto inPlace = makeDagTracer(dag.view());
  const auto tracing = makeDagTracer(dag.view(), DagLayout::Tracing, 1);
  const auto wide = makeDagTracer(dag.view(), DagLayout::Tracing);
  std::mt19937_64 random(34);
  std::uniform_real_distribution<double> unit(-1, 1);
  uint64_t plainSteps = 0, slabSteps = 0;
  int hits = 0;
  for (int batch = 0; batch < 40; ++batch) {
    // A tangent point of the sphere, a direction along the surface there,
    // and rays passing it at up to a few voxels' distance.
    std::array<double, 3> normal = {unit(random), unit(random), unit(random)};
    const double length = std::sqrt(dot(normal, normal));
    for (double& x : normal) x /= length;
    std::array<double, 3> along = {normal[1], -normal[0], 0};
    if (batch % 3 == 0) along = {0, normal[2], -normal[1]};
    std::vector<std::array<double, 3>> origins, directions;
    for (int i = 0; i < 64; ++i) {
      const double off = 90 + 4 * unit(random);
      std::array<double, 3> o, d;
      for (int a = 0; a < 3; ++a) {
        const double p = c + off * normal[size_t(a)];
        d[size_t(a)] = along[size_t(a)] + 0.05 * unit(random);
        o[size_t(a)] = p - 200 * d[size_t(a)];
      }
      if (i % 8 == 0) d[size_t(i / 8 % 3)] = 0;  // some parallel to an axis
      origins.push_back(o), directions.push_back(d);
    }
    const RayBatch rays(origins, directions);
    std::vector<RayHit> together(rays.size()), scalar(rays.size());
    wide->traceMany(rays, kNoLimit, 0, 0, together);
    tracing->traceMany(rays, kNoLimit, 0, 0, scalar);
    for (size_t i = 0; i < rays.size(); ++i) {
      const RayHit plain = inPlace->trace(origins[i], directions[i]);
      const RayHit slabbed = tracing->trace(origins[i], directions[i]);
      for (const RayHit* h : std::initializer_list<const RayHit*>{&slabbed, &together[i], &scalar[i]}) {
        ASSERT_EQ(h->hit, plain.hit) << batch << " " << i;
        ASSERT_EQ(h->t, plain.t) << batch << " " << i;
        ASSERT_EQ(h->voxel, plain.voxel) << batch << " " << i;
        ASSERT_EQ(h->axis, plain.axis) << batch << " " << i;
        ASSERT_EQ(h->normalSign, plain.normalSign) << batch << " " << i;
      }
      ASSERT_EQ(together[i].steps, scalar[i].steps) << batch << " " << i;  // the vector lanes walk as the scalar walk does
      EXPECT_LE(slabbed.steps, plain.steps) << batch << " " << i;
      plainSteps += plain.steps, slabSteps += slabbed.steps;
      hits += plain.hit;
    }
  }
  EXPECT_GT(hits, 500);
  EXPECT_LT(hits, 2400);
  EXPECT_LT(double(slabSteps), 0.7 * double(plainSteps));
}

}  // namespace svodag
