// Rays through a voxelized cube: every ray that must hit does, at the right
// voxel, face and distance, including rays along axes, along voxel faces
// and edges, from inside the grid and at 45 degrees; and pictures.
#include "render/trace.h"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <filesystem>
#include <memory>
#include <random>

#include "core/error.h"
#include "core/morton.h"
#include "core/voxel_set.h"
#include "core/reduce.h"
#include "core/svo.h"
#include "render/render.h"
#include "formats/encodings.h"

namespace svodag {

namespace {

// A solid cube of voxels [lo, hi) in a grid of 2^depth.
Dag cubeDag(int depth, int64_t lo, int64_t hi) {
  std::vector<uint64_t> keys;
  for (int64_t x = lo; x < hi; ++x)
    for (int64_t y = lo; y < hi; ++y)
      for (int64_t z = lo; z < hi; ++z) keys.push_back(mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)}));
  return reduceToDag(buildSvo(voxelSetFromKeys(depth, keys)));
}

// Scattered voxels and a few solid lumps in a 32^3 grid.
struct Scattered {
  std::vector<std::array<int64_t, 3>> voxels;
  VoxelSet set;
};
Scattered scatteredVoxels(std::mt19937_64& random) {
  std::uniform_int_distribution<int> coordinate(0, 31);
  Scattered out;
  std::vector<uint64_t> keys;
  auto add = [&](int64_t x, int64_t y, int64_t z) {
    out.voxels.push_back({x, y, z});
    keys.push_back(mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)}));
  };
  for (int i = 0; i < 60; ++i) add(coordinate(random), coordinate(random), coordinate(random));
  for (int x = 20; x < 26; ++x)
    for (int y = 3; y < 9; ++y)
      for (int z = 10; z < 13; ++z) add(x, y, z);
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  out.set = voxelSetFromKeys(5, keys);
  return out;
}

}  // namespace

TEST(Trace, AxisAlignedRaysHitTheCubeFaceEverywhere) {
  const Dag dag = cubeDag(6, 16, 48);
  const DagView view = dag.view();
  // Along -z from above, through every voxel centre, voxel face and voxel
  // edge over the cube's top face (x, y in [16, 48), steps of 1/2; a ray on
  // a plane x = k belongs to the cells [k, k+1), so x = 48 is outside).
  for (int i = 32; i < 96; ++i)
    for (int j = 32; j < 96; ++j) {
      const double x = i / 2.0, y = j / 2.0;
      const RayHit h = traceRay(view, {x, y, 100.0}, {0, 0, -1});
      ASSERT_TRUE(h.hit) << x << "," << y;
      EXPECT_EQ(h.voxel[2], 47);
      EXPECT_EQ(h.axis, 2);
      EXPECT_EQ(h.normalSign, 1);
      EXPECT_DOUBLE_EQ(h.t, 100.0 - 48.0);
      EXPECT_FALSE(std::isnan(h.t));
    }
  // Just outside the cube: a miss. Along +x from the far side.
  EXPECT_FALSE(traceRay(view, {15.999, 30, 100}, {0, 0, -1}).hit);
  EXPECT_FALSE(traceRay(view, {30, 48.001, 100}, {0, 0, -1}).hit);
  EXPECT_FALSE(traceRay(view, {30, 48, 100}, {0, 0, -1}).hit);
  EXPECT_TRUE(traceRay(view, {30, 16, 100}, {0, 0, -1}).hit);
  const RayHit side = traceRay(view, {-5, 20.5, 47.5}, {1, 0, 0});
  ASSERT_TRUE(side.hit);
  EXPECT_EQ(side.voxel[0], 16);
  EXPECT_EQ(side.normalSign, -1);
}

