#include "formats/vdb.h"

#include <nlohmann/json.hpp>
#include <openvdb/io/GridDescriptor.h>
#include <openvdb/io/Stream.h>
#include <openvdb/io/io.h>
#include <openvdb/openvdb.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <fcntl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "core/child_limits.h"
#include "core/crash_point.h"
#include "core/error.h"
#include "formats/file_io.h"
#include "formats/vdb_bricks.h"

namespace svodag {

namespace {

void initializeOpenVdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

// The k of kSmallestVdbVoxel's rule: file coordinates are world * 2^k.
int scaleExponentFor(double voxelSize) {
  int k = 0;
  while (std::ldexp(voxelSize, k) < kSmallestVdbVoxel) ++k;
  return k;
}

template <class GridT>
typename GridT::Ptr makeGrid(const VoxelSet& voxels, const WorldTransform& transform,
                             const std::string& name, const std::string& path) {
  initializeOpenVdb();
  const int k = scaleExponentFor(transform.voxelSize);
  const double voxelSize = std::ldexp(transform.voxelSize, k);
  openvdb::Vec3d centre;
  for (int a = 0; a < 3; ++a) centre[a] = std::ldexp(transform.origin[a], k) + 0.5 * voxelSize;
  // OpenVDB recovers the scale as (origin + scale) - origin: an origin 2^52
  // voxels or more from zero leaves nothing of it.
  for (int a = 0; a < 3; ++a)
    if (!(std::abs(transform.origin[a]) < std::ldexp(transform.voxelSize, 52))) {
      char text[160];
      std::snprintf(text, sizeof text,
                    ": the origin %.17g lies 2^52 voxels (of %.17g) or more from 0, more than "
                    "OpenVDB's transform can hold",
                    transform.origin[a], transform.voxelSize);
      throw Error(ErrorKind::Usage, path + text);
    }
  auto grid = GridT::create();
  grid->setName(name);
  auto xform = openvdb::math::Transform::createLinearTransform(voxelSize);
  xform->postTranslate(centre);
  grid->setTransform(xform);
  grid->setGridClass(openvdb::GRID_UNKNOWN);
  grid->insertMeta("svodag_depth", openvdb::Int32Metadata(voxels.depth));
  if (k > 0) grid->insertMeta("svodag_world_scale", openvdb::DoubleMetadata(std::ldexp(1.0, -k)));
  activateVoxels(*grid, voxels, true);
  return grid;
}

// The colour grid beside `mask`: its transform and metadata, the colours
// (in the voxels' Morton order, the order forEachVoxelInLeaves visits them)
// in linear light.
openvdb::Vec3SGrid::Ptr makeColourGrid(const openvdb::GridBase& mask, const VoxelSet& voxels,
                                       std::span<const Srgb8> colours) {
  auto grid = openvdb::Vec3SGrid::create(openvdb::Vec3f(0, 0, 0));
  grid->setName(kVdbColourGrid);
  grid->setTransform(mask.transform().copy());
  grid->setGridClass(openvdb::GRID_UNKNOWN);
  grid->insertMeta("svodag_colour", openvdb::StringMetadata("linear"));
  size_t next = 0;
  forEachVoxelInLeaves(*grid, voxels, [&](auto& leaf, openvdb::Index offset) {
    const Srgb8& c = colours[next++];
    leaf.setValueOn(offset,
                    openvdb::Vec3f(srgb8ToLinear(c[0]), srgb8ToLinear(c[1]), srgb8ToLinear(c[2])));
  });
  return grid;
}

// io::File::write's own write (seekable: grid offsets, for a reader's random
// access) into a stream of ours: File never checks its stream after the
// grids, so a write that found the disk full went unseen.
class GridFileWriter : public openvdb::io::Archive {
 public:
  openvdb::io::Archive::Ptr copy() const override {
    return std::make_shared<GridFileWriter>(*this);
  }
  void writeTo(std::ostream& out, const openvdb::GridPtrVec& grids) const {
    Archive::write(out, grids, /*seekable=*/true);
  }
};

// Writes `path`; errors name `shown` (the output a temporary `path` becomes).
void writeGrid(const openvdb::GridPtrVec& grids, const std::string& path,
               const std::string& shown) {
  errno = 0;  // a failed stream says no errno: the system call's is read right after
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throwIoError(shown, "cannot create", errno != 0 ? errno : EIO);
  try {
    GridFileWriter().writeTo(out, grids);
  } catch (const openvdb::Exception& e) {
    throw Error(ErrorKind::Io, shown + ": OpenVDB could not write the grid: " + e.what(), errno);
  }
  out.close();
  if (!out) throwIoError(shown, "cannot write the grid", errno != 0 ? errno : EIO);
}

template <class GridT>
uint64_t gridBytes(const std::vector<uint64_t>& nodesPerLevel, int depth) {
  using Root = typename GridT::TreeType::RootNodeType;
  using Upper = typename Root::ChildNodeType;   // 4096^3
  using Lower = typename Upper::ChildNodeType;  // 128^3
  using Leaf = typename Lower::ChildNodeType;   // 8^3
  // A node of side 2^s is the DAG's node of level depth - s (one node when
  // the grid is smaller). Each is allocated on its own: 16 bytes of heap
  // header; a root entry is a std::map node of about 64 bytes.
  auto nodes = [&](int log2Side) {
    return depth - log2Side <= 0 ? 1.0 : double(nodesPerLevel[size_t(depth - log2Side)]);
  };
  const double bytes = nodes(Leaf::TOTAL) * double(sizeof(Leaf) + 16) +
                       nodes(Lower::TOTAL) * double(sizeof(Lower) + 16) +
                       nodes(Upper::TOTAL) * double(sizeof(Upper) + 16 + 64) +
                       double(sizeof(GridT));
  return bytes >= 1.8e19 ? UINT64_MAX : uint64_t(bytes);
}

}  // namespace

VdbGridType parseVdbGridType(const std::string& name) {
  if (name == "bool") return VdbGridType::Bool;
  if (name == "mask") return VdbGridType::Mask;
  throw Error(ErrorKind::Usage, "--grid-type " + name + ": want bool or mask");
}

uint64_t vdbGridBytes(const DagView& dag, VdbGridType type) {
  return vdbGridBytes(countTree(dag), dag.depth, type);
}

uint64_t vdbGridBytes(const TreeCounts& counts, int depth, VdbGridType type) {
  const std::vector<uint64_t>& nodes = counts.svoNodesPerLevel;
  return type == VdbGridType::Bool ? gridBytes<openvdb::BoolGrid>(nodes, depth)
                                   : gridBytes<openvdb::MaskGrid>(nodes, depth);
}

uint64_t vdbColourGridBytes(const TreeCounts& counts, int depth) {
  return gridBytes<openvdb::Vec3SGrid>(counts.svoNodesPerLevel, depth);
}

void exportVdb(const VoxelSet& voxels, const WorldTransform& transform, const std::string& path,
               const std::string& gridName, VdbGridType type, std::span<const Srgb8> colours) {
  checkCanonical(voxels, "OpenVDB export");
  if (!colours.empty() && colours.size() != voxels.voxelCount())
    throw Error(ErrorKind::Internal, path + ": " + std::to_string(colours.size()) +
                                         " colours for " + std::to_string(voxels.voxelCount()) +
                                         " voxels");
  const std::string temporary = path + ".tmp-" + std::to_string(::getpid());
  openvdb::GridPtrVec grids;
  if (type == VdbGridType::Bool)
    grids.push_back(makeGrid<openvdb::BoolGrid>(voxels, transform, gridName, path));
  else
    grids.push_back(makeGrid<openvdb::MaskGrid>(voxels, transform, gridName, path));
  if (!colours.empty()) grids.push_back(makeColourGrid(*grids[0], voxels, colours));
  try {
    writeGrid(grids, temporary, path);
  } catch (...) {
    std::error_code ignored;
    std::filesystem::remove(temporary, ignored);  // a file cut short by a full disk
    throw;
  }
  // OpenVDB writes through a stream; flush its bytes to disk before the rename.
  const int fd = ::open(temporary.c_str(), O_RDONLY | O_CLOEXEC);
  const bool flushed = fd >= 0 && ::fsync(fd) == 0;
  const int flushError = errno;
  if (fd >= 0) ::close(fd);
  std::error_code ec, ignored;
  if (!flushed) {
    std::filesystem::remove(temporary, ignored);
    throwIoError(path, "cannot flush the written grid to disk", flushError);
  }
  std::filesystem::rename(temporary, path, ec);
  if (ec) {
    std::filesystem::remove(temporary, ignored);
    throwIoError(path, "cannot rename the finished file into place", ec);
  }
}

VdbSizes measureVdb(const VoxelSet& voxels, const WorldTransform& transform,
                    const std::string& scratchPath) {
  auto grid = makeGrid<openvdb::MaskGrid>(voxels, transform, "svodag", scratchPath);
  VdbSizes sizes;
  sizes.memUsageBytes = grid->memUsage();
  std::error_code ignored;
  try {
    writeGrid({grid}, scratchPath, scratchPath);
    sizes.fileBytes = fileBytes(scratchPath);
  } catch (...) {
    std::filesystem::remove(scratchPath, ignored);  // a file cut short by a full disk
    throw;
  }
  std::filesystem::remove(scratchPath, ignored);
  return sizes;
}

// ---- Import: OpenVDB reads in a child process -------------------------------------
//
// The child sends records through a pipe: 'H' (the grid: depth, voxel size,
// origin, name), 'K' (a chunk of voxel keys), then 'D' (done, the key count)
// or 'E' (an Error: kind, errno and message). The parent trusts none of it blindly:
// sizes are bounded, and a child that dies or stops short is the file's fault.

namespace {

constexpr uint32_t kKeysPerRecord = 1 << 16;
constexpr uint32_t kLongestText = 1 << 16;

// The reader's CPU time is bounded (RLIMIT_CPU): a corrupt file may send
// OpenVDB into a loop that allocates nothing. Reading may take the floor
// plus 1 s per 4 MiB of file and per 16 MiB of the memory it may fill
// (decompressed); expanding the grid, the floor again plus 1 s per Mi active
// voxels: each 10 times and more what it takes (a 258 MB grid is read in
// 0.7 s, 64 Mi voxels imported in 6.8 s).
constexpr uint64_t kDefaultCpuFloorSeconds = 60;
constexpr uint64_t kVoxelsPerCpuSecond = uint64_t{1} << 20;

// The floor: SVODAG_VDB_CPU_SECONDS when set (tests use 1), else 60 s.
uint64_t cpuFloorSeconds() {
  return svodag::cpuFloorSeconds("SVODAG_VDB_CPU_SECONDS", kDefaultCpuFloorSeconds);
}

// CPU seconds the reader may take for a file of `fileBytes` under `memoryLimit`.
uint64_t readCpuSeconds(uint64_t fileBytes, uint64_t memoryLimit) {
  return readerCpuSeconds(cpuFloorSeconds(), fileBytes, memoryLimit);
}

// CPU seconds (user and system) this process has used, rounded up.
uint64_t cpuSecondsUsed() {
  struct rusage usage {};
  ::getrusage(RUSAGE_SELF, &usage);
  return uint64_t(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) + 1;
}

std::string corrupt(const std::string& path, const std::string& why) {
  return path + ": corrupt or unreadable OpenVDB file (" + why + ")";
}

class PipeWriter {
 public:
  explicit PipeWriter(int fd) : fd_(fd) {}
  void bytes(const void* data, size_t n) {
    const char* p = static_cast<const char*>(data);
    while (n > 0) {
      const ssize_t w = ::write(fd_, p, n);
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0) ::_exit(3);  // the parent is gone
      p += w, n -= size_t(w);
    }
  }
  template <class T>
  void value(const T& v) {
    bytes(&v, sizeof v);
  }
  void text(const std::string& s) {
    const uint32_t n = uint32_t(std::min<size_t>(s.size(), kLongestText));
    value(n);
    bytes(s.data(), n);
  }

