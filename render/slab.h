#pragma once
// Slabs: where in a node its set voxels lie, for rays that pass close to a
// surface without touching it (internal to render/).
//
// A ray that passes within a few voxels of a surface enters every node the
// surface runs through near it and must prove, level by level down to the
// voxels, that it touches none of them: at 65536^3 that approach is most of
// a primary ray's steps. Locally a surface is nearly flat, so the voxels of
// a node lie between two parallel planes n.x = lo and n.x = hi close
// together. The tracing layout keeps such a slab with every node of 8
// voxels or more (in the 24 spare bits of the entry that points to it), and
// the walk crosses a non-empty node at once when the ray's stretch in it
// lies wholly on one side of the slab: the same hits, fewer steps.
//
// Encoding (24 bits, all in units of the node's edge, x in [0, 1]^3):
//   bits 0-5, 6-11: the normal, a = min(1, (i - 31) / 31) and b likewise
//     from j, n = ((a + b) / 2, (a - b) / 2, 1 - max(|a|, |b|)): the upper
//     half of the octahedron |n|_1 = 1 (a slab's normal has no sign), the
//     axes exact;
//   bits 12-17: lo = m + q / 63, bits 18-23: hi = m + 1 - q' / 63, where
//     m = min(n0, 0) + min(n1, 0) is the least n.x over the cube (the
//     range of n.x over the cube is 1 wide, |n|_1 = 1).
// All zero bits are the whole cube (n = (-1, 0, 0), lo = -1, hi = 0): no
// slab. The builder rounds lo down and hi up, so every set voxel's cube
// lies inside the decoded slab; the walk's test leaves a margin far above
// the rounding of its own arithmetic.
#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "core/dag.h"
#include "core/morton.h"
#include "render/lanes.h"

