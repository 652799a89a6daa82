// The VDB import's tail (svodag import --vdb): the voxels formats/vdb.h read
// become a .svdag file the way every build writes one.
#include "core/error.h"
#include "core/octree_index.h"
#include "core/reduce.h"
#include "core/svo.h"
#include "formats/colour_attribute.h"
#include "formats/svdag.h"
#include "formats/vdb.h"
#include "pipeline/build.h"
#include "pipeline/metadata.h"
#include "pipeline/octree_colours.h"

namespace svodag {

uint64_t writeImportedVolume(const ImportedVolume& volume, const std::string& vdbPath,
                             const std::string& output, int colourMaxError) {
  const bool coloured = !volume.colours.empty();
  const std::string meta = importMetadata(
      sourcesAt({vdbPath}), volume.voxels.depth, volume.transform.voxelSize, volume.gridName,
      volume.voxels.voxelCount(), coloured ? volume.colourGridName : "", colourMaxError);
  if (!coloured) {
    writeVoxels(output, volume.voxels, volume.transform, meta, nullptr);
    return volume.voxels.voxelCount();
  }
  checkColourError(colourMaxError);
  // The grid's colours are the voxels' (each known): every level above is
  // their mean, as a build's (docs/colour.md).
  const Dag dag = reduceToDag(buildSvo(volume.voxels));
  VoxelLinearColours voxels;
  voxels.rgb = volume.colours;
  voxels.known.assign(volume.colours.size(), 1);
  const std::vector<std::vector<Srgb8>> levels = colourLevelsOfPreorder(
      dag.view(), octreeColours(dag.view(), countOctreeNodes(dag.view()), voxels));
  WriteOptions write;
  for (const std::vector<Srgb8>& level : levels)
    write.colourLevels.push_back(
        {{reinterpret_cast<const uint8_t*>(level.data()), level.size() * sizeof(Srgb8)},
         {},
         level.size()});
  write.colourMaxError = colourMaxError;
  writeSvdag(output, dag.view(), volume.transform, meta, write);
  return volume.voxels.voxelCount();
}

}  // namespace svodag