TEST(Trace, DiagonalRaysAndRaysFromInside) {
  const Dag dag = cubeDag(7, 40, 88);
  const DagView view = dag.view();
  // 45 degrees in the xz plane and through the cube's corner diagonal.
  for (int k = 0; k < 200; ++k) {
    const double s = 40 + 48.0 * k / 200;
    // Meets the top face z = 88 at x = s + 12: inside it for s < 76, past
    // its edge after.
    const RayHit a = traceRay(view, {s - 100, 60, 200}, {1, 0, -1});
    ASSERT_EQ(a.hit, s < 76) << s;
    if (a.hit) {
      EXPECT_EQ(a.voxel[2], 87);
    }
    const RayHit b = traceRay(view, {s - 128, s - 128, s - 128}, {1, 1, 1});
    ASSERT_TRUE(b.hit) << s;
    EXPECT_EQ(b.voxel, (std::array<int64_t, 3>{40, 40, 40}));
  }
  // From inside a set voxel: hit at once, no face.
  const RayHit inside = traceRay(view, {50.5, 50.5, 50.5}, {0.3, -0.2, 1});
  EXPECT_TRUE(inside.hit);
  EXPECT_EQ(inside.t, 0);
  EXPECT_EQ(inside.normalSign, 0);
  // Away from the cube from inside the grid, and along a grid edge: misses.
  EXPECT_FALSE(traceRay(view, {10, 10, 10}, {-1, 0, 0}).hit);
  EXPECT_FALSE(traceRay(view, {0, 0, -5}, {0, 0, 1}).hit);
  EXPECT_FALSE(traceRay(view, {-1, -1, -1}, {-1, 0, 0}).hit);
}

// The first voxel on a ray by brute force: the least entry time into any set
// voxel's closed cube (slabs), for rays in general position.
double bruteForceEntry(const std::vector<std::array<int64_t, 3>>& voxels, const std::array<double, 3>& o,
                       const std::array<double, 3>& d) {
  double best = INFINITY;
  for (const auto& v : voxels) {
    double t0 = 0, t1 = INFINITY;
    for (int a = 0; a < 3; ++a) {
      double lo = (double(v[a]) - o[a]) / d[a], hi = (double(v[a] + 1) - o[a]) / d[a];
      if (lo > hi) std::swap(lo, hi);
      t0 = std::max(t0, lo), t1 = std::min(t1, hi);
    }
    if (t0 <= t1) best = std::min(best, t0);
  }
  return best;
}

TEST(Trace, EveryTracerFindsTheExactBoxOfTheSetVoxels) {
  // Small clusters anywhere in a 2^9 grid, where the coarse clipping box
  // (cubes of 4 voxels here) is larger: the box must be exact to the voxel.
  std::mt19937_64 random(777);
  for (int trial = 0; trial < 40; ++trial) {
    const int depth = 9;
    std::uniform_int_distribution<int64_t> corner(0, (int64_t{1} << depth) - 40), offset(0, 39);
    const std::array<int64_t, 3> base = {corner(random), corner(random), corner(random)};
    VoxelBox expected{{INT64_MAX, INT64_MAX, INT64_MAX}, {INT64_MIN, INT64_MIN, INT64_MIN}};
    std::vector<uint64_t> keys;
    for (int i = 0, n = 1 + trial % 7 * 5; i < n; ++i) {
      std::array<int64_t, 3> v;
      for (int a = 0; a < 3; ++a) v[a] = base[a] + (trial < 5 ? 0 : offset(random));
      for (int a = 0; a < 3; ++a) expected.lo[a] = std::min(expected.lo[a], v[a]), expected.hi[a] = std::max(expected.hi[a], v[a] + 1);
      keys.push_back(mortonEncode({uint32_t(v[0]), uint32_t(v[1]), uint32_t(v[2])}));
    }
    std::sort(keys.begin(), keys.end());
    keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
    const Svo svo = buildSvo(voxelSetFromKeys(depth, keys));
    const Dag dag = reduceToDag(svo);
    std::vector<std::vector<uint8_t>> encoded = {encodePointerSvo(svo), encodeMaskPointerSvo(svo), encodeBreadthFirstSvo(svo),
                                                 encodeMaskPointerDag(dag.view())};
    std::vector<std::unique_ptr<Tracer>> tracers;
    tracers.push_back(makeDagTracer(dag.view()));
    tracers.push_back(makeDagTracer(dag.view(), DagLayout::Tracing));
    tracers.push_back(makeEncodedTracer(Encoding::PointerSvo, encoded[0], depth));
    tracers.push_back(makeEncodedTracer(Encoding::MaskPointerSvo, encoded[1], depth));
    tracers.push_back(makeEncodedTracer(Encoding::BreadthFirstSvo, encoded[2], depth));
    tracers.push_back(makeEncodedTracer(Encoding::MaskPointerDag, encoded[3], depth));
    for (size_t t = 0; t < tracers.size(); ++t) {
      EXPECT_EQ(tracers[t]->occupied().lo, expected.lo) << "trial " << trial << " tracer " << t;
      EXPECT_EQ(tracers[t]->occupied().hi, expected.hi) << "trial " << trial << " tracer " << t;
    }
  }
}

