#pragma once
// OpenVDB interop: our voxels as the active voxels of an OpenVDB grid and
// back. OpenVDB's index space is cell-centred, so the grid's transform maps
// index (i, j, k) to the centre of our voxel (i, j, k):
//   world = origin + (index + 0.5) * voxelSize.
// OpenVDB headers stay inside vdb.cpp.
#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/dag.h"
#include "core/voxel_set.h"
#include "core/world.h"
#include "formats/mesh/surface_colour.h"

namespace svodag {

// BoolGrid is what most readers take (OpenVDB's Python module, Blender,
// most tools built on pyopenvdb); MaskGrid is the smaller in memory, and
// Houdini and the C++ library read it. Active voxels are the voxels; a
// BoolGrid's active voxels hold true.
enum class VdbGridType { Bool, Mask };
VdbGridType parseVdbGridType(const std::string& name);  // "bool" or "mask"; Error(Usage) otherwise

// OpenVDB refuses a transform whose scale's determinant is below 3e-15
// (a voxel under about 1.44e-5 units). A smaller voxel is written in scaled
// units: coordinates times 2^k, the least k that makes the voxel at least
// 2^-16, with 2^-k in the grid's metadata ("svodag_world_scale": true world
// = file world * scale); import applies it. Powers of two keep it exact.
constexpr double kSmallestVdbVoxel = 1.0 / 65536;

// The colour grid's name, export's and import's default (docs/format.md, section 10).
inline constexpr const char* kVdbColourGrid = "colour";

// Writes a grid named `gridName` with the voxels active; the depth goes
// into the grid's metadata ("svodag_depth") so that import restores the grid.
// With `colours` (one per voxel, in the set's Morton order) a Vec3SGrid
// named kVdbColourGrid follows it: the same transform and active voxels,
// each holding its colour in linear light (srgb8ToLinear of each channel).
void exportVdb(const VoxelSet& voxels, const WorldTransform& transform, const std::string& path,
               const std::string& gridName = "svodag", VdbGridType type = VdbGridType::Bool,
               std::span<const Srgb8> colours = {});

// What an OpenVDB grid of the DAG's voxels takes in memory, counted from the
// DAG before any of it is built: every distinct leaf node (8^3), internal
// node (128^3, 4096^3) and root entry that holds a voxel, at OpenVDB's own
// node sizes. Isolated bricks each pay for their nodes (a 4096^3 internal
// node alone is 270 KB); countTree gives the counts from paths per node.
uint64_t vdbGridBytes(const DagView& dag, VdbGridType type);
// The same from the tree's counts (countTree, or countCompactTree of a compact file).
uint64_t vdbGridBytes(const TreeCounts& counts, int depth, VdbGridType type);
// The same for the colour grid (a Vec3SGrid of the same voxels).
uint64_t vdbColourGridBytes(const TreeCounts& counts, int depth);

struct ImportedVolume {
  VoxelSet voxels;
  WorldTransform transform;
  std::string gridName;  // as UTF-8: a byte of the file's name that is not is U+FFFD
  // From the colour grid, when there is one: each voxel's colour in 16-bit
  // linear light (the build's voxel precision), in the voxels' Morton order.
  std::vector<std::array<uint16_t, 3>> colours;
  std::string colourGridName;  // empty: no colour grid
};

// Takes the active voxels (and active tiles) of one grid of any standard
// type (BoolGrid and MaskGrid among them): the named one, or the first grid
// of the file other than `colourGrid` (kVdbColourGrid when nullopt; none
// other is an error; by name, as OpenVDB's File lists them); a name asked
// for that two grids have is an error. OpenVDB reads the file (a stream
// that throws at a read past its end: a file cut short) in a
// child process that streams the voxels back: a corrupt file that crashes OpenVDB, or asks it for
// more memory than there is, is Error(Input) "PATH: corrupt or unreadable OpenVDB file (...)", and
// svodag goes on. The transform must be an axis-aligned uniform scale and translation. Without
// svodag metadata the depth is the smallest that holds the active bounding box, whose minimum
// becomes voxel (0, 0, 0).
// The child may take `memoryLimit` bytes beyond what the process has mapped
// (its address space is limited to that), and a grid whose voxels would take
// more is refused. Its CPU time is limited too (a loop in a corrupt file:
// docs/robustness.md gives the budget; SVODAG_VDB_CPU_SECONDS sets its floor).
// Only the grids it takes are read where the file holds grid offsets.
// A grid named `colourGrid` (other than the mask's) gives the voxels'
// colours: a Vec3SGrid or Vec3DGrid of linear-light values whose linear
// transform places the corners of the mask's voxels within 1/1000 of a voxel
// of the mask's, active at every voxel of the mask (its other active voxels
// are left out); each channel finite and not negative, above 1 taken as 1.
// Another grid named like it but for case and spaces ("Colour ") is refused.
// Anything else is Error(Input) naming the file, the grid and the voxel. A
// file changed while it is read (size, times or inode) is Error(Io).
// Without such a grid (or with `colourGrid` nullopt) there is no colour.
ImportedVolume importVdb(const std::string& path, const std::optional<std::string>& gridName,
                         uint64_t memoryLimit,
                         const std::optional<std::string>& colourGrid = kVdbColourGrid);

struct VdbSizes {
  uint64_t memUsageBytes = 0;  // MaskGrid::memUsage() in memory
  uint64_t fileBytes = 0;      // the .vdb file OpenVDB writes with its default compression
};

// Measures the same voxels as an OpenVDB MaskGrid (the seed's comparison);
// `scratchPath` is written and removed.
VdbSizes measureVdb(const VoxelSet& voxels, const WorldTransform& transform,
                    const std::string& scratchPath);

}  // namespace svodag
