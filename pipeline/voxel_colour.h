#pragma once
// The colour of a voxel (docs/colour.md): the area-weighted mean, in linear
// light, of the coloured surface inside the voxel's closed cube, each
// triangle's part in a cell taken with one colour sample. The voxelizer walks
// each coloured triangle's columns (Voxelizer::add with colours); this file
// gives the triangle's colour at a point and sums the parts per voxel in
// integers, so that the sums do not depend on the order of the triangles,
// the threads or the tiles.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "core/error.h"
#include "core/morton.h"
#include "core/vector.h"
#include "formats/mesh/mesh.h"
#include "formats/mesh/surface_colour.h"
#include "formats/mesh/triangle_stream.h"
#include "pipeline/brick_map.h"
#include "pipeline/texture.h"

namespace svodag {

// A voxel's summed pieces: `weight` in units of 2^-20 voxel^2 (plus one per
// piece, so a voxel that the surface only touches along an edge or at a point
// still gets the mean of those contacts), `rgb` the weights times the pieces'
// linear colours in units of 1/65535.
struct ColourSum {
  uint64_t key = 0;  // the voxel's Morton key
  uint64_t weight = 0;
  uint64_t rgb[3] = {0, 0, 0};
  friend bool operator==(const ColourSum&, const ColourSum&) = default;
};

inline constexpr double kColourAreaUnit = 0x1p-20;

// A voxel's sums without its key, in the dense order of the voxels (half a
// cache line); weight 0: no piece reached the voxel.
struct alignas(32) VoxelSums {
  uint64_t weight = 0, rgb[3] = {0, 0, 0};
};

// One coloured triangle in voxel units, seen along axis c (its normal's
// largest): its colour and texture coordinates are affine in the projected
// coordinates (x_a, x_b), a = (c + 1) % 3, b = (c + 2) % 3.
class TriangleColour {
 public:
  // `n` the triangle's normal, n[c] != 0.
  TriangleColour(const Vec3 v[3], const Vec3& n, int c, const SurfaceColour& colour,
                 const std::vector<Texture>& textures);

  // The colour of the triangle's point over (x_a, x_b), in units of 1/65535
  // (rounded, clamped to [0, 65535]); a texture is read on the level whose
  // texels are as large as a voxel's step along the triangle
  // (barycentrics outside [0, 1] a rounding beyond an edge extrapolate).
  [[gnu::always_inline]] std::array<uint64_t, 3> at(double xa, double xb) const;

