#pragma once
// Triangles -> voxels. Conservative surface voxelization: a voxel is set when
// its closed cube touches the triangle (26-separating). Runs in double
// precision in voxel units.
#include <array>

#include "core/voxel_set.h"
#include "core/world.h"
#include "formats/mesh/mesh.h"

namespace svodag {

using Vec3 = std::array<double, 3>;

// A cubic grid of 2^depth voxels per axis whose corner is the bounds' minimum
// and whose edge is the bounds' largest extent.
WorldTransform fitGrid(const Bounds& bounds, int depth, const std::string& name);

// The grid for a given voxel size: the smallest depth (>= kMinDepth) whose
// grid holds the bounds; throws when that exceeds kMaxDepth.
int depthForVoxelSize(const Bounds& bounds, double voxelSize, const std::string& name);

VoxelSet voxelizeConservative(const TriangleMesh& mesh, const WorldTransform& transform, int depth);

// The separating-axis test of a triangle (in voxel units) against the closed
// unit cube at integer corner `cell`: 13 axes, zero axes skipped, so it is
// also right for degenerate triangles. The reference for the fast path.
bool triangleTouchesVoxel(const Vec3& v0, const Vec3& v1, const Vec3& v2, const std::array<int64_t, 3>& cell);

}  // namespace svodag