TEST(Trace, AgreesWithBruteForceAndEveryEncodingOnRandomRays) {
  // Rays from outside and from inside, in every direction.
  std::mt19937_64 random(12345);
  const Scattered scattered = scatteredVoxels(random);
  const std::vector<std::array<int64_t, 3>>& voxels = scattered.voxels;
  const Svo svo = buildSvo(scattered.set);
  const Dag dag = reduceToDag(svo);
  const DagView view = dag.view();
  std::vector<std::vector<uint8_t>> encoded;
  std::vector<std::unique_ptr<Tracer>> tracers;
  tracers.push_back(makeDagTracer(view));
  tracers.push_back(makeDagTracer(view, DagLayout::Tracing));
  encoded.push_back(encodePointerSvo(svo));
  tracers.push_back(makeEncodedTracer(Encoding::PointerSvo, encoded.back(), 5));
  encoded.push_back(encodeMaskPointerSvo(svo));
  tracers.push_back(makeEncodedTracer(Encoding::MaskPointerSvo, encoded.back(), 5));
  encoded.push_back(encodeBreadthFirstSvo(svo));
  tracers.push_back(makeEncodedTracer(Encoding::BreadthFirstSvo, encoded.back(), 5));
  encoded.push_back(encodeMaskPointerDag(view));
  tracers.push_back(makeEncodedTracer(Encoding::MaskPointerDag, encoded.back(), 5));
  std::uniform_real_distribution<double> position(-20, 52), unit(-1, 1);
  int hits = 0;
  for (int i = 0; i < 20000; ++i) {
    const std::array<double, 3> o = {position(random), position(random), position(random)};
    std::array<double, 3> d = {unit(random), unit(random), unit(random)};
    if (i % 2 == 0) {  // half of them aimed near a set voxel
      const auto& v = voxels[size_t(random() % voxels.size())];
      for (int a = 0; a < 3; ++a) d[a] = double(v[a]) + 0.5 + 0.8 * unit(random) - o[a];
    }
    const double expected = bruteForceEntry(voxels, o, d);
    const RayHit h = traceRay(view, o, d);
    ASSERT_EQ(h.hit, std::isfinite(expected)) << i;
    if (h.hit) {
      ++hits;
      ASSERT_NEAR(h.t, expected, 1e-9) << i;
      // The point of entry lies on the voxel's closed cube.
      for (int a = 0; a < 3; ++a) {
        const double p = o[a] + d[a] * h.t;
        EXPECT_GE(p, double(h.voxel[a]) - 1e-9);
        EXPECT_LE(p, double(h.voxel[a] + 1) + 1e-9);
      }
    }
    for (size_t k = 0; k < tracers.size(); ++k) {
      const RayHit e = tracers[k]->trace(o, d);
      ASSERT_EQ(e.hit, h.hit);
      ASSERT_EQ(e.t, h.t);
      ASSERT_EQ(e.voxel, h.voxel);
      ASSERT_EQ(e.axis, h.axis);
      // The same walk, step for step; the tracing layout's slabs only
      // ever save steps.
      if (k == 1)
        ASSERT_LE(e.steps, h.steps);
      else
        ASSERT_EQ(e.steps, h.steps);
    }
    // A limit short of the hit makes it a miss; at the hit it still hits.
    if (h.hit && h.t > 0) {
      EXPECT_FALSE(traceRay(view, o, d, h.t * 0.999).hit);
      EXPECT_TRUE(traceRay(view, o, d, h.t).hit);
    }
  }
  EXPECT_GT(hits, 8000);
  // The breadth-first tracer pays for its rank index; the others trace
  // their bytes as they are.
  EXPECT_EQ(tracers[2]->bytes(), encoded[0].size());
  EXPECT_GT(tracers[4]->bytes(), encoded[2].size());
}

