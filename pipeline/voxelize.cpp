#include "pipeline/voxelize.h"

#include <algorithm>
#include <bit>
#include <cmath>

#include "core/error.h"
#include "pipeline/brick_map.h"

namespace svodag {

WorldTransform fitGrid(const Bounds& bounds, int depth, const std::string& name) {
  if (depth < kMinDepth || depth > kMaxDepth)
    throw Error(ErrorKind::Usage, "--depth " + std::to_string(depth) + " outside [" + std::to_string(kMinDepth) + ", " +
                                      std::to_string(kMaxDepth) + "]");
  double extent = 0;
  for (int a = 0; a < 3; ++a) extent = std::max(extent, bounds.max[a] - bounds.min[a]);
  if (!(extent > 0)) throw Error(ErrorKind::Input, name + ": the mesh has zero extent; give --voxel-size");
  return {bounds.min, extent / double(uint64_t{1} << depth)};
}

int depthForVoxelSize(const Bounds& bounds, double voxelSize, const std::string& name) {
  if (!(voxelSize > 0) || !std::isfinite(voxelSize)) throw Error(ErrorKind::Usage, "--voxel-size must be a positive number");
  double extent = 0;
  for (int a = 0; a < 3; ++a) extent = std::max(extent, bounds.max[a] - bounds.min[a]);
  const double cells = extent / voxelSize;
  for (int depth = kMinDepth; depth <= kMaxDepth; ++depth)
    if (cells <= double(uint64_t{1} << depth)) return depth;
  throw Error(ErrorKind::Usage, name + ": --voxel-size " + std::to_string(voxelSize) + " needs more than 2^" +
                                    std::to_string(kMaxDepth) + " voxels per axis");
}

namespace {

Vec3 sub(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

double sign(double v) { return v > 0 ? 1.0 : v < 0 ? -1.0 : 0.0; }

// Edge functions of a triangle projected onto the plane of axes (a, b), for
// the unit square at (pa, pb) (Schwarz and Seidel 2010, "Fast parallel
// surface and solid voxelization on GPUs", section 3.1). The square touches
// the projection iff every edge function is >= 0. With orientation 0 (the
// triangle is perpendicular to the plane) every test passes, which is right:
// those edge axes are then parallel to the triangle's normal.
struct ProjectedEdges {
  double na[3], nb[3], d[3];

  ProjectedEdges(const Vec3 v[3], int a, int b, double orientation) {
    for (int i = 0; i < 3; ++i) {
      const Vec3 e = sub(v[(i + 1) % 3], v[i]);
      na[i] = -e[b] * orientation;
      nb[i] = e[a] * orientation;
      d[i] = -(na[i] * v[i][a] + nb[i] * v[i][b]) + std::max(0.0, na[i]) + std::max(0.0, nb[i]);
    }
  }
  bool touches(double pa, double pb) const {
    return na[0] * pa + nb[0] * pb + d[0] >= 0 && na[1] * pa + nb[1] * pb + d[1] >= 0 && na[2] * pa + nb[2] * pb + d[2] >= 0;
  }
};

struct VoxelRange {
  int64_t lo[3], hi[3];
  bool empty() const { return lo[0] > hi[0] || lo[1] > hi[1] || lo[2] > hi[2]; }
};

// Voxels whose closed cube meets the triangle's bounding box: a coordinate
// exactly on a grid plane k touches the voxels k-1 and k.
VoxelRange touchedRange(const Vec3 v[3], int64_t gridSize) {
  VoxelRange r;
  for (int a = 0; a < 3; ++a) {
    const double lo = std::min({v[0][a], v[1][a], v[2][a]});
    const double hi = std::max({v[0][a], v[1][a], v[2][a]});
    r.lo[a] = std::max<int64_t>(0, int64_t(std::ceil(lo)) - 1);
    r.hi[a] = std::min<int64_t>(gridSize - 1, int64_t(std::floor(hi)));
  }
  return r;
}

void voxelizeTriangle(const Vec3 v[3], int64_t gridSize, BrickMap& out) {
  // Far outside the grid (or NaN, which readers reject): nothing to do.
  for (int a = 0; a < 3; ++a) {
    const double lo = std::min({v[0][a], v[1][a], v[2][a]}), hi = std::max({v[0][a], v[1][a], v[2][a]});
    if (!(hi >= 0) || !(lo <= double(gridSize))) return;
  }
  const VoxelRange range = touchedRange(v, gridSize);
  if (range.empty()) return;
  const Vec3 n = cross(sub(v[1], v[0]), sub(v[2], v[0]));
  if (n[0] == 0 && n[1] == 0 && n[2] == 0) {
    // Zero area: a segment or a point. The full separating-axis test.
    for (int64_t x = range.lo[0]; x <= range.hi[0]; ++x)
      for (int64_t y = range.lo[1]; y <= range.hi[1]; ++y)
        for (int64_t z = range.lo[2]; z <= range.hi[2]; ++z)
          if (triangleTouchesVoxel(v[0], v[1], v[2], {x, y, z})) out.set(x, y, z);
    return;
  }
  // Walk columns along the axis c where the normal is largest: the plane
  // gives each column's span along c directly.
  const int c = std::abs(n[0]) >= std::abs(n[1]) && std::abs(n[0]) >= std::abs(n[2]) ? 0 : std::abs(n[1]) >= std::abs(n[2]) ? 1 : 2;
  const int a = (c + 1) % 3, b = (c + 2) % 3;
  const ProjectedEdges columnTest(v, a, b, sign(n[c]));
  const ProjectedEdges testBC(v, b, c, sign(n[a]));
  const ProjectedEdges testCA(v, c, a, sign(n[b]));
  const double planeOffset = dot(n, v[0]);
  int64_t cell[3];
  for (int64_t pa = range.lo[a]; pa <= range.hi[a]; ++pa) {
    for (int64_t pb = range.lo[b]; pb <= range.hi[b]; ++pb) {
      if (!columnTest.touches(double(pa), double(pb))) continue;
      // The plane's height along c at the four corners of the column.
      double lo = INFINITY, hi = -INFINITY;
      for (int corner = 0; corner < 4; ++corner) {
        const double ca = double(pa + (corner & 1)), cb = double(pb + (corner >> 1));
        const double t = (planeOffset - n[a] * ca - n[b] * cb) / n[c];
        lo = std::min(lo, t);
        hi = std::max(hi, t);
      }
      const int64_t first = std::max<int64_t>(range.lo[c], int64_t(std::ceil(lo)) - 1);
      const int64_t last = std::min<int64_t>(range.hi[c], int64_t(std::floor(hi)));
      cell[a] = pa;
      cell[b] = pb;
      for (int64_t pc = first; pc <= last; ++pc) {
        if (!testBC.touches(double(pb), double(pc)) || !testCA.touches(double(pc), double(pa))) continue;
        cell[c] = pc;
        out.set(cell[0], cell[1], cell[2]);
      }
    }
  }
}

}  // namespace

bool triangleTouchesVoxel(const Vec3& v0, const Vec3& v1, const Vec3& v2, const std::array<int64_t, 3>& cell) {
  const Vec3 centre = {double(cell[0]) + 0.5, double(cell[1]) + 0.5, double(cell[2]) + 0.5};
  const Vec3 w[3] = {sub(v0, centre), sub(v1, centre), sub(v2, centre)};
  const Vec3 e[3] = {sub(w[1], w[0]), sub(w[2], w[1]), sub(w[0], w[2])};
  auto separates = [&](const Vec3& axis) {
    const double r = 0.5 * (std::abs(axis[0]) + std::abs(axis[1]) + std::abs(axis[2]));
    const double p0 = dot(w[0], axis), p1 = dot(w[1], axis), p2 = dot(w[2], axis);
    return std::min({p0, p1, p2}) > r || std::max({p0, p1, p2}) < -r;
  };
  for (int k = 0; k < 3; ++k) {
    Vec3 axis{0, 0, 0};
    axis[k] = 1;
    if (separates(axis)) return false;
    for (int i = 0; i < 3; ++i)
      if (separates(cross(e[i], axis))) return false;
  }
  return !separates(cross(e[0], e[1]));
}

VoxelSet voxelizeConservative(const TriangleMesh& mesh, const WorldTransform& transform, int depth) {
  const int64_t gridSize = int64_t{1} << depth;
  BrickMap bricks(mesh.triangles.size());
  for (const auto& t : mesh.triangles) {
    Vec3 v[3];
    for (int k = 0; k < 3; ++k)
      for (int axis = 0; axis < 3; ++axis) v[k][axis] = (mesh.vertices[t[k]][axis] - transform.origin[axis]) / transform.voxelSize;
    voxelizeTriangle(v, gridSize, bricks);
  }
  VoxelSet set;
  set.depth = depth;
  set.bricks = bricks.takeSorted();
  return set;
}

}  // namespace svodag
