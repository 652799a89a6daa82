#include "formats/vdb.h"

#include <openvdb/openvdb.h>

#include <bit>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <fcntl.h>
#include <unistd.h>

#include "core/error.h"
#include "formats/vdb_bricks.h"

namespace svodag {

namespace {

void initializeOpenVdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

openvdb::MaskGrid::Ptr makeMaskGrid(const VoxelSet& voxels, const WorldTransform& transform, const std::string& name) {
  initializeOpenVdb();
  auto grid = openvdb::MaskGrid::create();
  grid->setName(name);
  auto xform = openvdb::math::Transform::createLinearTransform(transform.voxelSize);
  xform->postTranslate(openvdb::Vec3d(transform.origin[0] + 0.5 * transform.voxelSize,
                                      transform.origin[1] + 0.5 * transform.voxelSize,
                                      transform.origin[2] + 0.5 * transform.voxelSize));
  grid->setTransform(xform);
  grid->setGridClass(openvdb::GRID_UNKNOWN);
  grid->insertMeta("svodag_depth", openvdb::Int32Metadata(voxels.depth));
  activateVoxels(*grid, voxels);
  return grid;
}

void writeGrid(const openvdb::GridBase::Ptr& grid, const std::string& path) {
  try {
    openvdb::io::File file(path);
    file.write({grid});
    file.close();
  } catch (const openvdb::Exception& e) {
    throw Error(ErrorKind::Io, path + ": OpenVDB could not write the grid: " + e.what());
  }
}

}  // namespace

void exportVdb(const VoxelSet& voxels, const WorldTransform& transform, const std::string& path, const std::string& gridName) {
  checkCanonical(voxels, "OpenVDB export");
  const std::string temporary = path + ".tmp-" + std::to_string(::getpid());
  writeGrid(makeMaskGrid(voxels, transform, gridName), temporary);
  // OpenVDB writes through a stream; flush its bytes to disk before the rename.
  const int fd = ::open(temporary.c_str(), O_RDONLY | O_CLOEXEC);
  const bool flushed = fd >= 0 && ::fsync(fd) == 0;
  if (fd >= 0) ::close(fd);
  std::error_code ec;
  if (!flushed) {
    std::filesystem::remove(temporary, ec);
    throw Error(ErrorKind::Io, path + ": cannot flush the written grid to disk");
  }
  std::filesystem::rename(temporary, path, ec);
  if (ec) {
    std::filesystem::remove(temporary, ec);
    throw Error(ErrorKind::Io, path + ": cannot rename the finished file into place");
  }
}

VdbSizes measureVdb(const VoxelSet& voxels, const WorldTransform& transform, const std::string& scratchPath) {
  auto grid = makeMaskGrid(voxels, transform, "svodag");
  VdbSizes sizes;
  sizes.memUsageBytes = grid->memUsage();
  writeGrid(grid, scratchPath);
  sizes.fileBytes = std::filesystem::file_size(scratchPath);
  std::filesystem::remove(scratchPath);
  return sizes;
}

ImportedVolume importVdb(const std::string& path, const std::optional<std::string>& gridName) {
  initializeOpenVdb();
  openvdb::GridBase::Ptr grid;
  try {
    openvdb::io::File file(path);
    file.open();
    if (gridName) {
      if (!file.hasGrid(*gridName)) throw Error(ErrorKind::Input, path + ": no grid named '" + *gridName + "'");
      grid = file.readGrid(*gridName);
    } else {
      auto grids = file.getGrids();
      if (!grids || grids->empty()) throw Error(ErrorKind::Input, path + ": the file holds no grids");
      grid = (*grids)[0];
    }
    file.close();
  } catch (const openvdb::Exception& e) {
    throw Error(ErrorKind::Input, path + ": OpenVDB could not read the file: " + e.what());
  }
  const std::string where = path + ": grid '" + grid->getName() + "'";

  // world = index * M in OpenVDB's row-vector convention: the 3x3 part must
  // be voxelSize times the identity, the translation is row 3.
  const openvdb::math::Transform& xform = grid->transform();
  if (!xform.isLinear()) throw Error(ErrorKind::Input, where + ": the transform is not linear");
  const openvdb::Mat4d m = xform.baseMap()->getAffineMap()->getMat4();
  const double voxelSize = m(0, 0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (!(voxelSize > 0) || std::abs(m(i, j) - (i == j ? voxelSize : 0.0)) > 1e-12 * voxelSize)
        throw Error(ErrorKind::Input, where + ": the transform is not an axis-aligned uniform scale and translation");

  const openvdb::CoordBBox box = grid->evalActiveVoxelBoundingBox();
  if (box.empty()) throw Error(ErrorKind::Input, where + ": the grid has no active voxels");
  // Active tiles expand to voxels: refuse what would not fit in memory.
  const double memory = double(sysconf(_SC_PHYS_PAGES)) * double(sysconf(_SC_PAGE_SIZE));
  if (double(grid->activeVoxelCount()) * 8 > 0.5 * memory)
    throw Error(ErrorKind::Input, where + ": " + std::to_string(grid->activeVoxelCount()) +
                                      " active voxels are more than this machine can import in memory");
  openvdb::Coord shift(0, 0, 0);
  int depth = -1;
  const auto meta = grid->getMetadata<openvdb::Int32Metadata>("svodag_depth");
  if (meta && meta->value() >= kMinDepth && meta->value() <= kMaxDepth) {
    const int64_t limit = int64_t{1} << meta->value();
    if (box.min().x() >= 0 && box.min().y() >= 0 && box.min().z() >= 0 && box.max().x() < limit &&
        box.max().y() < limit && box.max().z() < limit)
      depth = meta->value();
  }
  if (depth < 0) {
    shift = box.min();
    // Extents in 64 bits: a hostile grid's bounds overflow OpenVDB's int32 dim().
    int64_t extent = 0;
    for (int a = 0; a < 3; ++a) extent = std::max(extent, int64_t(box.max()[a]) - int64_t(box.min()[a]) + 1);
    depth = kMinDepth;
    while (depth <= kMaxDepth && (int64_t{1} << depth) < extent) ++depth;
    if (depth > kMaxDepth)
      throw Error(ErrorKind::Input, where + ": active voxels span " + std::to_string(extent) + " voxels, more than 2^" +
                                        std::to_string(kMaxDepth));
  }

  ImportedVolume out;
  out.gridName = grid->getName();
  out.voxels.depth = depth;
  out.transform.voxelSize = voxelSize;
  for (int a = 0; a < 3; ++a) out.transform.origin[a] = m(3, a) + (double(shift[a]) - 0.5) * voxelSize;

  std::vector<uint64_t> keys;
  auto addVoxel = [&](const openvdb::Coord& c) {
    keys.push_back(mortonEncode({uint32_t(c.x() - shift.x()), uint32_t(c.y() - shift.y()), uint32_t(c.z() - shift.z())}));
  };
  const bool known = grid->apply<openvdb::GridTypes>([&](const auto& typed) {
    for (auto it = typed.tree().cbeginValueOn(); it; ++it) {
      if (it.isVoxelValue()) {
        addVoxel(it.getCoord());
      } else {
        const openvdb::CoordBBox tile = it.getBoundingBox();
        for (auto c = tile.begin(); c; ++c) addVoxel(*c);
      }
    }
  });
  if (!known) throw Error(ErrorKind::Input, where + ": grid type '" + grid->type() + "' is not supported");
  out.voxels = voxelSetFromKeys(depth, std::move(keys));
  return out;
}

}  // namespace svodag