TEST(Trace, ManyRaysAtOnceGetTheHitsOfOneAtATime) {
  // traceMany interleaves up to four walks, or steps them in vector lanes;
  // each ray must come out as trace() gives it: hit, distance, voxel, face
  // and steps. Batches share a limit, a cone and a start, and most share
  // an origin; some rays have zero components (walked alone), random
  // starts land inside voxels (traced again), and narrow bundles start near
  // the voxels they aim at, most of their rays in a node deep down that the
  // batch shares. Other batches start each ray from its own origin just off
  // a voxel's face, as shadow and AO rays leave a beam's hits, some of them
  // all in one direction (the sun's).
  std::mt19937_64 random(777);
  const Scattered scattered = scatteredVoxels(random);
  const Dag dag = reduceToDag(buildSvo(scattered.set));
  std::uniform_real_distribution<double> position(-20, 52), unit(-1, 1), start(0, 40);
  // ways 0 is the tracer's own choice: for the tracing layout, on a
  // processor with AVX2, four walks in the lanes of vector registers.
  for (DagLayout layout : {DagLayout::InPlace, DagLayout::Tracing})
    for (int ways = 0; ways <= 4; ++ways) {
      const auto tracer = makeDagTracer(dag.view(), layout, ways);
      // The tracing layout's slabs cut some rays short from the root but
      // not from a shared start below them: there the batch's steps are
      // those of the scalar walk taking the batch one ray at a time.
      const auto oneAtATime = makeDagTracer(dag.view(), layout, 1);
      int hits = 0, parallel = 0, ownOriginHits = 0;
      uint64_t stepsSaved = 0, ownOriginStepsSaved = 0;
      for (int batch = 0; batch < 300; ++batch) {
        std::array<double, 3> o = {position(random), position(random), position(random)};
        if (batch % 4 == 2)
          for (double& x : o) x = std::round(x);  // on planes of the grid: the start's tie rule decides
        const double tMax = batch % 5 == 0 ? 10 + start(random) : kNoLimit;
        const double cone = batch % 7 == 0 ? 0.05 : 0;
        const double randomStart = batch % 3 == 0 ? start(random) : 0;
        double beamStart = 0;
        std::vector<std::array<double, 3>> directions(size_t(1 + random() % 70));
        const bool beam = batch % 2 == 1;
        if (beam) {
          // A narrow bundle aimed at a voxel, starting a few voxels short of
          // it: most rays begin in a shared node deep down.
          const auto& v = scattered.voxels[size_t(random() % scattered.voxels.size())];
          std::array<double, 3> centre;
          for (int a = 0; a < 3; ++a) centre[a] = double(v[a]) + 0.5 - o[a];
          const double length = std::sqrt(centre[0] * centre[0] + centre[1] * centre[1] + centre[2] * centre[2]);
          for (auto& d : directions)
            for (int a = 0; a < 3; ++a) d[a] = centre[a] / length + 0.01 * unit(random);
          beamStart = std::max(0.0, length - 3 * std::abs(unit(random)) - 1);
        }
        for (auto& d : directions) {
          const auto& v = scattered.voxels[size_t(random() % scattered.voxels.size())];
          if (!beam)
            for (int a = 0; a < 3; ++a) d[a] = random() % 2 ? double(v[a]) + 0.5 + 0.8 * unit(random) - o[a] : unit(random);
          if (!beam && random() % 6 == 0)  // a diagonal: its plane times tie at every corner it passes
            for (int a = 0; a < 3; ++a) d[a] = random() % 2 ? 1 : -1;
          if (random() % 8 == 0) d[random() % 3] = 0, ++parallel;
        }
        const double tMin = beam ? beamStart : randomStart;
        std::vector<std::array<double, 3>> origins{o};
        if (batch % 6 == 4) {
          origins.resize(directions.size());
          // Half the batches from the block of voxels (they share a node),
          // half from anywhere.
          const bool block = batch % 12 == 10;
          for (auto& from : origins) {
            const auto& v = block ? scattered.voxels[60 + size_t(random() % 108)] : scattered.voxels[size_t(random() % scattered.voxels.size())];
            const int axis = int(random() % 3), side = int(random() % 2);
            for (int a = 0; a < 3; ++a) from[a] = double(v[a]) + 0.5 + 0.49 * unit(random);
            from[axis] = double(v[axis] + side) + (side ? 1 : -1) * (random() % 3 == 0 ? 0.0 : 1e-4);  // on the face: its tie rule
          }
          if (batch % 12 == 4) directions.resize(1);
        }
        const RayBatch rays(origins, directions);
        std::vector<RayHit> found(rays.size());
        tracer->traceMany(rays, tMax, cone, tMin, found);
        std::vector<RayHit> scalar(rays.size());
        oneAtATime->traceMany(rays, tMax, cone, tMin, scalar);
        for (size_t i = 0; i < rays.size(); ++i) {
          ASSERT_EQ(found[i].steps, scalar[i].steps) << batch << " " << i;
          const RayHit e = tracer->trace(rays.origin(i), rays.direction(i), tMax, cone, tMin);
          ASSERT_EQ(found[i].hit, e.hit) << batch << " " << i;
          ASSERT_EQ(found[i].t, e.t);
          ASSERT_EQ(found[i].voxel, e.voxel);
          ASSERT_EQ(found[i].cubeSize, e.cubeSize);
          ASSERT_EQ(found[i].axis, e.axis);
          ASSERT_EQ(found[i].normalSign, e.normalSign);
          hits += e.hit;
          if (origins.size() > 1) ownOriginHits += e.hit;
          if (layout == DagLayout::Tracing) continue;
          ASSERT_LE(found[i].steps, e.steps);  // fewer where the batch's shared start saves the way down
          stepsSaved += e.steps - found[i].steps;
          if (origins.size() > 1) ownOriginStepsSaved += e.steps - found[i].steps;
        }
      }
      EXPECT_GT(hits, 500);
      EXPECT_GT(parallel, 500);
      if (layout == DagLayout::Tracing) continue;
      EXPECT_GT(stepsSaved, 100u);  // the shared start is taken
      EXPECT_GT(ownOriginHits, 50);
      EXPECT_GT(ownOriginStepsSaved, 10u);  // also by rays from their own origins
    }
  EXPECT_THROW(makeDagTracer(dag.view(), DagLayout::InPlace, 5), Error);
}

