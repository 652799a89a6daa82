// The VDB import's tail (svodag import --vdb): the voxels formats/vdb.h read
// become a .svdag file the way every build writes one.
#include "formats/vdb.h"
#include "pipeline/build.h"
#include "pipeline/metadata.h"

namespace svodag {

uint64_t writeImportedVolume(const ImportedVolume& volume, const std::string& vdbPath,
                             const std::string& output) {
  const std::string meta =
      importMetadata(sourcesAt({vdbPath}), volume.voxels.depth, volume.transform.voxelSize,
                     volume.gridName, volume.voxels.voxelCount());
  writeVoxels(output, volume.voxels, volume.transform, meta, nullptr);
  return volume.voxels.voxelCount();
}

}  // namespace svodag
