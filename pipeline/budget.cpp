// The build's memory: what the machine has, what --memory may be, and the
// tile depth and tiles in flight that fit a budget.

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/morton.h"
#include "core/units.h"
#include "pipeline/budget.h"

namespace svodag {

namespace {

// Bytes one tile build needs per voxel of the tile's surface: bricks in the
// brick map, its sort scratch, the octree and the reduction's tables
// (measured: about 25 MB per tile of 1024^3 on the bunny at depth 16, whose
// tiles hold about 1 M voxels each; docs/scaling.md).
constexpr double kTileBytesPerFaceVoxel = 16.0;
// A surface crosses a tile of edge n in up to about 3 n^2 voxels.
constexpr double kFaceVoxelsPerTileFace = 3.0;
// A full brick of a solid tile: brick map, sort scratch, octree, reduction.
constexpr double kBytesPerSolidBrick = 64.0;
// What colour adds per voxel of a tile's surface (docs/colour.md): the
// 40-byte colour sums, up to four per voxel in their vector before it is
// compacted, each voxel's 16-bit colour, the 32-byte cell sums of every
// level (about 8/7 cells per voxel) and the file's triples (measured: about
// 80 MB more per tile of 317 K voxels, the head scan at depth 12).
constexpr double kColourBytesPerFaceVoxel = 256.0;

}  // namespace

TextureBudget textureBudgetOf(const MemoryPlan& plan) {
  return {plan.textures, "their " + mibText(plan.textures) + " of the " + mibText(plan.total) +
                             " --memory: give more --memory, or --no-colour"};
}

uint64_t defaultMemoryBudget() {
  return std::max<uint64_t>(machineMemory().bytes / 2, kMinimumMemoryBudget);
}

uint64_t parseMemoryBudget(const std::string& text, const std::string& what) {
  const uint64_t bytes = parseByteSize(text, what);
  if (bytes < kMinimumMemoryBudget)
    throw Error(ErrorKind::Usage, what + " " + text + ": below the " +
                                      mibText(kMinimumMemoryBudget) + " a build needs at least");
  if (const MachineMemory m = machineMemory(); bytes > m.bytes)
    throw Error(ErrorKind::Usage,
                what + " " + text + ": more than " + m.source + ", " + mibText(m.bytes));
  return bytes;
}

uint64_t parseByteSize(const std::string& text, const std::string& what) {
  size_t used = 0;
  double value = 0;
  try {
    value = std::stod(text, &used);
  } catch (...) {
    used = 0;
  }
  const std::string unit = text.substr(used);
  double scale = 1;
  if (unit == "K" || unit == "k" || unit == "KiB")
    scale = 1024.0;
  else if (unit == "M" || unit == "m" || unit == "MiB")
    scale = 1024.0 * 1024;
  else if (unit == "G" || unit == "g" || unit == "GiB")
    scale = 1024.0 * 1024 * 1024;
  else if (unit == "T" || unit == "t" || unit == "TiB")
    scale = 1024.0 * 1024 * 1024 * 1024;
  else if (!unit.empty())
    used = 0;
  if (used == 0 || !(value > 0) || value * scale > 1e18)
    throw Error(ErrorKind::Usage, what + ": '" + text + "' is not a size (for example 512M, 2G)");
  return uint64_t(value * scale);
}

namespace {

// Worst-case bytes of one tile build of depth k: a surface crosses a tile
// in about 3 n^2 voxels; a solid tile can be full (2^(3k-6) bricks).
double tileBytes(int k, bool solid, bool colour) {
  const double perVoxel = kTileBytesPerFaceVoxel + (colour ? kColourBytesPerFaceVoxel : 0.0);
  return solid ? kBytesPerSolidBrick * std::pow(2.0, 3 * k - 6)
               : perVoxel * kFaceVoxelsPerTileFace * std::pow(4.0, k);
}

}  // namespace

int chooseTileDepth(int depth, uint64_t memoryBudget, int threads, bool solid, bool colour) {
  const double perTile = double(MemoryPlan::of(memoryBudget, colour).tiles) / std::max(1, threads);
  int k = kMinDepth;
  while (k < depth && tileBytes(k + 1, solid, colour) <= perTile) ++k;
  // At least 512 tiles' worth of grid when the grid allows it, so that the
  // threads have many tiles to share; at most 8^6 tiles for surfaces, 8^7
  // for solid fill (the merge's cost per tile, and the scan of bins, grow
  // with their number; solid tiles need the smaller size more).
  k = std::min(k, std::max(kMinDepth, depth - 3));
  while (depth - k > (solid ? 7 : 6) && k < depth) ++k;
  return k;
}

int tileThreads(int tileDepth, uint64_t memoryBudget, int threads, bool solid, bool colour) {
  // Fewer tiles at once when tiles had to be larger than the budget's share.
  const double fit =
      double(MemoryPlan::of(memoryBudget, colour).tiles) / tileBytes(tileDepth, solid, colour);
  return std::clamp(int(fit), 1, std::max(1, threads));
}

}  // namespace svodag