TEST(Trace, BeamStartsAreTheSameInVectorLanesAndBoundEveryRayOfTheBeam) {
  // Pyramids from random eyes through random small squares of directions:
  // the tracer's own choice (on AVX2, a node's children tested in vector
  // lanes) gives the scalar bound to the bit, and no ray through the
  // pyramid hits nearer than it.
  std::mt19937_64 random(4242);
  const Scattered scattered = scatteredVoxels(random);
  const Dag dag = reduceToDag(buildSvo(scattered.set));
  std::uniform_real_distribution<double> position(-40, 72), unit(-1, 1), width(0.001, 0.3), part(0, 1);
  for (DagLayout layout : {DagLayout::InPlace, DagLayout::Tracing}) {
    const auto lanes = makeDagTracer(dag.view(), layout, 0), scalar = makeDagTracer(dag.view(), layout, 1);
    int bounded = 0, empty = 0;
    for (int beam = 0; beam < 3000; ++beam) {
      const std::array<double, 3> eye = {position(random), position(random), position(random)};
      const auto& v = scattered.voxels[size_t(random() % scattered.voxels.size())];
      std::array<double, 3> forward, right, up;
      for (int a = 0; a < 3; ++a) forward[a] = double(v[a]) + 0.5 + 3 * unit(random) - eye[a];
      for (int a = 0; a < 3; ++a) right[a] = unit(random), up[a] = unit(random);
      const double w = width(random);
      std::array<std::array<double, 3>, 4> corners;
      const double su[4] = {-1, 1, 1, -1}, sv[4] = {-1, -1, 1, 1};
      for (int k = 0; k < 4; ++k)
        for (int a = 0; a < 3; ++a) corners[size_t(k)][a] = forward[a] + w * (su[k] * right[a] + sv[k] * up[a]);
      for (auto& c : corners) {
        const double length = std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
        for (double& x : c) x /= length;
      }
      const int64_t cell = int64_t{1} << (random() % 4);
      const double tLanes = lanes->beamStart(eye, corners, cell), tScalar = scalar->beamStart(eye, corners, cell);
      ASSERT_EQ(std::bit_cast<uint64_t>(tLanes), std::bit_cast<uint64_t>(tScalar)) << beam;
      if (tScalar == kNoLimit) {
        ++empty;
        continue;
      }
      ++bounded;
      // Rays through the pyramid (blends of its corners) hit no nearer.
      for (int r = 0; r < 8; ++r) {
        const double a = part(random), b = part(random);
        std::array<double, 3> d;
        for (int k = 0; k < 3; ++k)
          d[k] = (1 - b) * ((1 - a) * corners[0][k] + a * corners[1][k]) + b * ((1 - a) * corners[3][k] + a * corners[2][k]);
        const double length = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        for (double& x : d) x /= length;
        const RayHit h = scalar->trace(eye, d);
        if (h.hit) {
          ASSERT_GE(h.t, tScalar) << beam;
        }
      }
    }
    EXPECT_GT(bounded, 300);
    EXPECT_GT(empty, 300);
  }
}