 private:
  int fd_;
};

class PipeReader {
 public:
  PipeReader(int fd, const std::string& path) : fd_(fd), path_(path) {}
  // False at the end of the stream before the first byte of a value.
  bool bytes(void* data, size_t n, bool endAllowed = false) {
    const ssize_t done = readFromChild(fd_, data, n);
    if (done < 0) throwIoError(path_, "cannot read from the OpenVDB reader process", errno);
    if (size_t(done) == n) return true;
    if (done > 0 || !endAllowed) ended_ = true;
    return false;
  }
  template <class T>
  bool value(T& v) {
    return bytes(&v, sizeof v);
  }
  bool text(std::string& s) {
    uint32_t n = 0;
    if (!value(n) || n > kLongestText) return false;
    s.resize(n);
    return bytes(s.data(), n);
  }
  bool endedEarly() const { return ended_; }

 private:
  int fd_;
  const std::string& path_;
  bool ended_ = false;
};

// The colour grid's value at each voxel of the mask, held to importVdb's
// rules: 16-bit linear light.
class ColourLookup {
 public:
  ColourLookup(const openvdb::GridBase::Ptr& grid, const openvdb::GridBase& mask,
               const openvdb::CoordBBox& box, double voxelSize, const std::string& path)
      : where_(path + ": grid '" + grid->getName() + "'"), maskName_(mask.getName()) {
    if (auto s = openvdb::gridPtrCast<openvdb::Vec3SGrid>(grid))
      single_.emplace(s->getConstAccessor()), singleGrid_ = s;
    else if (auto d = openvdb::gridPtrCast<openvdb::Vec3DGrid>(grid))
      twice_.emplace(d->getConstAccessor()), doubleGrid_ = d;
    else
      throw Error(ErrorKind::Input, where_ + ": type '" + grid->valueType() +
                                        "' is not a colour grid (want vec3s or vec3d)");
    // svodag writes "linear"; a file that says its values are otherwise
    // (sRGB codes) would be read as the wrong colours.
    if (const auto encoding = grid->getMetadata<openvdb::StringMetadata>("svodag_colour");
        encoding && encoding->value() != "linear")
      throw Error(ErrorKind::Input, where_ + ": svodag_colour is '" + encoding->value() +
                                        "': only linear light is read");
    if (!sameVoxels(grid->transform(), mask.transform(), box, voxelSize))
      throw Error(ErrorKind::Input, where_ + ": its voxels are not grid '" + maskName_ +
                                        "''s (its transform is not linear, or places a corner "
                                        "of the mask's voxels 1/1000 of a voxel or more away)");
  }

