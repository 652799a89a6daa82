#pragma once
// Rays through the DAG in place (its levels as stored in the .svdag file).
// A ray walks the grid voxel by voxel, but every empty node it meets is
// crossed in one step: at each step the ray's current voxel is looked up
// from the root, and the first empty node on the way down is the cube it
// leaves next. Steps go to a face-adjacent cube only (a ray through an edge
// or a corner takes zero-length steps through the neighbours), so no voxel
// the ray touches is ever skipped, whatever its direction: rays parallel to
// an axis, starting inside the grid, or grazing faces and edges. A ray that
// runs exactly in a grid plane x = k (zero x direction) belongs to the cells
// [k, k+1) on that axis, so a ray along the face between two voxels sees one
// of them, and a ray along an outer face of a solid sees it on one side only.
#include <array>
#include <cstdint>

#include "core/dag.h"

namespace svodag {

struct RayHit {
  bool hit = false;
  double t = 0;                          // distance along the (unnormalized) direction
  std::array<int64_t, 3> voxel{};        // the voxel hit
  int axis = 0;                          // the face it was entered through: normal = -sign(dir[axis]) e_axis
  int normalSign = 0;                    // +1 or -1; 0 when the ray starts inside the voxel
  uint64_t steps = 0;                    // cubes visited
};

// Origin and direction in voxel units of the grid (world -> voxel is the
// file's transform). A direction may have zero components; not all three.
RayHit traceRay(const DagView& dag, const std::array<double, 3>& origin, const std::array<double, 3>& direction);

}  // namespace svodag