TEST(Trace, OverflowingTimesAndSubnormalComponentsGiveOneAnswerEverywhere) {
  // A direction component barely above the subnormals, from far away: the
  // plane times overflow, and a ray that only gets there at t = inf misses
  // (no tie rule means anything there), in trace() and traceMany() alike.
  const Dag corners = reduceToDag(buildSvo(voxelSetFromKeys(5, {mortonEncode({31, 0, 0}), mortonEncode({31, 31, 31})})));
  const auto a = makeDagTracer(corners.view());
  const std::array<double, 3> far = {-1e10, 0.5, 0.5}, slow = {1e-300, 0, 0};
  EXPECT_FALSE(a->trace(far, slow).hit);
  std::array<RayHit, 1> many;
  a->traceMany(RayBatch(std::span(&far, 1), std::span(&slow, 1)), kNoLimit, 0, 0, many);
  EXPECT_FALSE(many[0].hit);
  // A subnormal component counts as zero: the walk keeps the ray in its
  // row y = 15 (empty), and so must a batch's shared start, though
  // o + t * d lies past y = 16 at this t: started in the node above y = 16,
  // the row's bits would take it to the voxel at y = 19.
  const Dag row = reduceToDag(buildSvo(voxelSetFromKeys(5, {0, mortonEncode({11, 19, 8})})));  // (0, 0, 0) widens the box to the ray
  for (int ways = 1; ways <= 2; ++ways) {
    const auto b = makeDagTracer(row.view(), DagLayout::InPlace, ways);
    const std::array<double, 3> o = {-90, 16 - 5e-7, 8.5}, d = {1e-301, 1e-309, 0};
    const RayHit one = b->trace(o, d, kNoLimit, 0, 1e303);
    b->traceMany(RayBatch(std::span(&o, 1), std::span(&d, 1)), kNoLimit, 0, 1e303, many);
    EXPECT_FALSE(one.hit);
    EXPECT_EQ(many[0].hit, one.hit);
    EXPECT_EQ(many[0].voxel, one.voxel);
  }
}