  std::array<uint16_t, 3> at(const openvdb::Coord& c) {
    openvdb::Vec3d value;
    bool active = false;
    if (single_) {
      openvdb::Vec3f v;
      active = single_->probeValue(c, v);
      value = openvdb::Vec3d(v);
    } else {
      active = twice_->probeValue(c, value);
    }
    if (!active)
      throw Error(ErrorKind::Input, where_ + ": no colour at voxel " + text(c) + " of grid '" +
                                        maskName_ +
                                        "' (every voxel of the mask needs an active colour)");
    std::array<uint16_t, 3> linear;
    for (int k = 0; k < 3; ++k) {
      if (!std::isfinite(value[k]) || value[k] < 0)
        throw Error(ErrorKind::Input,
                    where_ + ": the colour at voxel " + text(c) + " is (" +
                        std::to_string(value[0]) + ", " + std::to_string(value[1]) + ", " +
                        std::to_string(value[2]) + "), where each channel must be finite and >= 0");
      linear[size_t(k)] = uint16_t(std::lround(std::min(value[k], 1.0) * 65535));
    }
    return linear;
  }

 private:
  // An affine map that agrees with the mask's at the corners of the mask's
  // voxels agrees inside them. Not Transform::operator==: its absolute
  // tolerance of 1e-8 passes a small voxel's drift across a large box.
  static bool sameVoxels(const openvdb::math::Transform& colour,
                         const openvdb::math::Transform& mask, const openvdb::CoordBBox& box,
                         double voxelSize) {
    if (!colour.isLinear()) return false;
    for (int corner = 0; corner < 8; ++corner) {
      openvdb::Vec3d index;
      for (int a = 0; a < 3; ++a)
        index[a] = corner >> a & 1 ? double(box.max()[a]) + 0.5 : double(box.min()[a]) - 0.5;
      const openvdb::Vec3d there = colour.indexToWorld(index), here = mask.indexToWorld(index);
      for (int a = 0; a < 3; ++a)
        if (!(std::abs(there[a] - here[a]) < 1e-3 * voxelSize)) return false;
    }
    return true;
  }
  static std::string text(const openvdb::Coord& c) {
    return "(" + std::to_string(c.x()) + ", " + std::to_string(c.y()) + ", " +
           std::to_string(c.z()) + ")";
  }
  std::string where_, maskName_;
  openvdb::Vec3SGrid::ConstPtr singleGrid_;  // keep the grids the accessors read alive
  openvdb::Vec3DGrid::ConstPtr doubleGrid_;
  std::optional<openvdb::Vec3SGrid::ConstAccessor> single_;
  std::optional<openvdb::Vec3DGrid::ConstAccessor> twice_;
};

// A file's grids by name, read only when asked for. OpenVDB's Stream reads
// every grid (a 258 MB grid beside a mask of 8 voxels took 284 MB, and
// failed under --memory 128M); a file io::File wrote holds each grid's
// offsets in its descriptor, so the grids not taken are skipped by seeking.
// A file without offsets (io::Stream's) or with instances (grids sharing a
// tree) is read whole, as Stream reads it.
class GridIndex : public openvdb::io::Archive {
 public:
  GridIndex(std::istream& in, const std::string& path) : in_(in), path_(path) {
    in_.seekg(0, std::ios::end);
    const int64_t size = int64_t(in_.tellg());
    in_.seekg(0);
    readHeader(in_);
    if (!inputHasGridOffsets() || !readDescriptors(size)) {
      in_.seekg(0);
      stream_ = std::make_unique<openvdb::io::Stream>(in_, /*delayLoad=*/false);
      for (const openvdb::GridBase::Ptr& g : *stream_->getGrids())
        if (g) entries_.push_back({g->getName(), {}, g});
    }
    // By name, as OpenVDB's File lists them (the first of a name first).
    std::stable_sort(entries_.begin(), entries_.end(),
                     [](const Entry& a, const Entry& b) { return a.name < b.name; });
  }
  std::vector<std::string> names() const {
    std::vector<std::string> names;
    for (const Entry& e : entries_) names.push_back(e.name);
    return names;
  }
  // The first grid named `name`, read now if it was skipped; null if none.
  openvdb::GridBase::Ptr grid(const std::string& name) {
    for (Entry& e : entries_) {
      if (e.name != name) continue;
      if (!e.grid) {
        e.descriptor.seekToGrid(in_);
        openvdb::GridBase::Ptr grid = openvdb::GridBase::createGrid(e.descriptor.gridType());
        grid->setSaveFloatAsHalf(e.descriptor.saveFloatAsHalf());
        readGrid(grid, e.descriptor, in_);
        if (grid->getName() != name)
          throw Error(ErrorKind::Input, corrupt(path_, "grid '" + name + "' is named '" +
                                                           grid->getName() + "' inside"));
        e.grid = grid;
      }
      return e.grid;
    }
    return nullptr;
  }

