#pragma once
// The colour of a voxel (docs/colour.md): the area-weighted mean, in linear
// light, of the coloured surface inside the voxel's closed cube. The
// voxelizer clips each coloured triangle to each cell (Voxelizer::add with
// colours); this file integrates the colour over one such piece and sums
// the pieces per voxel in integers, so that the sums do not depend on the
// order of the triangles, the threads or the tiles.
#include <array>
#include <cstdint>
#include <vector>

#include "core/vector.h"
#include "formats/mesh/surface_colour.h"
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
  std::array<double, 3> barycentric(const Vec3& x) const;
  void integrateTriangle(const Vec3& p0, const Vec3& p1, const Vec3& p2, double area,
                         std::array<double, 3>& integral) const;

  Vec3 v0_, e1_, e2_;
  int u_ = 0, w_ = 1;  // the two axes the triangle is projected onto for barycentrics
  double det_ = 0;     // of that projection; 0 for a triangle without area there
  SurfaceColour colour_;
  const Texture* texture_ = nullptr;
};

// The pieces' sums, per voxel; added in any order, taken out sorted by key
// and reduced (one per voxel).
class ColourSums {
 public:
  void add(uint64_t voxelKey, double area, const std::array<double, 3>& integral);
  std::vector<ColourSum> takeSorted();
  // Several sums' union (the voxelizers of one job's threads).
  static std::vector<ColourSum> takeSortedUnion(std::vector<ColourSums*> parts);
  uint64_t bytes() const { return sums_.capacity() * sizeof(ColourSum); }

 private:
  static void reduce(std::vector<ColourSum>& sums);
  std::vector<ColourSum> sums_;
  size_t nextCompaction_ = size_t{1} << 16;
};

// The mean linear colour of summed pieces, in units of 1/65535.
std::array<uint16_t, 3> meanColour(const ColourSum& sum);

}  // namespace svodag
