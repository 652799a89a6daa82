#pragma once
// Rays through the DAG in place (its levels as stored in the .svdag file),
// and through the seed paper's SVO encodings, by one stack-based traversal
// (render/traverse.h states its numerics): children front to back, every
// empty node crossed in one step, 4x4x4 leaves walked as two more 2x2x2
// levels. Steps go to face neighbours only (a ray through an edge or a
// corner visits the cubes that touch it there), so no voxel the ray touches
// is skipped, whatever its direction: rays parallel to an axis, starting
// inside the grid, or grazing faces and edges. A ray that runs exactly in a
// grid plane x = k (zero x direction) belongs to the cells [k, k+1) on that
// axis, so a ray along the face between two voxels sees one of them, and a
// ray along an outer face of a solid sees it on one side only.
#include <algorithm>
#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>

#include "core/dag.h"
#include "core/error.h"
#include "formats/encodings.h"

namespace svodag {

class ColourAttribute;  // formats/colour_attribute.h

struct RayHit {
  bool hit = false;
  double t = 0;                    // distance along the (unnormalized) direction
  std::array<int64_t, 3> voxel{};  // the voxel hit (the lowest corner of the cube, with a cone)
  int64_t cubeSize = 1;            // 1, or the edge of the cube a cone stopped at
  int axis = 0;        // the face it was entered through: normal = -sign(dir[axis]) e_axis
  int normalSign = 0;  // +1 or -1; 0 when the ray starts inside the voxel
  uint64_t steps = 0;  // traversal steps (children entered or crossed)
  // The hit cell's rank among its level's cells (Morton order), where
  // Tracer::traceManyRanked found it from the walk's path; colourAt reads
  // it instead of walking from the root. kNoRank: not found so.
  uint64_t rank = kNoRank;
  static constexpr uint64_t kNoRank = ~uint64_t{0};
};

constexpr double kNoLimit = std::numeric_limits<double>::infinity();

// A box of voxels [lo, hi) that holds every set voxel (a few levels' cubes
// coarse): rays are clipped to it before the traversal starts, so a ray
// that misses the model takes no step.
struct VoxelBox {
  std::array<int64_t, 3> lo{}, hi{};
  bool empty() const { return !(lo[0] < hi[0] && lo[1] < hi[1] && lo[2] < hi[2]); }
};

// Origin and direction in voxel units of the grid (world -> voxel is the
// file's transform). A direction may have zero components; not all three.
// Only hits at t <= tMax count (shadow and occlusion rays stop early).
RayHit traceRay(const DagView& dag, const std::array<double, 3>& origin,
                const std::array<double, 3>& direction, double tMax = kNoLimit);

// The rays origin(i) + t * direction(i), i < size(), as traced together:
// each of the two spans holds one element per ray, or a single one that
// every ray shares (primary rays share the eye, shadow rays the sun's
// direction). Both spans must outlive the batch.
class RayBatch {
 public:
  RayBatch(std::span<const std::array<double, 3>> origins,
           std::span<const std::array<double, 3>> directions)
      : origins_(origins.data()),
        directions_(directions.data()),
        size_(std::max(origins.size(), directions.size())),
        originStride_(origins.size() == 1 ? 0 : 1),
        directionStride_(directions.size() == 1 ? 0 : 1) {
    if (origins.empty() || directions.empty()) size_ = 0;
    if ((origins.size() != 1 && origins.size() != size_) ||
        (directions.size() != 1 && directions.size() != size_))
      throw Error(ErrorKind::Internal, "RayBatch: " + std::to_string(origins.size()) +
                                           " origins for " + std::to_string(directions.size()) +
                                           " directions");
  }
  size_t size() const { return size_; }
  const std::array<double, 3>& origin(size_t i) const { return origins_[i * originStride_]; }
  const std::array<double, 3>& direction(size_t i) const {
    return directions_[i * directionStride_];
  }