namespace svodag::detail {

// The voxel of bit b of a brick, in brick coordinates 0..3 (Morton order,
// core/morton.h), by table.
constexpr std::array<std::array<double, 3>, 64> kBrickVoxel = [] {
  std::array<std::array<double, 3>, 64> voxels{};
  for (uint64_t b = 0; b < 64; ++b) {
    const VoxelCoord v = mortonDecode(b);
    voxels[b] = {double(v.x), double(v.y), double(v.z)};
  }
  return voxels;
}();

struct Slab {
  std::array<double, 3> n{};
  double lo = 0, hi = 0;
};

constexpr uint32_t kNoSlab = 0;
// Nodes 2^kLeastSlabShift = 8 voxels wide and more carry slabs.
constexpr int kLeastSlabShift = 3;

// The arithmetic is slabPlanes' (render/lanes.h), the wide walk's too.
inline Slab decodeSlab(uint32_t bits) {
  const detail::SlabPlanes<double> p =
      detail::slabPlanes(double(bits & 63), double(bits >> 6 & 63), double(bits >> 12 & 63), double(bits >> 18 & 63));
  return {{p.n[0], p.n[1], p.n[2]}, p.lo, p.hi};
}
inline std::array<double, 3> slabNormal(uint32_t bits) { return decodeSlab(bits).n; }

// The code of the representable normal nearest to n (any length, either
// sign, not zero), as bits 0-11.
inline uint32_t slabNormalCode(std::array<double, 3> n) {
  if (n[2] < 0) n = {-n[0], -n[1], -n[2]};
  const double length = std::abs(n[0]) + std::abs(n[1]) + std::abs(n[2]);
  if (!(length > 0) || !std::isfinite(length)) return 0;
  const double u = n[0] / length, v = n[1] / length;
  auto code = [](double c) { return uint32_t(std::clamp(std::lround(c * 31.0 + 31.0), 0L, 62L)); };
  return code(u + v) | code(u - v) << 6;
}

// The slab with normal code `normalCode` that holds [lo, hi] (n.x, x in
// units of the node's edge), rounded outwards; kNoSlab when it would be
// the whole cube.
inline uint32_t encodeSlab(uint32_t normalCode, double lo, double hi) {
  if (!(lo <= hi)) return kNoSlab;  // also NaN
  const Slab whole = decodeSlab(normalCode);
  const double least = whole.lo;
  // A margin far above the rounding of lo and hi (sums of a few terms of
  // magnitude 1), far below a step of 1/63.
  constexpr double kMargin = 1e-9;
  long qLo = std::clamp(std::lround(std::floor((lo - kMargin - least) * 63.0)), 0L, 63L);
  long qHi = std::clamp(std::lround(std::floor((least + 1.0 - (hi + kMargin)) * 63.0)), 0L, 63L);
  auto bits = [&] { return normalCode | uint32_t(qLo) << 12 | uint32_t(qHi) << 18; };
  // Decoded exactly as the walk decodes: step back where rounding of the
  // products above put a bound on the wrong side.
  while (qLo > 0 && decodeSlab(bits()).lo > lo - kMargin) --qLo;
  while (qHi > 0 && decodeSlab(bits()).hi < hi + kMargin) --qHi;
  if (qLo == 0 && qHi == 0) return kNoSlab;
  return bits();
}

// The largest n.y over y in [0, 1]^3 with lo <= m.y <= hi (the slab
// (m, lo, hi) of a child, in its own units), or an upper bound on it a
// little above: by Lagrange duality the least over nu of
// sum_a max(n_a - nu m_a, 0) + (nu > 0 ? nu hi : nu lo), a convex
// piecewise linear function whose least value is at one of its corners
// (nu = 0 or nu = n_a / m_a). Every nu gives a bound, so rounding only
// loosens it. With `least`, also the least n.y there (the same for -n,
// whose corners are the same nu negated).
inline double largestInSlab(const std::array<double, 3>& n, const Slab& slab, double* least = nullptr) {
  auto bound = [&](double nu, double sign) {  // for sign * n
    double sum = nu > 0 ? nu * slab.hi : nu * slab.lo;
    for (int a = 0; a < 3; ++a) sum += std::max(sign * n[size_t(a)] - nu * slab.n[size_t(a)], 0.0);
    return sum;
  };
  double best = bound(0, 1), bestBelow = bound(0, -1);
  for (int a = 0; a < 3; ++a)
    if (slab.n[size_t(a)] != 0) {
      const double nu = n[size_t(a)] / slab.n[size_t(a)];
      best = std::min(best, bound(nu, 1));
      if (least) bestBelow = std::min(bestBelow, bound(-nu, -1));
    }
  if (least) *least = -bestBelow;
  return best;
}

// The eigenvector of the least eigenvalue of a symmetric 3x3 matrix (the
// normal of the plane that fits points best, from their covariance): the
// eigenvalue in closed form (the trigonometric solution of the
// characteristic cubic), the vector as the longest cross product of two
// rows of m - lambda I, which it is orthogonal to. Zero when m is zero.
inline std::array<double, 3> leastEigenvector(const std::array<std::array<double, 3>, 3>& m) {
  const double offDiagonal = m[0][1] * m[0][1] + m[0][2] * m[0][2] + m[1][2] * m[1][2];
  const double q = (m[0][0] + m[1][1] + m[2][2]) / 3;
  const double p2 = (m[0][0] - q) * (m[0][0] - q) + (m[1][1] - q) * (m[1][1] - q) + (m[2][2] - q) * (m[2][2] - q) + 2 * offDiagonal;
  const double p = std::sqrt(p2 / 6);
  double lambda = q;
  if (p > 0) {
    std::array<std::array<double, 3>, 3> b;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) b[size_t(i)][size_t(j)] = (m[size_t(i)][size_t(j)] - (i == j ? q : 0)) / p;
    const double determinant = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1]) - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0]) +
                               b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
    const double phi = std::acos(std::clamp(determinant / 2, -1.0, 1.0)) / 3;
    lambda = q + 2 * p * std::cos(phi + 2 * 3.14159265358979323846 / 3);  // the least of the three
  }
  const std::array<double, 3> r0 = {m[0][0] - lambda, m[0][1], m[0][2]}, r1 = {m[1][0], m[1][1] - lambda, m[1][2]},
                              r2 = {m[2][0], m[2][1], m[2][2] - lambda};
  auto cross = [](const std::array<double, 3>& a, const std::array<double, 3>& b) {
    return std::array<double, 3>{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
  };
  auto length2 = [](const std::array<double, 3>& v) { return v[0] * v[0] + v[1] * v[1] + v[2] * v[2]; };
  std::array<double, 3> best = cross(r0, r1);
  for (const auto& c : {cross(r0, r2), cross(r1, r2)})
    if (length2(c) > length2(best)) best = c;
  if (length2(best) > 0) return best;
  // A double least eigenvalue (the points lie on a line, or at a point):
  // any vector orthogonal to a non-zero row will do.
  for (const auto& r : {r0, r1, r2})
    if (length2(r) > 0) return cross(r, std::abs(r[0]) < std::abs(r[1]) ? std::array<double, 3>{1, 0, 0} : std::array<double, 3>{0, 1, 0});
  return {0, 0, 1};
}

// The moments of a brick's voxel centres (brick coordinates 0..3): count,
// sums, and sums of products xx, yy, zz, xy, xz, yz.
struct BrickMoments {
  double count = 0;
  std::array<double, 3> sum{};
  std::array<double, 6> products{};
};
inline BrickMoments momentsOfBrick(uint64_t brick) {
  BrickMoments m;
  for (uint64_t bits = brick; bits != 0; bits &= bits - 1) {
    const auto& [x, y, z] = kBrickVoxel[size_t(std::countr_zero(bits))];
    m.count += 1;
    m.sum[0] += x, m.sum[1] += y, m.sum[2] += z;
    m.products[0] += x * x, m.products[1] += y * y, m.products[2] += z * z;
    m.products[3] += x * y, m.products[4] += x * z, m.products[5] += y * z;
  }
  return m;
}