 private:
  struct Entry {
    std::string name;
    openvdb::io::GridDescriptor descriptor;
    openvdb::GridBase::Ptr grid;  // null until read
  };

  // Every grid's descriptor, seeking past its grid; false where a grid must be read in order.
  bool readDescriptors(int64_t size) {
    // Tags the stream as Stream does: later reads ask it for the versions and compression.
    metadata_ = std::make_shared<openvdb::io::StreamMetadata>();
    openvdb::io::setStreamMetadataPtr(in_, metadata_, /*transfer=*/false);
    openvdb::io::setVersion(in_, libraryVersion(), fileVersion());
    openvdb::io::setDataCompression(in_, compression());
    openvdb::MetaMap().readMeta(in_);
    const int32_t count = readGridCount(in_);
    for (int32_t i = 0; i < count; ++i) {
      openvdb::io::GridDescriptor descriptor;
      descriptor.read(in_);
      // The grid right after its descriptor, each ending within the file past its start: a
      // seek never goes back, nor past the end.
      const int64_t at = int64_t(in_.tellg());
      if (descriptor.isInstance() || descriptor.getGridPos() != at ||
          !(descriptor.getEndPos() > at && descriptor.getEndPos() <= size))
        return entries_.clear(), false;
      entries_.push_back({descriptor.gridName(), descriptor, {}});
      descriptor.seekToEnd(in_);
    }
    return true;
  }