 private:
  const std::array<double, 3>* origins_;
  const std::array<double, 3>* directions_;
  size_t size_, originStride_, directionStride_;
};

// One structure to trace, whatever its encoding: the renderer takes this.
class Tracer {
 public:
  virtual ~Tracer() = default;
  virtual int depth() const = 0;
  // With coneSlope > 0 the ray is a cone of that width per unit of t (a
  // pixel's footprint): it stops at the first non-empty cube no wider than
  // the cone there, instead of going down to the voxel. 0: exact voxels.
  // With tMin > 0 the ray starts at that distance: the hits are the same
  // as from 0 when tMin is a beamStart bound for a pyramid holding the ray
  // (with a cone, one found on cubes no smaller than any the cone can stop
  // at: coneSlope times the farthest hit).
  virtual RayHit trace(const std::array<double, 3>& origin, const std::array<double, 3>& direction,
                       double tMax = kNoLimit, double coneSlope = 0, double tMin = 0) const = 0;
  // The rays of a batch, all with the same tMax, cone and tMin, into
  // hits[i] (one per ray): the same hits as trace() ray by ray, in as many
  // steps or fewer. The tree tracers start the rays in the deepest node
  // that holds all their start points (for a pixel's AO rays, the node
  // beside the voxel they leave), and walk several at once
  // (makeDagTracer's `interleave`): a few a step at a time, so that one
  // ray's cache misses overlap another's steps, or, for the tracing layout,
  // in the lanes of vector registers. Rays that start near each other gain
  // most: a beam of primary rays, or the shadow rays from its hits.
  virtual void traceMany(const RayBatch& rays, double tMax, double coneSlope, double tMin,
                         std::span<RayHit> hits) const {
    if (hits.size() < rays.size())
      throw Error(ErrorKind::Internal, "traceMany: fewer hits than rays");
    for (size_t i = 0; i < rays.size(); ++i)
      hits[i] = trace(rays.origin(i), rays.direction(i), tMax, coneSlope, tMin);
  }
  // traceMany, and where the tracer has colours (setColours) and walks the
  // file's own levels (the .svdag in place, plain or compact), each hit's
  // cell rank from the path the walk took to it (RayHit::rank), for
  // colourAt: primary rays that are shaded with colours. Elsewhere, only
  // traceMany.
  virtual void traceManyRanked(const RayBatch& rays, double tMax, double coneSlope, double tMin,
                               std::span<RayHit> hits) const {
    traceMany(rays, tMax, coneSlope, tMin, hits);
  }
  bool hasColours() const { return colours_ != nullptr; }
  // A distance from `origin` within which no set voxel lies in the pyramid
  // spanned by the four unit directions `corners` (in order around it),
  // found on non-empty cubes of `cellSize` voxels (a power of two: larger is
  // cheaper and looser); infinity when no set voxel lies in the pyramid, so
  // that no ray inside it hits. Rays of one tile of pixels share it and
  // skip the empty space before it (Laine and Karras's beam optimization,
  // made exact). A tracer that cannot tell returns 0.
  virtual double beamStart(const std::array<double, 3>& origin,
                           const std::array<std::array<double, 3>, 4>& corners,
                           int64_t cellSize) const {
    return 0;
  }
  // The set voxels of the 8x8x8 voxels from `corner` (each coordinate a
  // multiple of 4): its eight 4x4x4 bricks in octant order (x the low bit),
  // each as the leaf level's 64-bit mask (core/dag.h: bit 8 * group +
  // voxel, each an octant of 2x2x2), 0 where empty or outside the grid.
  // What smooth normals are estimated from (render/shading.h): one descent
  // for the eight. A tracer that cannot tell returns nothing, and its
  // pictures keep face normals.
  virtual std::optional<std::array<uint64_t, 8>> bricksAt(
      const std::array<int64_t, 3>& corner) const {
    return std::nullopt;
  }
  // The colour (linear RGB in [0, 1]) of the cell a primary ray hit (the
  // voxel, or the cube a cone stopped at), where the structure carries
  // colours: by default those given to setColours; nothing without.
  // Lambert shading takes it as the surface's albedo.
  virtual std::optional<std::array<float, 3>> colourAt(const RayHit& hit) const;
  // The colour attribute of the file traced (formats/colour_attribute.h),
  // which must outlive the tracer as its levels do; null: none.
  void setColours(std::shared_ptr<const ColourAttribute> colours) { colours_ = std::move(colours); }
  const ColourAttribute* colours() const { return colours_.get(); }
  // Bytes the traversal reads (the encoding, plus any index it needs).
  virtual uint64_t bytes() const = 0;
  // What rays are clipped to: cubes of 1/128 of the grid (VoxelBox).
  virtual const VoxelBox& bounds() const = 0;
  // The smallest box that holds every set voxel, what a fit camera frames
  // (found in at most the tree's nodes, not its voxels).
  virtual const VoxelBox& occupied() const = 0;

 private:
  std::shared_ptr<const ColourAttribute> colours_;
};

// InPlace traces the .svdag levels where they lie (memory-mapped: nothing
// is copied). Tracing first copies the DAG into a layout made for the
// traversal (about twice the bytes, a pass over the DAG to build; bytes()
// says how many): each child's entry carries its child mask, the bricks sit
// in their parents' entries, and nodes are in depth-first order, so entering
// a child is one memory access instead of two or three.
enum class DagLayout { InPlace, Tracing };
//
// `interleave`: how many rays traceMany() walks at once, 1 to 4, one step
// of each in turn; 0 lets the tracer choose: for the tracing layout on a
// processor with AVX2, exact rays go four at a time through the lanes of
// vector registers (the same hits and steps, faster); otherwise, and for
// rays with a cone, 4 walks in turn for a DAG far larger than the
// last-level cache (where they wait on memory), else 1.
std::unique_ptr<Tracer> makeDagTracer(const DagView& dag, DagLayout layout = DagLayout::InPlace,
                                      int interleave = 0);

// Over the bytes of encodeXxx (formats/encodings.h) for a grid of `depth`,
// which must outlive the tracer and be a valid encoding (decode() checks).
// The breadth-first SVO stores child masks only; to find a child the tracer
// keeps a rank index (one u64 per 8 nodes: the children before them), which
// bytes() counts. Encoding::MaskPointerDag is the .svdag levels again.
std::unique_ptr<Tracer> makeEncodedTracer(Encoding encoding, std::span<const uint8_t> bytes,
                                          int depth);

}  // namespace svodag