 private:
  // Channels 0-2 the colour (or the texture's factor), 3-4 the texture's (u, v):
  // base + slopeA x_a + slopeB x_b.
  double base_[5], slopeA_[5], slopeB_[5];
  const Texture* texture_ = nullptr;
  // log2 of the texels one voxel step along a or b spans (the longer); 0 where
  // a texel is larger than the voxel.
  double level_ = 0;
};

// Inline, always: called for every cell of the colour walk.
inline std::array<uint64_t, 3> TriangleColour::at(double xa, double xb) const {
  // Clamped (NaN to 0) and rounded half up, as llround would for these values, without its
  // call; through int64_t (x86-64's conversion to uint64_t branches). Channel by channel:
  // an array filled in a loop goes through the stack and stalls the copy after it.
  auto unit = [](double x) {
    return uint64_t(int64_t((x > 0 ? std::min(x, 1.0) : 0.0) * 65535 + 0.5));
  };
#if defined(__SSE2__)
  // Channels 0 and 1 (and u, v) in two lanes: each lane rounds every step as
  // the scalar code does (a multiply, then an add: no fused multiply-add).
  const __m128d a = _mm_set1_pd(xa), b = _mm_set1_pd(xb);
  auto pair = [&](int q) {
    return _mm_add_pd(_mm_add_pd(_mm_loadu_pd(base_ + q), _mm_mul_pd(_mm_loadu_pd(slopeA_ + q), a)),
                      _mm_mul_pd(_mm_loadu_pd(slopeB_ + q), b));
  };
  __m128d rg = pair(0);
  double blue = base_[2] + slopeA_[2] * xa + slopeB_[2] * xb;
  if (texture_) {
    const __m128d uv = pair(3);
    double u = _mm_cvtsd_f64(uv), v = _mm_cvtsd_f64(_mm_unpackhi_pd(uv, uv));
    if (!std::isfinite(u) || !std::isfinite(v)) u = v = 0;  // a sliver's slopes overflowed
    const LinearRgb t = texture_->sample(u, v, level_);
    rg = _mm_mul_pd(rg, _mm_set_pd(double(t[1]), double(t[0])));
    blue *= t[2];
  }
  // The clamp of `unit` in lanes: max(x, 0) is 0 for NaN and x <= 0; min(.., 1).
  rg = _mm_min_pd(_mm_and_pd(_mm_cmpgt_pd(rg, _mm_setzero_pd()), rg), _mm_set1_pd(1.0));
  const __m128i units =
      _mm_cvttpd_epi32(_mm_add_pd(_mm_mul_pd(rg, _mm_set1_pd(65535.0)), _mm_set1_pd(0.5)));
  return {uint64_t(uint32_t(_mm_cvtsi128_si32(units))),
          uint64_t(uint32_t(_mm_cvtsi128_si32(_mm_shuffle_epi32(units, 1)))), unit(blue)};
#else
  double rgb[3];
  for (int k = 0; k < 3; ++k) rgb[k] = base_[k] + slopeA_[k] * xa + slopeB_[k] * xb;
  if (texture_) {
    double u = base_[3] + slopeA_[3] * xa + slopeB_[3] * xb,
           v = base_[4] + slopeA_[4] * xa + slopeB_[4] * xb;
    if (!std::isfinite(u) || !std::isfinite(v)) u = v = 0;  // a sliver's slopes overflowed
    const LinearRgb t = texture_->sample(u, v, level_);
    for (int k = 0; k < 3; ++k) rgb[k] *= t[size_t(k)];
  }
  return {unit(rgb[0]), unit(rgb[1]), unit(rgb[2])};
#endif
}

// The pieces' sums, per voxel; added in any order, taken out sorted by key
// and reduced (one per voxel). Once the voxels are known (`index`, with the
// tile's sorted bricks), each voxel's sum has its place in one dense array in
// key order: an add finds it through its brick (a small cache of recent
// bricks before a binary search) and the popcount below its bit; no sort.
// A piece in a cell that is not a voxel (the walk's margin, a rounding where
// the exact test says no; every piece before `index`) goes to a list of
// strays, sorted and reduced when it has doubled and at the end. Integer
// sums: the result does not depend on the order of the adds.
class ColourSums {
 public:
  // Keys of a grid of 2^depth voxels per axis.
  explicit ColourSums(int depth = kMaxDepth) : depth_(depth) {}

  // The voxels whose sums are kept in place from now on: `bricks` sorted by
  // key (VoxelSet::bricks). Throws MemoryShareExceeded beyond the limit,
  // counting `heldBytes` the caller holds for the sums (its queued triangles).
  void index(const std::vector<Brick>& bricks, uint64_t heldBytes = 0);

  // Adds a piece of `weight` (ColourSum's units) and colour `rgb` (1/65535) to a voxel.
  // The dense sum is fetched ahead: a piece is added kPending pieces later,
  // when its cache line has come (the walk meets the sums out of their order).
  // Always inlined: in the shared library an inline member not inlined is a PLT call.
  [[gnu::always_inline]] void add(uint64_t voxelKey, uint64_t weight,
                                  const std::array<uint64_t, 3>& rgbOfPiece) {
    Slot* sum = find(voxelKey);
    if (!sum) return addStray(voxelKey, weight, rgbOfPiece);
    __builtin_prefetch(sum, 1);
    Pending& pending = pending_[pendingNext_++ & (kPending - 1)];
    if (pending.sum) addTo(*pending.sum, pending.piece);
    pending = {sum,
               {weight, {weight * rgbOfPiece[0], weight * rgbOfPiece[1], weight * rgbOfPiece[2]}}};
  }