  std::istream& in_;
  const std::string& path_;
  openvdb::io::StreamMetadata::Ptr metadata_;
  std::unique_ptr<openvdb::io::Stream> stream_;  // the grids read whole, when they must be
  std::vector<Entry> entries_;
};

// What the child does: the old importVdb, with its output sent as records.
void readGridInChild(const std::string& path, const std::optional<std::string>& gridName,
                     uint64_t memoryLimit, const std::optional<std::string>& colourGrid,
                     PipeWriter& out) {
  initializeOpenVdb();
  // The default mask is never the colour grid, with --no-colour too: its
  // active voxels outside the mask are not voxels.
  const std::string colourName = colourGrid.value_or(kVdbColourGrid);
  openvdb::GridBase::Ptr grid, colour;
  try {
    std::ifstream in(path, std::ios::binary);
    if (!in) throwIoError(path, "cannot open", errno);
    // A read past the end (a file cut short) throws at once: OpenVDB took a
    // failed read's garbage as a size (an 87 KB cut took 18 s and 9 GB).
    in.exceptions(std::ios::failbit | std::ios::badbit);
    GridIndex index(in, path);
    const std::vector<std::string> names = index.names();
    const auto has = [&](const std::string& name) {
      return std::find(names.begin(), names.end(), name) != names.end();
    };
    // OpenVDB keeps grids of one name (File::readGrid took the first):
    // which was meant is not known.
    const auto refuseTwice = [&](const std::string& name) {
      const auto n = std::count(names.begin(), names.end(), name);
      if (n > 1)
        throw Error(ErrorKind::Input, path + ": " + std::to_string(n) + " grids are named '" +
                                          name + "': which is meant is not known");
    };
    std::optional<std::string> maskName = gridName;
    if (gridName) {
      refuseTwice(*gridName);
      if (!has(*gridName))
        throw Error(ErrorKind::Input, path + ": no grid named '" + *gridName + "'");
    } else {
      if (names.empty()) throw Error(ErrorKind::Input, path + ": the file holds no grids");
      // The first other than the colour grid (OpenVDB lists them by name: "colour" < "svodag").
      for (const std::string& name : names)
        if (name != colourName) {
          maskName = name;
          break;
        }
      if (!maskName)
        throw Error(ErrorKind::Input,
                    path + ": the file holds no grid other than the colour grid '" + colourName +
                        "' (--grid '" + colourName + "' takes its voxels)");
    }
    if (colourGrid) {
      // "Colour" or "colour " was meant as the colour grid: as the mask (it
      // sorts first) or left out, the import would be silently wrong.
      const auto folded = [](std::string name) {
        const size_t first = name.find_first_not_of(" \t\n\r\f\v");
        const size_t last = name.find_last_not_of(" \t\n\r\f\v");
        name = first == std::string::npos ? "" : name.substr(first, last - first + 1);
        std::transform(name.begin(), name.end(), name.begin(),
                       [](unsigned char c) { return char(std::tolower(c)); });
        return name;
      };
      for (const std::string& name : names)
        if (name != *colourGrid && name != gridName && folded(name) == folded(*colourGrid))
          throw Error(ErrorKind::Input, path + ": grid '" + name +
                                            "' is named like the colour grid '" + *colourGrid +
                                            "' but is not it (--colour-grid '" + name +
                                            "' takes it as the colour grid, --grid as the voxels)");
    }
    grid = index.grid(*maskName);
    if (colourGrid && *maskName != *colourGrid && has(*colourGrid)) {
      refuseTwice(*colourGrid);
      colour = index.grid(*colourGrid);
    }
  } catch (const openvdb::Exception& e) {
    throw Error(ErrorKind::Input, corrupt(path, std::string("OpenVDB: ") + e.what()));
  } catch (const std::ios_base::failure&) {
    throw Error(ErrorKind::Input, corrupt(path, "it ends before its grids do"));
  }
  // The file is read; a change from here on is caught too (tests/vdb_changed_test.sh).
  crashPoint("vdb-grids-read");
  if (!grid) throw Error(ErrorKind::Input, corrupt(path, "OpenVDB read no grid"));
  const std::string where = path + ": grid '" + grid->getName() + "'";

  // world = index * M in OpenVDB's row-vector convention: the 3x3 part must
  // be voxelSize times the identity, the translation is row 3.
  const openvdb::math::Transform& xform = grid->transform();
  if (!xform.isLinear()) throw Error(ErrorKind::Input, where + ": the transform is not linear");
  const openvdb::Mat4d m = xform.baseMap()->getAffineMap()->getMat4();
  const double voxelSize = m(0, 0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (!(voxelSize > 0) || !std::isfinite(voxelSize) ||
          !(std::abs(m(i, j) - (i == j ? voxelSize : 0.0)) <= 1e-12 * voxelSize))
        throw Error(ErrorKind::Input,
                    where + ": the transform is not an axis-aligned uniform scale and translation");

  // The voxels' expansion has its own budget, from their count.
  limitCpuSeconds(cpuSecondsUsed() + cpuFloorSeconds() +
                  grid->activeVoxelCount() / kVoxelsPerCpuSecond);
  crashPoint("vdb-voxels");
  const openvdb::CoordBBox box = grid->evalActiveVoxelBoundingBox();
  if (box.empty()) throw Error(ErrorKind::Input, where + ": the grid has no active voxels");
  std::optional<ColourLookup> colours;
  if (colour) colours.emplace(colour, *grid, box, voxelSize, path);
  // Active tiles expand to voxels, 8 bytes each on their way (16 with a
  // colour): refuse what would not fit.
  if (double(grid->activeVoxelCount()) * (colours ? 16 : 8) > double(memoryLimit))
    throw Error(ErrorKind::Usage, where + ": " + std::to_string(grid->activeVoxelCount()) +
                                      " active voxels would need more than the limit of " +
                                      std::to_string(memoryLimit >> 20) +
                                      " MiB to import (--memory raises it)");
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
    for (int a = 0; a < 3; ++a)
      extent = std::max(extent, int64_t(box.max()[a]) - int64_t(box.min()[a]) + 1);
    depth = kMinDepth;
    while (depth <= kMaxDepth && (int64_t{1} << depth) < extent) ++depth;
    if (depth > kMaxDepth)
      throw Error(ErrorKind::Input, where + ": active voxels span " + std::to_string(extent) +
                                        " voxels, more than 2^" + std::to_string(kMaxDepth));
  }
  // Written in scaled units (kSmallestVdbVoxel): back to the world's.
  double scale = 1.0;
  if (const auto s = grid->getMetadata<openvdb::DoubleMetadata>("svodag_world_scale")) {
    if (!(s->value() > 0) || !std::isfinite(s->value()))
      throw Error(ErrorKind::Input, where + ": svodag_world_scale " + std::to_string(s->value()) +
                                        " is not a positive number");
    scale = s->value();
  }
  WorldTransform transform;
  transform.voxelSize = voxelSize * scale;
  for (int a = 0; a < 3; ++a)
    transform.origin[a] = (m(3, a) + (double(shift[a]) - 0.5) * voxelSize) * scale;
  if (!transform.isValid())
    throw Error(ErrorKind::Input, where + ": the transform gives no finite origin and voxel size");

  out.value('H');
  out.value(int32_t(depth));
  out.value(transform.voxelSize);
  for (int a = 0; a < 3; ++a) out.value(transform.origin[a]);
  out.text(grid->getName());
  out.value(uint8_t(colours ? 1 : 0));
  if (colours) out.text(colour->getName());

  std::vector<uint64_t> keys;
  std::vector<std::array<uint16_t, 3>> linear;  // the keys' colours
  keys.reserve(kKeysPerRecord);
  uint64_t sent = 0;
  auto flush = [&] {
    out.value('K');
    out.value(uint32_t(keys.size()));
    out.bytes(keys.data(), keys.size() * sizeof(uint64_t));
    if (colours) out.bytes(linear.data(), linear.size() * sizeof(linear[0]));
    sent += keys.size();
    keys.clear();
    linear.clear();
  };
  const int64_t side = int64_t{1} << depth;
  auto addVoxel = [&](const openvdb::Coord& c) {
    int64_t local[3];
    for (int a = 0; a < 3; ++a) local[a] = int64_t(c[a]) - int64_t(shift[a]);
    // A tree whose nodes disagree with its own bounding box.
    if (local[0] < 0 || local[1] < 0 || local[2] < 0 || local[0] >= side || local[1] >= side ||
        local[2] >= side)
      throw Error(ErrorKind::Input,
                  corrupt(path, "active voxel (" + std::to_string(c.x()) + ", " +
                                    std::to_string(c.y()) + ", " + std::to_string(c.z()) +
                                    ") lies outside the grid's active bounding box"));
    keys.push_back(mortonEncode({uint32_t(local[0]), uint32_t(local[1]), uint32_t(local[2])}));
    if (colours) linear.push_back(colours->at(c));
    if (keys.size() == kKeysPerRecord) flush();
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
  if (!known)
    throw Error(ErrorKind::Input, where + ": grid type '" + grid->type() + "' is not supported");
  if (!keys.empty()) flush();
  out.value('D');
  out.value(sent);
}

// The address space the process has mapped now (/proc/self/statm), 0 if unknown.
uint64_t mappedBytes() {
  uint64_t pages = 0;
  if (FILE* f = std::fopen("/proc/self/statm", "r")) {
    if (std::fscanf(f, "%lu", &pages) != 1) pages = 0;
    std::fclose(f);
  }
  return pages * uint64_t(::sysconf(_SC_PAGESIZE));
}

[[noreturn]] void childMain(const std::string& path, const std::optional<std::string>& gridName,
                            uint64_t memoryLimit, const std::optional<std::string>& colourGrid,
                            uint64_t cpuSeconds, pid_t parent, int fd) {
  // One thread: a forked child has none of the parent's worker threads.
  tbb::global_control oneThread(tbb::global_control::max_allowed_parallelism, 1);
  // A corrupt size fails an allocation here instead of growing past the limit.
  // A loop ends at SIGXCPU, without a core file.
  limitChild(parent, mappedBytes() + memoryLimit, cpuSeconds);
  // It holds its pipe, stderr and /dev/null as stdin and stdout: nothing the import inherited.
  if (fd < 3) fd = ::fcntl(fd, F_DUPFD_CLOEXEC, 3);
  const int devNull = ::open("/dev/null", O_RDWR | O_CLOEXEC);
  if (fd < 0 || devNull < 0 || ::dup2(devNull, 0) < 0 || ::dup2(devNull, 1) < 0) ::_exit(127);
  closeInheritedDescriptors(fd);
  PipeWriter out(fd);
  int kind = 0;
  int systemError = 0;
  std::string message;
  try {
    readGridInChild(path, gridName, memoryLimit, colourGrid, out);
    ::_exit(0);
  } catch (const Error& e) {
    kind = int(e.kind() == ErrorKind::Internal ? ErrorKind::Input : e.kind());
    systemError = e.systemError();
    message = e.kind() == ErrorKind::Internal ? corrupt(path, e.what()) : e.what();
  } catch (const std::bad_alloc&) {
    kind = int(ErrorKind::Input);
    message = corrupt(path, "reading it asks for more than the limit of " +
                                std::to_string(memoryLimit >> 20) +
                                " MiB: a corrupt size, or a grid larger than --memory");
  } catch (const std::exception& e) {
    kind = int(ErrorKind::Input);
    message = corrupt(path, e.what());
  }
  out.value('E');
  out.value(int32_t(kind));
  out.value(int32_t(systemError));
  out.text(message);
  ::_exit(0);
}

// A grid's name is the file's bytes, and goes into the DAG's JSON metadata:
// bad UTF-8 becomes U+FFFD.
std::string validUtf8(const std::string& name) {
  return nlohmann::json::parse(
             nlohmann::json(name).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace))
      .get<std::string>();
}

// The same file with the same bytes, as far as the file system tells.
bool sameFile(const struct stat& a, const struct stat& b) {
  return a.st_dev == b.st_dev && a.st_ino == b.st_ino && a.st_size == b.st_size &&
         a.st_mtim.tv_sec == b.st_mtim.tv_sec && a.st_mtim.tv_nsec == b.st_mtim.tv_nsec &&
         a.st_ctim.tv_sec == b.st_ctim.tv_sec && a.st_ctim.tv_nsec == b.st_ctim.tv_nsec;
}

// The keys in ascending order, each once, their colours with them: the
// voxels' Morton order, the set's.
void sortWithColours(std::vector<uint64_t>& keys, std::vector<std::array<uint16_t, 3>>& colours) {
  std::vector<uint64_t> order(keys.size());
  for (uint64_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](uint64_t a, uint64_t b) { return keys[a] != keys[b] ? keys[a] < keys[b] : a < b; });
  std::vector<uint64_t> sortedKeys;
  std::vector<std::array<uint16_t, 3>> sortedColours;
  sortedKeys.reserve(keys.size());
  sortedColours.reserve(keys.size());
  for (uint64_t i : order)
    if (sortedKeys.empty() || sortedKeys.back() != keys[i])
      sortedKeys.push_back(keys[i]), sortedColours.push_back(colours[i]);
  keys = std::move(sortedKeys);
  colours = std::move(sortedColours);
}

}  // namespace

