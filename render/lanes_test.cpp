// render/lanes.h: every formula the scalar walk and the four-lane walk
// share gives, in each lane, the bits it gives for one ray, on ties, signed
// zeros, NaNs and random values alike.
#include "render/lanes.h"

#include <gtest/gtest.h>

#include <bit>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "core/cpu_features.h"
#include "render/slab.h"
#include "render/traverse.h"

namespace svodag::detail {
namespace {

using Lanes = double[4];

// Values that test the rules: ties, both zeros, NaN, infinities, the least
// normal, and numbers of every size.
std::vector<double> hardValues() {
  std::vector<double> v = {0.0,
                           -0.0,
                           1.0,
                           -1.0,
                           0.5,
                           3.0,
                           1e-300,
                           -1e300,
                           std::numeric_limits<double>::min(),
                           std::numeric_limits<double>::infinity(),
                           -std::numeric_limits<double>::infinity(),
                           std::numeric_limits<double>::quiet_NaN()};
  std::mt19937_64 random(18);
  std::uniform_real_distribution<double> any(-4096, 4096);
  for (int i = 0; i < 52; ++i) v.push_back(any(random));
  return v;
}

[[gnu::target("avx2")]] __m256d load(const Lanes& x) { return _mm256_loadu_pd(x); }
[[gnu::target("avx2")]] void store(__m256d v, Lanes& x) { _mm256_storeu_pd(x, v); }

bool sameBits(double a, double b) {
  return std::bit_cast<uint64_t>(a) == std::bit_cast<uint64_t>(b);
}

// Each formula on four argument tuples in lanes and one at a time.
[[gnu::target("avx2")]] void expectLanesAsScalars(const Lanes& a, const Lanes& b, const Lanes& c,
                                                  const Lanes& d) {
  Lanes out[8];
  store(minOf(load(a), load(b)), out[0]);
  store(maxOf(load(a), load(b)), out[1]);
  store(magnitude(load(a)), out[2]);
  store(planeTime(load(a), load(b), load(c)), out[3]);
  store(startMargin(load(a), load(b), load(c), load(d)), out[4]);
  store(slabMargin(load(a), load(b)), out[5]);
  store(addGapSquared(load(d), load(a), load(b), load(c)), out[6]);
  Lanes outside;
  store(_mm256_castsi256_pd(__m256i(outsideSidePlane(load(a), load(b), load(c), load(d)))),
        outside);
  for (int k = 0; k < 4; ++k) {
    EXPECT_TRUE(sameBits(out[0][k], minOf(a[k], b[k]))) << a[k] << " " << b[k];
    EXPECT_TRUE(sameBits(out[1][k], maxOf(a[k], b[k]))) << a[k] << " " << b[k];
    EXPECT_TRUE(sameBits(out[2][k], magnitude(a[k]))) << a[k];
    EXPECT_TRUE(sameBits(out[3][k], planeTime(a[k], b[k], c[k])))
        << a[k] << " " << b[k] << " " << c[k];
    EXPECT_TRUE(sameBits(out[4][k], startMargin(a[k], b[k], c[k], d[k])));
    EXPECT_TRUE(sameBits(out[5][k], slabMargin(a[k], b[k])));
    EXPECT_TRUE(sameBits(out[6][k], addGapSquared(d[k], a[k], b[k], c[k])));
    EXPECT_EQ(std::bit_cast<int64_t>(outside[k]) != 0, outsideSidePlane(a[k], b[k], c[k], d[k]));
  }
}

[[gnu::target("avx2")]] void expectSlabsAsScalars(const Lanes (&fields)[4], const Lanes (&ray)[8]) {
  const auto slab = slabPlanes(load(fields[0]), load(fields[1]), load(fields[2]), load(fields[3]));
  const __m256d mirrored[3] = {slab.n[0], -slab.n[1], slab.n[2]};
  const __m256d origin[3] = {load(ray[0]), load(ray[1]), load(ray[2])},
                centre[3] = {load(ray[3]), load(ray[4]), load(ray[5])};
  const __m256d speed[3] = {load(ray[6]), load(ray[7]), load(ray[0])};
  const __m256d lift = (slab.n[0] + slab.n[1] + slab.n[2]) * 0.5;
  const auto span = slabSpan(mirrored, lift, slab.lo, slab.hi, origin, centre, speed, load(ray[1]),
                             load(ray[2]), load(ray[3]), load(ray[4]), load(ray[5]));
  const __m256d ahead = slabAhead(span, span.lo);
  Lanes lanes[11];
  for (int a = 0; a < 3; ++a) store(slab.n[a], lanes[a]);
  store(slab.lo, lanes[3]), store(slab.hi, lanes[4]);
  store(span.atEntry, lanes[5]), store(span.atExit, lanes[6]), store(span.lo, lanes[7]),
      store(span.hi, lanes[8]);
  store(span.rate, lanes[9]), store(ahead, lanes[10]);
  for (int k = 0; k < 4; ++k) {
    const SlabPlanes<double> one =
        slabPlanes(fields[0][k], fields[1][k], fields[2][k], fields[3][k]);
    const double m[3] = {one.n[0], -one.n[1], one.n[2]};
    const double o[3] = {ray[0][k], ray[1][k], ray[2][k]}, c[3] = {ray[3][k], ray[4][k], ray[5][k]};
    const double s[3] = {ray[6][k], ray[7][k], ray[0][k]};
    const SlabSpan<double> alone =
        slabSpan(m, (one.n[0] + one.n[1] + one.n[2]) * 0.5, one.lo, one.hi, o, c, s, ray[1][k],
                 ray[2][k], ray[3][k], ray[4][k], ray[5][k]);
    const double expected[11] = {one.n[0],
                                 one.n[1],
                                 one.n[2],
                                 one.lo,
                                 one.hi,
                                 alone.atEntry,
                                 alone.atExit,
                                 alone.lo,
                                 alone.hi,
                                 alone.rate,
                                 slabAhead(alone, alone.lo)};
    for (int i = 0; i < 11; ++i)
      EXPECT_TRUE(sameBits(lanes[i][k], expected[i])) << "value " << i << " lane " << k;
  }
}

TEST(Lanes, EveryFormulaGivesEachLaneTheBitsOfOne) {
  if (!hasAvx2()) GTEST_SKIP() << "no AVX2 on this processor: the lanes are not used";
  const std::vector<double> v = hardValues();
  const size_t n = v.size();
  for (size_t i = 0; i < n; ++i)
    for (size_t j = 0; j < n; ++j) {
      const Lanes a = {v[i], v[j], v[(i + j) % n], v[(i * 7 + 3) % n]};
      const Lanes b = {v[j], v[i], v[i], v[(j * 5 + 1) % n]};
      const Lanes c = {v[(i + 1) % n], v[(j + 2) % n], v[j], v[i]};
      const Lanes d = {v[(i * 3) % n], v[j], v[(j + 5) % n], v[(i + 7) % n]};
      expectLanesAsScalars(a, b, c, d);
    }
  // Every pair of normal codes, with bounds and rays drawn at random.
  std::mt19937_64 random(7);
  std::uniform_int_distribution<int> code(0, 63);
  std::uniform_real_distribution<double> any(-64, 64);
  for (int first = 0; first < 64 * 64; first += 4) {
    Lanes fields[4], ray[8];
    for (int k = 0; k < 4; ++k) {
      fields[0][k] = (first + k) % 64, fields[1][k] = (first + k) / 64;
      fields[2][k] = code(random), fields[3][k] = code(random);
    }
    for (auto& r : ray)
      for (double& x : r) x = any(random);
    expectSlabsAsScalars(fields, ray);
  }
}

}  // namespace
}  // namespace svodag::detail