  // At most about this many bytes in the dense sums, their index and the
  // strays (with `extra` bytes more): beyond, index, an add or checkLimit
  // throws MemoryShareExceeded.
  void setLimit(uint64_t bytes) { limit_ = bytes; }
  void checkLimit(uint64_t extra) const;

  std::vector<ColourSum> takeSorted();
  // After `index`: the sums of its bricks' voxels, one per voxel in key order
  // (the dense array itself: no copy), strays on voxels added in; the strays
  // elsewhere (not voxels) are dropped.
  std::vector<VoxelSums> takeDense();
  // Several sums' union (the voxelizers of one job's threads; one depth).
  static std::vector<ColourSum> takeSortedUnion(std::vector<ColourSums*> parts);
  uint64_t bytes() const;

 private:
  using Slot = VoxelSums;
  struct IndexedBrick {
    uint64_t brick, mask;
    size_t first;  // the dense sum of its lowest voxel
  };
  struct RecentBrick {
    uint64_t brick = ~uint64_t{0};     // not a brick key
    const IndexedBrick* at = nullptr;  // null: not a voxel brick
  };
  // 1024 lines (16 KiB), a brick's line by a multiplicative hash of its key:
  // with the key's low bits, bricks 8 apart along an axis shared a line, and a
  // row of a triangle's columns evicted its own bricks (7.4 M searches against
  // 4.2 M for the head scan at depths 11 and 12).
  static constexpr int kRecentBits = 10;
  static constexpr size_t kRecentBricks = size_t{1} << kRecentBits;
  struct Pending {
    Slot* sum = nullptr;
    Slot piece;
  };
  static constexpr size_t kPending = 64;

  static void addTo(Slot& sum, const Slot& piece) {
    sum.weight += piece.weight;
    for (int k = 0; k < 3; ++k) sum.rgb[k] += piece.rgb[k];
  }
  // Adds the pieces still pending.
  void addPending();

  // The voxel's dense sum, or null where it is not a voxel of the index.
  [[gnu::always_inline]] Slot* find(uint64_t voxelKey) {
    const uint64_t brick = brickKeyOfVoxel(voxelKey);
    RecentBrick& recent = recent_[(brick * 0x9E3779B97F4A7C15ULL) >> (64 - kRecentBits)];
    if (recent.brick != brick) recent = {brick, search(brick)};
    if (!recent.at) return nullptr;
    const int bit = brickBitOfVoxel(voxelKey);
    const uint64_t mask = recent.at->mask;
    if (!(mask >> bit & 1)) return nullptr;
    return &dense_[recent.at->first + countOnes(mask & ((uint64_t{1} << bit) - 1))];
  }
  // Bits set (SWAR: the build targets x86-64 without popcnt, where
  // std::popcount is a library call).
  static size_t countOnes(uint64_t x) {
    x -= (x >> 1) & 0x5555555555555555ULL;
    x = (x & 0x3333333333333333ULL) + ((x >> 2) & 0x3333333333333333ULL);
    x = (x + (x >> 4)) & 0x0f0f0f0f0f0f0f0fULL;
    return size_t((x * 0x0101010101010101ULL) >> 56);
  }
  [[gnu::noinline]] const IndexedBrick* search(uint64_t brick);
  [[gnu::noinline]] void addStray(uint64_t voxelKey, uint64_t weight,
                                  const std::array<uint64_t, 3>& rgbOfPiece);
  // Sorts the strays by key and sums those of one voxel.
  void reduceStrays();

