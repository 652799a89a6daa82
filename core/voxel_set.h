#pragma once
// A set of voxels in a 2^depth grid, held as 4x4x4 bricks: a brick is its
// Morton key (voxel key >> 6) and a 64-bit mask of the voxels it holds.
// Bricks are sorted by key, unique, and never empty; that canonical form is
// what every encoder takes and every decoder gives back.
#include <cstdint>
#include <string>
#include <vector>

#include "core/morton.h"

namespace svodag {

struct Brick {
  uint64_t key = 0;
  uint64_t mask = 0;
  friend bool operator==(const Brick&, const Brick&) = default;
};

struct VoxelSet {
  int depth = kMinDepth;
  std::vector<Brick> bricks;

  uint64_t voxelCount() const;
  friend bool operator==(const VoxelSet&, const VoxelSet&) = default;
};

// Checks depth range, key range, order, uniqueness and non-empty masks;
// throws svodag::Error (Internal) naming `what` when the set is not canonical.
void checkCanonical(const VoxelSet& set, const std::string& what);

// Merges bricks of equal key (OR of masks) in bricks already sorted by key,
// and drops empty ones: one linear pass.
void mergeEqualNeighbours(std::vector<Brick>& bricks);

// Builds the canonical set of the given voxel keys (any order, duplicates ok).
VoxelSet voxelSetFromKeys(int depth, std::vector<uint64_t> voxelKeys);

// Every voxel's key in ascending order (for tests and small sets).
std::vector<uint64_t> voxelKeys(const VoxelSet& set);

}  // namespace svodag
