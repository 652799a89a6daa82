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
  std::array<uint64_t, 3> at(double xa, double xb) const;

 private:
  // Channels 0-2 the colour (or the texture's factor), 3-4 the texture's (u, v):
  // base + slopeA x_a + slopeB x_b.
  double base_[5], slopeA_[5], slopeB_[5];
  const Texture* texture_ = nullptr;
  // log2 of the texels one voxel step along a or b spans (the longer); 0 where
  // a texel is larger than the voxel.
  double level_ = 0;
};

// Inline: called for every cell of the colour walk.
inline std::array<uint64_t, 3> TriangleColour::at(double xa, double xb) const {
  double rgb[3];
  for (int k = 0; k < 3; ++k) rgb[k] = base_[k] + slopeA_[k] * xa + slopeB_[k] * xb;
  if (texture_) {
    double u = base_[3] + slopeA_[3] * xa + slopeB_[3] * xb,
           v = base_[4] + slopeA_[4] * xa + slopeB_[4] * xb;
    if (!std::isfinite(u) || !std::isfinite(v)) u = v = 0;  // a sliver's slopes overflowed
    const LinearRgb t = texture_->sample(u, v, level_);
    for (int k = 0; k < 3; ++k) rgb[k] *= t[size_t(k)];
  }
  std::array<uint64_t, 3> out;
  // Clamped (NaN to 0) and rounded half up, as llround would for these values, without its call.
  for (int k = 0; k < 3; ++k)
    out[size_t(k)] = uint64_t((rgb[k] > 0 ? std::min(rgb[k], 1.0) : 0.0) * 65535 + 0.5);
  return out;
}

// The pieces' sums, per voxel; added in any order, taken out sorted by key
// and reduced (one per voxel). As in BrickMap, sums go to a small
// direct-mapped cache of whole bricks (4^3 voxels' sums); a brick leaves it,
// when another needs its line, appended (its key, mask and used slots) to a
// bucket chosen by the key's top bits, and each bucket's bricks are sorted
// and merged on their own (in cache) when the buckets have doubled and at
// the end: a sort of bricks, not of voxels. Integer sums:
// the result does not depend on the order of the adds or the evictions.
class ColourSums {
 public:
  // Keys of a grid of 2^depth voxels per axis (they choose the buckets).
  explicit ColourSums(int depth = kMaxDepth);

  // Adds a piece of `weight` (ColourSum's units) and colour `rgb` (1/65535) to a voxel.
  void add(uint64_t voxelKey, uint64_t weight, const std::array<uint64_t, 3>& rgbOfPiece) {
    const uint64_t rgb[3] = {weight * rgbOfPiece[0], weight * rgbOfPiece[1],
                             weight * rgbOfPiece[2]};
    if (cache_.empty()) allocate();  // only a colour pass pays for the cache and buckets
    const uint64_t brick = brickKeyOfVoxel(voxelKey);
    Line& line = cache_[brick & (kCacheLines - 1)];
    if (line.brick != brick) {
      if (line.mask != 0) evict(line);
      line.brick = brick;
      line.mask = 0;
    }
    const int bit = brickBitOfVoxel(voxelKey);
    Slot& slot = line.slots[bit];
    if (!(line.mask >> bit & 1)) {
      line.mask |= uint64_t{1} << bit;
      slot = {weight, {rgb[0], rgb[1], rgb[2]}};
      return;
    }
    slot.weight += weight;
    for (int k = 0; k < 3; ++k) slot.rgb[k] += rgb[k];
  }

  // At most about this many bytes in the buckets: beyond, the next compaction
  // throws MemoryShareExceeded (brought forward by the limit, as BrickMap's).
  void setLimit(uint64_t bytes);

  std::vector<ColourSum> takeSorted();
  // Several sums' union (the voxelizers of one job's threads; one depth).
  static std::vector<ColourSum> takeSortedUnion(std::vector<ColourSums*> parts);
  uint64_t bytes() const;

 private:
  struct Slot {
    uint64_t weight, rgb[3];
  };
  struct Line {
    uint64_t brick = 0;
    uint64_t mask = 0;  // the voxels of `slots` in use; 0: the line is free
    Slot slots[64];
  };
  static constexpr size_t kCacheLines = 256;  // 516 KiB
  static constexpr int kMaxBucketBits = 12;

  // A brick as it left the cache: its voxels' slots in bit order from firstSlot.
  struct EvictedBrick {
    uint64_t brick, mask;
    size_t firstSlot;
  };
  struct Bucket {
    std::vector<EvictedBrick> bricks;
    std::vector<Slot> slots;
  };

  [[gnu::noinline, gnu::cold]] void allocate();
  [[gnu::noinline, gnu::cold]] void evict(const Line& line);
  void flushCache();
  void compact();
  // Sorts the bucket's bricks and calls emit(brick, mask, bit, sum) for each
  // voxel in key order with its sums over every eviction (mask: the brick's).
  template <typename Emit>
  static void reduce(Bucket& bucket, Emit&& emit);

  std::vector<Line> cache_;
  int depth_;
  int bucketShift_;  // a brick's bucket is its key >> bucketShift_
  size_t bucketCount_;
  std::vector<Bucket> buckets_;              // empty, or bucketCount_ of them
  size_t logged_ = 0;                        // slots in all buckets
  size_t nextCompaction_ = size_t{1} << 20;  // 32 MiB of slots
  size_t slotLimit_ = SIZE_MAX;              // after a compaction; twice that before the next
};

// The mean linear colour of summed pieces, in units of 1/65535.
std::array<uint16_t, 3> meanColour(const ColourSum& sum);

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
