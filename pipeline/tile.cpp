#include "pipeline/tile.h"
#include "pipeline/json_text.h"

#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/svo.h"
#include "formats/svdag.h"
#include "core/reduce.h"
#include "formats/file_io.h"

namespace svodag {

TileOutcome buildTile(const TileGrid& grid, uint64_t tile, const TriangleBins& bins, uint64_t bin,
                      const WorldTransform& transform, VoxelMode mode, Fill fill,
                      const std::string& path, uint64_t memoryShare, const TileColourJob* colour) {
  Voxelizer voxelizer(transform, grid.depth, mode, fill);
  if (memoryShare > 0) voxelizer.setMemoryLimit(memoryShare);
  const auto first = grid.firstCell(tile);
  voxelizer.setWindow(first, grid.lastCell(tile));
  if (colour) {
    voxelizer.enableColour(*colour->textures);
    bins.readColoured(
        bin, [&](std::span<const Triangle> triangles, std::span<const SurfaceColour> colours) {
          // The bins and the textures' list are the partition's; a list cut
          // short by hand must not index past the textures.
          for (const SurfaceColour& c : colours)
            if (c.coloured && c.texture >= int64_t(colour->textures->size()))
              throw Error(ErrorKind::Format,
                          bins.path() + ": bin " + std::to_string(bin) +
                              ": a triangle of texture " + std::to_string(c.texture) +
                              ", the partition lists " + std::to_string(colour->textures->size()) +
                              " textures (remove the work directory or give --force)");
          voxelizer.add(triangles, colours);
        });
  } else {
    bins.read(bin, [&](std::span<const Triangle> triangles) { voxelizer.add(triangles); });
  }
  VoxelSet voxels = voxelizer.finish();
  TileOutcome outcome;
  outcome.voxelize = voxelizer.stats();
  if (voxels.bricks.empty()) return outcome;
  // The colours while the voxels still have their keys in the whole grid, as the sums do.
  if (colour)
    outcome.colours =
        writeTileColours(voxels, voxelizer.takeColourSums(), grid.tileDepth, colour->path);

  // Global brick keys are the tile's index followed by the key inside it.
  const int localBits = 3 * (grid.tileDepth - kBrickLog2);
  const uint64_t localMask = (uint64_t{1} << localBits) - 1;
  for (Brick& b : voxels.bricks) b.key &= localMask;
  voxels.depth = grid.tileDepth;
  outcome.voxels = voxels.voxelCount();

  Dag dag;
  {
    const Svo svo = buildSvo(voxels);
    voxels = {};
    for (const auto& level : svo.interior) outcome.svoNodes += level.size();
    outcome.svoNodes += svo.leaves.size();
    dag = reduceToDag(svo);
  }
  WorldTransform tileTransform = transform;
  for (int a = 0; a < 3; ++a)
    tileTransform.origin[a] = transform.origin[a] + double(first[a]) * transform.voxelSize;
  const nlohmann::json meta = {{"tool", "svodag"},
                               {"tool_version", SVODAG_VERSION},
                               {"tile", tile},
                               {"grid_depth", grid.depth},
                               {"tile_depth", grid.tileDepth}};
  // Unflushed: a rerun checks the tile against its journal checksum anyway,
  // and a flush per tile costs more than many tiles take to build.
  outcome.headerChecksum =
      writeSvdag(path, dag.view(), tileTransform, jsonText(meta),
                 {.flushToDisk = false, .afterSection = {}, .beforeRename = {}});
  outcome.fileBytes = fileBytes(path);
  return outcome;
}

}  // namespace svodag
