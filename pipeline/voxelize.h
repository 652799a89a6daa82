#pragma once
// Triangles -> voxels, in double precision in voxel units (docs/robustness.md
// states the rules). Modes:
//   conservative  every voxel whose closed cube touches the triangle
//                 (26-separating); fast path with an error bound, ambiguous
//                 triangle/voxel pairs decided by exact predicates, so it
//                 agrees with `exact` voxel for voxel
//   thin          one voxel per column along the triangle's dominant axis
//                 (6-separating, Schwarz and Seidel 2010)
//   sample        the seed's method: rays along the three axes through voxel
//                 centres; a voxel is set where a ray crosses the triangle
//   exact         the oracle: CGAL's exact triangle/cube test on every candidate
// Fill::Solid sets the voxels whose centre lies inside the closed mesh
// (parity along z scanlines through voxel centres) instead of the surface.
#include <array>
#include <span>
#include <string>

#include "core/vector.h"
#include "core/voxel_set.h"
#include "core/world.h"
#include "formats/mesh/mesh.h"
#include "formats/mesh/triangle_stream.h"
#include "pipeline/brick_map.h"
#include "pipeline/voxel_colour.h"

namespace svodag {

enum class VoxelMode { Conservative, Thin, Sample, Exact };
enum class Fill { Surface, Solid };

std::string modeName(VoxelMode mode);
VoxelMode parseMode(const std::string& name);  // throws Error (Usage)
Fill parseFill(const std::string& name);

// A cubic grid of 2^depth voxels per axis whose corner is the bounds' minimum
// and whose edge is the bounds' largest extent. Refuses (Error Input, naming
// `name`) a voxel size whose arithmetic would lose precision: subnormal (the
// grid itself rounded), or finer than the spacing of doubles at the bounds'
// coordinates (docs/robustness.md, "Units and precision").
WorldTransform fitGrid(const Bounds& bounds, int depth, const std::string& name);

// The smallest depth (>= kMinDepth) whose grid at this voxel size holds the
// bounds; throws when that exceeds kMaxDepth.
int depthForVoxelSize(const Bounds& bounds, double voxelSize, const std::string& name);

struct VoxelizeStats {
  uint64_t triangles = 0;
  uint64_t candidatePairs = 0;  // triangle/voxel pairs the fast path decided or deferred (thin,
                                // sample, solid fill: columns tested)
  uint64_t exactTests = 0;      // pairs sent to the exact predicate
  uint64_t rows = 0;            // rows of columns walked (each clips the triangle to its slab)
  uint64_t crossings = 0;       // solid fill: scanline crossings
  uint64_t openRays = 0;        // solid fill: rays skipped for an odd number of crossings
};

// A box of cells, bounds inclusive.
struct CellRange {
  int64_t lo[3], hi[3];
  bool empty() const { return lo[0] > hi[0] || lo[1] > hi[1] || lo[2] > hi[2]; }
};

class Voxelizer {
 public:
  Voxelizer(const WorldTransform& transform, int depth, VoxelMode mode, Fill fill = Fill::Surface);

  // Sets only the voxels inside [lo, hi] (inclusive, in grid cells): a tile
  // of the grid. Every voxel is decided as without the window, so the tiles'
  // voxels together are exactly the whole grid's. Solid fill takes the
  // crossings of the window's rays at every height.
  void setWindow(const std::array<int64_t, 3>& lo, const std::array<int64_t, 3>& hi);

  // A bound on the bytes this voxelizer's voxels, solid fill's ray
  // crossings and (each on its own) colour sums may take; beyond it add or finish throws
  // MemoryShareExceeded (a few triangles across a deep grid set more voxels than any budget).
  void setMemoryLimit(uint64_t bytes);

  // Triangles in world coordinates.
  void add(std::span<const Triangle> triangles);

  // Colour (docs/colour.md): with it on, add() with colours also sums each
  // coloured triangle's colour into the voxels of the window it has area
  // in or touches. Surface fill only (Error Usage for solid). `textures`
  // (indexed by SurfaceColour::texture) must outlive the voxelizer.
  void enableColour(const std::vector<Texture>& textures);
  // `colours` parallel to `triangles` (TriangleStream::colours()).
  void add(std::span<const Triangle> triangles, std::span<const SurfaceColour> colours);
  // The colour sums of the cells the coloured triangles reach, one per cell,
  // by key; a voxel that no coloured triangle reaches has none. Taken out
  // once, after finish (or finishTogether): the triangles are walked there,
  // with the voxels known (before it, each cell's pieces are sorted: slower).
  std::vector<ColourSum> takeColourSums();
  static std::vector<ColourSum> takeColourSumsTogether(std::vector<Voxelizer>& shares);
  // After finish: the colour sums of the set's voxels, one per voxel in its
  // order (brick by brick, bit by bit), without keys or a sort; empty when
  // no coloured triangle was added.
  std::vector<VoxelSums> takeVoxelColourSums() { return colourSums_.takeDense(); }
  // One triangle already in voxel units.
  void addInVoxelUnits(const Vec3 v[3]);

  VoxelSet finish();
  const VoxelizeStats& stats() const { return stats_; }

  // Finishes voxelizers that each took a share of the same triangles (one
  // per thread): the union of their voxels, solid fill over all crossings.
  static VoxelSet finishTogether(std::vector<Voxelizer>& shares, VoxelizeStats* total);

 private:
  void conservative(const Vec3 v[3], bool exactOnly);
  void colourTriangle(const Vec3 v[3], const SurfaceColour& colour);
  // Walks the coloured triangles queued in `from` (this one or the shares of
  // finishTogether), their sums kept beside `bricks`, the sorted voxels.
  void colourQueued(const std::vector<Brick>& bricks, const std::vector<Voxelizer*>& from);
  void thin(const Vec3 v[3]);
  // Whether heights in [cLo, cHi] along axis c fall in cells of the window.
  bool cellsAlongCMeetWindow(double cLo, double cHi, double normalC, int c) const;
  void sample(const Vec3 v[3]);
  void collectCrossings(const Vec3 v[3]);
  void fillSolid();

  WorldTransform transform_;
  int depth_;
  int64_t gridSize_;
  VoxelMode mode_;
  Fill fill_;
  CellRange window_;
  BrickMap bricks_;
  struct Crossing {
    uint64_t column;  // x * gridSize + y
    double z;
  };
  std::vector<Crossing> crossings_;
  size_t crossingLimit_ = SIZE_MAX;
  VoxelizeStats stats_;
  const std::vector<Texture>* textures_ = nullptr;  // colour is on when set
  // A coloured triangle in voxel units, walked once the voxels are known.
  struct QueuedColour {
    Vec3 v[3];
    SurfaceColour colour;
  };
  std::vector<QueuedColour> colourQueue_;
  ColourSums colourSums_;
};

// Convenience for whole meshes in memory, on `threads` threads; the voxels
// do not depend on the thread count.
VoxelSet voxelizeMesh(const TriangleMesh& mesh, const WorldTransform& transform, int depth,
                      VoxelMode mode = VoxelMode::Conservative, Fill fill = Fill::Surface,
                      VoxelizeStats* stats = nullptr, int threads = 1);

// The separating-axis test in double precision (13 axes, zero axes skipped):
// a plain reference for tests; not exact near ties.
bool triangleTouchesVoxel(const Vec3& v0, const Vec3& v1, const Vec3& v2,
                          const std::array<int64_t, 3>& cell);

}  // namespace svodag