ImportedVolume importVdb(const std::string& path, const std::optional<std::string>& gridName,
                         uint64_t memoryLimit, const std::optional<std::string>& colourGrid) {
  struct stat before {};
  {
    // Not the file's content: a missing or unreadable file is an I/O error.
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) throwIoError(path, "cannot open", errno);
    const int statted = ::fstat(fd, &before);
    const int err = errno;
    ::close(fd);
    if (statted != 0) throwIoError(path, "cannot stat", err);
  }
  const uint64_t cpuSeconds = readCpuSeconds(uint64_t(before.st_size), memoryLimit);
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0)
    throwIoError(path, "cannot start the OpenVDB reader (pipe)", errno);
  keepChildStatuses();
  const pid_t parent = ::getpid();
  const pid_t child = ::fork();
  if (child < 0) {
    const int err = errno;
    ::close(fds[0]), ::close(fds[1]);
    throwIoError(path, "cannot start the OpenVDB reader (fork)", err);
  }
  if (child == 0) {
    ::close(fds[0]);
    childMain(path, gridName, memoryLimit, colourGrid, cpuSeconds, parent, fds[1]);
  }
  ::close(fds[1]);

  ImportedVolume out;
  std::vector<uint64_t> keys;
  std::vector<std::array<uint16_t, 3>> colours;  // with the keys, when coloured
  bool haveHeader = false, done = false, coloured = false;
  std::optional<Error> childError;
  std::string fault;  // the stream broke its own rules
  PipeReader in(fds[0], path);
  try {
    char tag = 0;
    while (!done && !childError && fault.empty() && in.bytes(&tag, 1, /*endAllowed=*/true)) {
      if (tag == 'H' && !haveHeader) {
        int32_t depth = 0;
        if (!in.value(depth) || !in.value(out.transform.voxelSize) ||
            !in.value(out.transform.origin[0]) || !in.value(out.transform.origin[1]) ||
            !in.value(out.transform.origin[2]) || !in.text(out.gridName))
          break;
        uint8_t hasColour = 0;
        if (!in.value(hasColour) || hasColour > 1 || (hasColour && !in.text(out.colourGridName)))
          break;
        coloured = hasColour == 1;
        // The name is the file's bytes, and goes into the DAG's JSON metadata: bad UTF-8 becomes
        // U+FFFD.
        out.gridName = validUtf8(out.gridName);
        if (depth < kMinDepth || depth > kMaxDepth) fault = "depth " + std::to_string(depth);
        out.voxels.depth = depth;
        haveHeader = true;
      } else if (tag == 'K' && haveHeader) {
        uint32_t n = 0;
        if (!in.value(n)) break;
        if (n > kKeysPerRecord) {
          fault = "a record of " + std::to_string(n) + " keys";
          break;
        }
        const size_t at = keys.size();
        keys.resize(at + n);
        if (!in.bytes(keys.data() + at, n * sizeof(uint64_t))) break;
        if (coloured) {
          colours.resize(at + n);
          if (!in.bytes(colours.data() + at, n * sizeof(colours[0]))) break;
        }
      } else if (tag == 'D' && haveHeader) {
        uint64_t sent = 0;
        if (!in.value(sent)) break;
        if (sent != keys.size()) fault = "the key count";
        done = true;
      } else if (tag == 'E') {
        int32_t kind = 0, systemError = 0;
        std::string message;
        if (!in.value(kind) || !in.value(systemError) || !in.text(message)) break;
        const bool knownKind = kind == int(ErrorKind::Usage) || kind == int(ErrorKind::Input) ||
                               kind == int(ErrorKind::Io);
        // The errno only with an I/O error: a full disk is told by it (core/error.h).
        childError = Error(knownKind ? ErrorKind(kind) : ErrorKind::Input, message,
                           kind == int(ErrorKind::Io) ? systemError : 0);
      } else {
        fault = std::string("record '") + tag + "'";
      }
    }
  } catch (...) {
    ::close(fds[0]);
    ::kill(child, SIGKILL);
    ::waitpid(child, nullptr, 0);
    throw;
  }
  ::close(fds[0]);
  int status = 0;
  while (::waitpid(child, &status, 0) < 0 && errno == EINTR) {
  }
  // A file changed while the child read it explains whatever the child saw
  // (a SIGBUS of a truncated mapping, garbage, or voxels that look right).
  struct stat after {};
  if (::stat(path.c_str(), &after) != 0 || !sameFile(before, after))
    throw Error(ErrorKind::Io, path + ": the file changed while being read");
  if (childError) throw *childError;
  const bool exitedWell = WIFEXITED(status) && WEXITSTATUS(status) == 0;
  if (!done || !exitedWell || !fault.empty())
    throw Error(ErrorKind::Input,
                corrupt(path, !exitedWell ? describeChildEnd(status, cpuSeconds,
                                                             " to read it (more for its voxels)")
                                          : "the reader's output broke off: " + fault));
  if (coloured) {
    out.colourGridName = validUtf8(out.colourGridName);
    sortWithColours(keys, colours);
    out.colours = std::move(colours);
  }
  out.voxels = voxelSetFromKeys(out.voxels.depth, std::move(keys));
  return out;
}

}  // namespace svodag
