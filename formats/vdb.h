#pragma once
// OpenVDB interop: our voxels as the active voxels of an OpenVDB grid and
// back. OpenVDB's index space is cell-centred, so the grid's transform maps
// index (i, j, k) to the centre of our voxel (i, j, k):
//   world = origin + (index + 0.5) * voxelSize.
// OpenVDB headers stay inside vdb.cpp.
#include <cstdint>
#include <optional>
#include <string>

#include "core/voxel_set.h"
#include "core/world.h"

namespace svodag {

// Writes a MaskGrid named `gridName` with the voxels active; the depth goes
// into the grid's metadata ("svodag_depth") so that import restores the grid.
void exportVdb(const VoxelSet& voxels, const WorldTransform& transform, const std::string& path,
               const std::string& gridName = "svodag");

struct ImportedVolume {
  VoxelSet voxels;
  WorldTransform transform;
  std::string gridName;
};

// Takes the active voxels (and active tiles) of one grid of any standard
// type: the named one, or the first grid of the file. The transform must be
// an axis-aligned uniform scale and translation. Without svodag metadata the
// depth is the smallest that holds the active bounding box, whose minimum
// becomes voxel (0, 0, 0).
ImportedVolume importVdb(const std::string& path, const std::optional<std::string>& gridName = std::nullopt);

struct VdbSizes {
  uint64_t memUsageBytes = 0;  // MaskGrid::memUsage() in memory
  uint64_t fileBytes = 0;      // the .vdb file OpenVDB writes with its default compression
};

// Measures the same voxels as an OpenVDB MaskGrid; `scratchPath` is written and removed.
VdbSizes measureVdb(const VoxelSet& voxels, const WorldTransform& transform, const std::string& scratchPath);

}  // namespace svodag
