#pragma once
// The colour of a voxel (docs/colour.md): the area-weighted mean, in linear
// light, of the coloured surface inside the voxel's closed cube. The
// voxelizer clips each coloured triangle to each cell (Voxelizer::add with
// colours); this file integrates the colour over one such piece and sums
// the pieces per voxel in integers, so that the sums do not depend on the
// order of the triangles, the threads or the tiles.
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
#include "pipeline/texture.h"

namespace svodag {

// A voxel's summed pieces: `weight` in units of 2^-20 voxel^2 (plus one per
// piece, so a voxel that the surface only touches along an edge or at a point
// still gets the mean of those contacts), `rgb` the weights times the pieces'
// mean linear colours in units of 1/65535.
struct ColourSum {
  uint64_t key = 0;  // the voxel's Morton key
  uint64_t weight = 0;
  uint64_t rgb[3] = {0, 0, 0};
  friend bool operator==(const ColourSum&, const ColourSum&) = default;
};

inline constexpr double kColourAreaUnit = 0x1p-20;

// One coloured triangle in voxel units.
class TriangleColour {
 public:
  TriangleColour(const Vec3 v[3], const SurfaceColour& colour,
                 const std::vector<Texture>& textures);

  // The piece p[0..count) (a convex polygon in the triangle's plane, inside
  // the triangle): its area in voxel^2 and its colour integrated over it
  // (the colour at its vertices' mean when it has no area).
  void integrate(const Vec3* p, int count, double& area, std::array<double, 3>& integral) const;

  // The colour at a point of the triangle, the texture read on `level`.
  LinearRgb at(const Vec3& x, double level) const;

 private:
  // Inlined into integrate (the per-piece path; `at` is for callers outside).
  [[gnu::always_inline]] std::array<double, 3> barycentric(const Vec3& x) const;
  [[gnu::always_inline]] LinearRgb colourAt(const std::array<double, 3>& b, double level) const;
  // The texture coordinates' difference between two points, in texels.
  [[gnu::always_inline]] std::array<double, 2> texelsBetween(const std::array<double, 3>& ba,
                                                             const std::array<double, 3>& bb) const;
  [[gnu::always_inline]] void integrateTriangle(const Vec3& p0, const Vec3& p1, const Vec3& p2,
                                                double area, std::array<double, 3>& integral) const;

  Vec3 v0_, e1_, e2_;
  int u_ = 0, w_ = 1;  // the two axes the triangle is projected onto for barycentrics
  double det_ = 0;     // of that projection; 0 for a triangle without area there
  SurfaceColour colour_;
  const Texture* texture_ = nullptr;
};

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

  void add(uint64_t voxelKey, double area, const std::array<double, 3>& integral) {
    const uint64_t weight = uint64_t(std::llround(area / kColourAreaUnit)) + 1;
    uint64_t rgb[3];
    for (int k = 0; k < 3; ++k) {
      const double mean = area > 0 ? integral[size_t(k)] / area : integral[size_t(k)];
      rgb[k] = weight * uint64_t(std::llround(std::clamp(mean, 0.0, 1.0) * 65535));
    }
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
