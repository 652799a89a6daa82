#pragma once
// Morton (Z-order) keys: bit 3i of the key is bit i of x, 3i+1 of y, 3i+2 of z.
// Depth 21 is the deepest grid whose keys fit in 64 bits (63 bits used).
#include <cstdint>

namespace svodag {

inline constexpr int kMaxDepth = 21;
// The leaves of the octree are 4x4x4 bricks, so the shallowest useful grid has
// one level of interior nodes above one brick level: 2^3 voxels per axis.
inline constexpr int kMinDepth = 3;
inline constexpr int kBrickLog2 = 2;  // brick edge is 2^2 = 4 voxels

struct VoxelCoord {
  uint32_t x = 0, y = 0, z = 0;
  friend bool operator==(const VoxelCoord&, const VoxelCoord&) = default;
};

constexpr uint64_t spreadBits3(uint64_t v) {
  v &= 0x1fffff;
  v = (v | v << 32) & 0x1f00000000ffffULL;
  v = (v | v << 16) & 0x1f0000ff0000ffULL;
  v = (v | v << 8) & 0x100f00f00f00f00fULL;
  v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
  v = (v | v << 2) & 0x1249249249249249ULL;
  return v;
}

constexpr uint32_t compactBits3(uint64_t v) {
  v &= 0x1249249249249249ULL;
  v = (v ^ (v >> 2)) & 0x10c30c30c30c30c3ULL;
  v = (v ^ (v >> 4)) & 0x100f00f00f00f00fULL;
  v = (v ^ (v >> 8)) & 0x1f0000ff0000ffULL;
  v = (v ^ (v >> 16)) & 0x1f00000000ffffULL;
  v = (v ^ (v >> 32)) & 0x1fffff;
  return static_cast<uint32_t>(v);
}

constexpr uint64_t mortonEncode(VoxelCoord c) {
  return spreadBits3(c.x) | spreadBits3(c.y) << 1 | spreadBits3(c.z) << 2;
}

constexpr VoxelCoord mortonDecode(uint64_t key) {
  return {compactBits3(key), compactBits3(key >> 1), compactBits3(key >> 2)};
}

// A voxel's Morton key splits into its brick's key (high bits) and the bit
// that the voxel has in the brick's 64-bit mask (low 6 bits): the bit order
// inside a brick is Morton order too, so bricks nest like octree nodes.
constexpr uint64_t brickKeyOfVoxel(uint64_t voxelKey) { return voxelKey >> 6; }
constexpr int brickBitOfVoxel(uint64_t voxelKey) { return static_cast<int>(voxelKey & 63); }

}  // namespace svodag