TEST(Trace, ThroughCornersAndEdgesTheRayStepsToFaceNeighbours) {
  // Voxels (3,4,z) and (4,3,z) touch along the edge x = y = 4; (3,3) and
  // (4,4) are empty. A ray along (1,1,0) through that edge passes between
  // them diagonally; it must still see one of them (6-connected walk).
  std::vector<uint64_t> keys;
  for (uint32_t z = 0; z < 8; ++z) {
    keys.push_back(mortonEncode({3, 4, z}));
    keys.push_back(mortonEncode({4, 3, z}));
  }
  std::sort(keys.begin(), keys.end());
  const Dag dag = reduceToDag(buildSvo(voxelSetFromKeys(3, keys)));
  const RayHit h = traceRay(dag.view(), {1, 1, 2.5}, {1, 1, 0});
  ASSERT_TRUE(h.hit);
  EXPECT_EQ(h.t, 3);
  EXPECT_TRUE((h.voxel == std::array<int64_t, 3>{3, 4, 2} || h.voxel == std::array<int64_t, 3>{4, 3, 2}));
  // The same where the two planes belong to different levels: x = 4 is the
  // root's mid-plane, y = 2 that of the node the ray enters after it.
  std::vector<uint64_t> stair;
  for (uint32_t z = 0; z < 8; ++z) {
    stair.push_back(mortonEncode({3, 2, z}));
    stair.push_back(mortonEncode({4, 1, z}));
  }
  std::sort(stair.begin(), stair.end());
  const Dag stairDag = reduceToDag(buildSvo(voxelSetFromKeys(3, stair)));
  const RayHit s = traceRay(stairDag.view(), {1.5, -0.5, 2.5}, {1, 1, 0});
  ASSERT_TRUE(s.hit);
  EXPECT_EQ(s.t, 2.5);
  EXPECT_TRUE((s.voxel == std::array<int64_t, 3>{3, 2, 2} || s.voxel == std::array<int64_t, 3>{4, 1, 2}));
  // And through a corner in 3D: voxels around the point (4,4,4) that touch
  // it only at that point or along edges.
  std::vector<uint64_t> corner = {mortonEncode({4, 3, 3})};
  const Dag one = reduceToDag(buildSvo(voxelSetFromKeys(3, corner)));
  const RayHit c = traceRay(one.view(), {1, 1, 1}, {1, 1, 1});
  ASSERT_TRUE(c.hit);
  EXPECT_EQ(c.t, 3);
  EXPECT_EQ(c.voxel, (std::array<int64_t, 3>{4, 3, 3}));
  // Starting on a plane, the ray is in the cell it goes into: from x = 4
  // towards -x it is in the empty column x = 3 (and misses); towards +x it
  // starts inside the set voxel (4,3,2).
  EXPECT_FALSE(traceRay(dag.view(), {4, 3.5, 2.5}, {-1, 0, 0}).hit);
  const RayHit start = traceRay(dag.view(), {4, 3.5, 2.5}, {1, 0, 0});
  ASSERT_TRUE(start.hit);
  EXPECT_EQ(start.t, 0);
  EXPECT_EQ(start.normalSign, 0);
  EXPECT_EQ(start.voxel, (std::array<int64_t, 3>{4, 3, 2}));
}

TEST(Trace, AStartThatLandsInAVoxelIsTracedAgainFromTheOrigin) {
  // tMin promises that no voxel is nearer; one that lands inside a voxel
  // (what rounding could do to a grazing ray) gets the hit from the start.
  std::vector<uint64_t> keys;
  for (uint32_t x = 8; x < 16; ++x)
    for (uint32_t y = 8; y < 16; ++y)
      for (uint32_t z = 8; z < 16; ++z) keys.push_back(mortonEncode({x, y, z}));
  std::sort(keys.begin(), keys.end());
  const Dag dag = reduceToDag(buildSvo(voxelSetFromKeys(5, keys)));
  const auto tracer = makeDagTracer(dag.view());
  const RayHit exact = tracer->trace({12.5, 12.5, -3}, {0, 0, 1});
  const RayHit late = tracer->trace({12.5, 12.5, -3}, {0, 0, 1}, kNoLimit, 0, 14.2);  // inside the block
  ASSERT_TRUE(exact.hit);
  EXPECT_EQ(exact.t, 11);
  EXPECT_EQ(late.hit, exact.hit);
  EXPECT_EQ(late.t, exact.t);
  EXPECT_EQ(late.voxel, exact.voxel);
  EXPECT_EQ(late.normalSign, exact.normalSign);
}

TEST(Trace, NonFiniteRaysMiss) {
  const Dag dag = reduceToDag(buildSvo(voxelSetFromKeys(3, {0, 1, 2, 3})));
  const double nan = std::nan(""), inf = INFINITY;
  EXPECT_FALSE(traceRay(dag.view(), {nan, 0.5, -4}, {0, 0, 1}).hit);
  EXPECT_FALSE(traceRay(dag.view(), {0.5, 0.5, -4}, {nan, 0, 1}).hit);
  EXPECT_FALSE(traceRay(dag.view(), {0.5, 0.5, -inf}, {0, 0, 1}).hit);
  EXPECT_TRUE(traceRay(dag.view(), {0.5, 0.5, -4}, {0, 0, 1}).hit);
}