// The slab of a node 8 voxels wide from its eight 4x4x4 bricks (0: none;
// octant k at offset 4 * bit_a(k), the voxels of a brick in Morton order,
// core/morton.h): the normal of the plane that fits the voxels' centres,
// the bounds over their cubes.
inline uint32_t slabOfBricks(const std::array<uint64_t, 8>& bricks) {
  // The moments about the node's corner, from each brick's (shifted by its
  // offset o: sum (x + o) = sum x + n o, sum (x + o)(y + p) = sum xy + p sum x
  // + o sum y + n o p).
  double count = 0;
  std::array<double, 3> sum{};
  std::array<std::array<double, 3>, 3> products{};
  for (int k = 0; k < 8; ++k) {
    if (bricks[size_t(k)] == 0) continue;
    const BrickMoments m = momentsOfBrick(bricks[size_t(k)]);
    const std::array<double, 3> o = {4.0 * (k & 1), 4.0 * (k >> 1 & 1), 4.0 * (k >> 2 & 1)};
    const std::array<std::array<double, 3>, 3> own = {{{m.products[0], m.products[3], m.products[4]},
                                                       {m.products[3], m.products[1], m.products[5]},
                                                       {m.products[4], m.products[5], m.products[2]}}};
    count += m.count;
    for (int a = 0; a < 3; ++a) {
      sum[size_t(a)] += m.sum[size_t(a)] + m.count * o[size_t(a)];
      for (int b = 0; b < 3; ++b)
        products[size_t(a)][size_t(b)] += own[size_t(a)][size_t(b)] + o[size_t(b)] * m.sum[size_t(a)] + o[size_t(a)] * m.sum[size_t(b)] +
                                          m.count * o[size_t(a)] * o[size_t(b)];
    }
  }
  if (count == 0) return kNoSlab;
  std::array<std::array<double, 3>, 3> covariance;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      covariance[size_t(a)][size_t(b)] = products[size_t(a)][size_t(b)] - sum[size_t(a)] * sum[size_t(b)] / count;
  const uint32_t code = slabNormalCode(leastEigenvector(covariance));
  const std::array<double, 3> n = slabNormal(code);
  const double below = std::min(n[0], 0.0) + std::min(n[1], 0.0) + std::min(n[2], 0.0);
  const double above = std::max(n[0], 0.0) + std::max(n[1], 0.0) + std::max(n[2], 0.0);
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (int k = 0; k < 8; ++k) {
    const double at = 4.0 * (n[0] * (k & 1) + n[1] * (k >> 1 & 1) + n[2] * (k >> 2 & 1));
    for (uint64_t bits = bricks[size_t(k)]; bits != 0; bits &= bits - 1) {
      const auto& [x, y, z] = kBrickVoxel[size_t(std::countr_zero(bits))];
      const double v = at + n[0] * x + n[1] * y + n[2] * z;
      lo = std::min(lo, v + below), hi = std::max(hi, v + above);
    }
  }
  return encodeSlab(code, lo * 0.125, hi * 0.125);
}

// The normal that the children's slabs share (children[k] for octant k,
// where present, holding weight[k] voxels): their normals summed by weight,
// each turned to agree with the heaviest's. -1 when no child has a slab.
inline int sharedNormalCode(uint32_t mask, const std::array<uint32_t, 8>& children, const std::array<double, 8>& weight) {
  int heaviest = -1;
  for (int k = 0; k < 8; ++k)
    if (mask >> k & 1 && children[size_t(k)] != kNoSlab && (heaviest < 0 || weight[size_t(k)] > weight[size_t(heaviest)])) heaviest = k;
  if (heaviest < 0) return -1;
  const std::array<double, 3> reference = slabNormal(children[size_t(heaviest)]);
  std::array<double, 3> sum{};
  for (int k = 0; k < 8; ++k) {
    if (!(mask >> k & 1) || children[size_t(k)] == kNoSlab) continue;
    const std::array<double, 3> n = slabNormal(children[size_t(k)]);
    const double sign = n[0] * reference[0] + n[1] * reference[1] + n[2] * reference[2] < 0 ? -1.0 : 1.0;
    for (int a = 0; a < 3; ++a) sum[size_t(a)] += sign * weight[size_t(k)] * n[size_t(a)];
  }
  return int(slabNormalCode(sum));
}

// The slab of every interior node below the root: slabs[l][w] for the node
// whose header is word w of interior level l >= 1 (other words, and level
// 0, hold kNoSlab). Nodes 8 voxels wide take theirs from their voxels
// (slabOfBricks); wider nodes take the normal their children share (by
// voxel count) and bounds found by a short search of their descendants,
// each cut by its own slab (slab.cpp). Levels are done from the bricks up,
// their nodes on `threads` threads.
std::vector<std::vector<uint32_t>> nodeSlabs(const DagView& dag, int threads = 2);

}  // namespace svodag::detail