  int depth_;
  uint64_t limit_ = UINT64_MAX;
  std::vector<IndexedBrick> bricks_;  // sorted by key
  std::vector<Slot> dense_;           // one per voxel of bricks_, in key order
  std::array<RecentBrick, kRecentBricks> recent_{};
  size_t lastFound_ = 0;  // where `search` starts: the index of its last answer
  std::array<Pending, kPending> pending_{};
  size_t pendingNext_ = 0;
  std::vector<ColourSum> strays_;
  size_t nextReduction_ = 4096;  // strays
};

// The mean linear colour of summed pieces, in units of 1/65535: per channel
// (rgb + weight / 2) / weight in integers. Inline: called for every voxel.
inline std::array<uint16_t, 3> meanColour(uint64_t weight, const uint64_t rgb[3]) {
  const uint64_t half = weight / 2;
  // Channel by channel, not in a loop over an array: a loop's array goes
  // through the stack, and its narrow stores stall the wide load after them.
  if (weight < (uint64_t{1} << 32) && (rgb[0] | rgb[1] | rgb[2]) < (uint64_t{1} << 52)) {
    // The same quotient in double, cheaper than three 64-bit divisions: the
    // numerator and weight are exact, the quotient q <= 65535 is rounded by
    // at most 2^-37, and a q that is not an integer is at least 1/weight >
    // 2^-32 below the next one, so truncation gives the integer quotient.
    const double w = double(int64_t(weight));
    auto numerator = [&](uint64_t x) { return double(int64_t(x + half)); };
#if defined(__SSE2__)
    // Two channels in one packed division (each lane rounded as the scalar
    // one): the divider, not the rest, bounds a tile's cell colours.
    const __m128i q01 = _mm_cvttpd_epi32(
        _mm_div_pd(_mm_set_pd(numerator(rgb[1]), numerator(rgb[0])), _mm_set1_pd(w)));
    return {uint16_t(_mm_cvtsi128_si32(q01)), uint16_t(_mm_extract_epi16(q01, 2)),
            uint16_t(int64_t(numerator(rgb[2]) / w))};
#else
    auto quotient = [&](uint64_t x) { return uint16_t(int64_t(numerator(x) / w)); };
    return {quotient(rgb[0]), quotient(rgb[1]), quotient(rgb[2])};
#endif
  }
  return {uint16_t((rgb[0] + half) / weight), uint16_t((rgb[1] + half) / weight),
          uint16_t((rgb[2] + half) / weight)};
}
inline std::array<uint16_t, 3> meanColour(const ColourSum& sum) {
  return meanColour(sum.weight, sum.rgb);
}

// A digest of sums (FNV-1a over their five words each, in order): two ways
// of computing the colours give the same sums exactly when these agree.
uint64_t colourSumsDigest(const std::vector<ColourSum>& sums);

// A coloured mesh read whole, for tests and benchmarks (a build streams):
// its triangles, a colour for each, their bounds and the textures it names.
struct WholeColouredMesh {
  std::vector<Triangle> triangles;
  std::vector<SurfaceColour> colours;
  Bounds bounds;
  std::vector<TextureRef> textures;
};
// Error Usage when the mesh has no colour. Inline: the voxelizer's objects
// (bench/voxelize/ab.sh links them without the mesh readers) do not call it.
inline WholeColouredMesh readWholeColouredMesh(const std::string& path) {
  ReadOptions options;
  options.colour = true;
  auto stream = openTriangleStream(path, options);
  WholeColouredMesh mesh;
  std::vector<Triangle> part;
  while (stream->next(part, 4096) > 0) {
    if (!stream->colours()) throw Error(ErrorKind::Usage, path + ": the mesh has no colour");
    mesh.triangles.insert(mesh.triangles.end(), part.begin(), part.end());
    mesh.colours.insert(mesh.colours.end(), stream->colours()->begin(), stream->colours()->end());
  }
  if (mesh.triangles.empty()) throw Error(ErrorKind::Usage, path + ": no triangles");
  mesh.bounds = {{INFINITY, INFINITY, INFINITY}, {-INFINITY, -INFINITY, -INFINITY}};
  for (const Triangle& t : mesh.triangles)
    for (const Point3& p : t.v)
      for (int a = 0; a < 3; ++a)
        mesh.bounds.min[a] = std::min(mesh.bounds.min[a], p[a]),
        mesh.bounds.max[a] = std::max(mesh.bounds.max[a], p[a]);
  mesh.textures = stream->textures();
  return mesh;
}

}  // namespace svodag