TEST(Trace, DeepGrids) {
  // Depth 20: a single 4^3 brick deep in a 2^20 grid, found by every ray
  // aimed at its face.
  std::vector<uint64_t> keys;
  const int64_t base = 777216;
  for (int x = 0; x < 4; ++x)
    for (int y = 0; y < 4; ++y)
      for (int z = 0; z < 4; ++z) keys.push_back(mortonEncode({uint32_t(base + x), uint32_t(base + y), uint32_t(base + z)}));
  const Dag deep = reduceToDag(buildSvo(voxelSetFromKeys(20, keys)));
  const auto copied = makeDagTracer(deep.view(), DagLayout::Tracing);
  for (int i = 0; i <= 8; ++i) {
    const std::array<double, 3> o = {double(base) + i / 2.0, double(base) + 2, -10};
    const RayHit h = traceRay(deep.view(), o, {0, 0, 1});
    ASSERT_EQ(h.hit, i < 8) << i;  // x = base + 4 is the brick's far face: outside
    const RayHit c = copied->trace(o, {0, 0, 1});
    EXPECT_EQ(c.hit, h.hit) << i;
    EXPECT_EQ(c.voxel, h.voxel) << i;
    if (!h.hit) continue;
    EXPECT_EQ(h.voxel[2], base);
  }
  // At the deepest grid, near its far corner, rays that move along every
  // axis, all at once (the tracer's own choice: vector lanes where there
  // are), as one at a time and as the scalar walk takes them together
  // (from the node that holds the eye: the same steps).
  const int64_t corner = (int64_t{1} << kMaxDepth) - 37;
  keys.clear();
  for (int x = 0; x < 4; ++x)
    for (int y = 0; y < 4; ++y)
      for (int z = 0; z < 4; ++z)
        if ((x + y + z) % 2 == 0) keys.push_back(mortonEncode({uint32_t(corner + x), uint32_t(corner + y), uint32_t(corner + z)}));
  const Dag deepest = reduceToDag(buildSvo(voxelSetFromKeys(kMaxDepth, keys)));
  const auto tracer = makeDagTracer(deepest.view(), DagLayout::Tracing);
  const std::array<double, 3> eye = {double(corner) - 30.25, double(corner) - 20.5, double(corner) - 40};
  std::vector<std::array<double, 3>> directions;
  for (int i = 0; i < 9; ++i)
    for (int j = 0; j < 9; ++j) directions.push_back({30.25 + 0.5 * i - 0.1, 20.5 + 0.5 * j - 0.2, 40 + 1.0});
  std::vector<RayHit> found(directions.size());
  const RayBatch rays(std::span(&eye, 1), directions);
  tracer->traceMany(rays, kNoLimit, 0, 0, found);
  std::vector<RayHit> scalar(directions.size());
  makeDagTracer(deepest.view(), DagLayout::Tracing, 1)->traceMany(rays, kNoLimit, 0, 0, scalar);
  int hits = 0;
  for (size_t i = 0; i < directions.size(); ++i) {
    const RayHit one = tracer->trace(eye, directions[i]);
    ASSERT_EQ(found[i].hit, one.hit) << i;
    EXPECT_EQ(found[i].t, one.t) << i;
    EXPECT_EQ(found[i].voxel, one.voxel) << i;
    EXPECT_EQ(found[i].steps, scalar[i].steps) << i;
    EXPECT_LT(found[i].steps, one.steps) << i;  // the way down to the eye's node is not walked
    EXPECT_EQ(one.hit, traceRay(deepest.view(), eye, directions[i]).hit) << i;
    hits += one.hit;
  }
  EXPECT_GT(hits, 20);
  EXPECT_LT(hits, 81);
  // Rays that leave a voxel's face together (as a pixel's AO rays do), 21
  // levels down, start next to it, in its 2x2x2 group: two steps through
  // empty voxels, two down into the next brick's group, one onto the voxel,
  // not one more per level on the way down from the root.
  const std::array<double, 3> nextTo = {double(corner) + 0.5, double(corner) + 1.5, double(corner) - 1e-4};
  const auto inPlace = makeDagTracer(deepest.view());
  for (const Tracer* t : {tracer.get(), inPlace.get()}) {
    const std::array<double, 3> up = {0, 0, 1};
    RayHit h;
    t->traceMany(RayBatch(std::span(&nextTo, 1), std::span(&up, 1)), kNoLimit, 0, 0, std::span(&h, 1));
    ASSERT_TRUE(h.hit);
    EXPECT_EQ(h.voxel, t->trace(nextTo, up).voxel);
    EXPECT_EQ(h.voxel, (std::array<int64_t, 3>{corner, corner + 1, corner + 1}));  // (corner, corner + 1, corner) is empty
    EXPECT_EQ(h.steps, 5u);
  }
}

}  // namespace svodag
