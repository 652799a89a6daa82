#pragma once
// Stage 2 of the build: triangles streamed into bins on disk, one bin per
// tile (or per column of tiles for solid fill), in bounded memory. A
// triangle goes to every bin whose tile its cell range (widened by one cell)
// meets, so each tile sees every triangle that can set one of its voxels.
//
// On disk: one file of raw triangles (9 doubles each, world coordinates, as
// read), written in runs as the buffer fills, ending in an index of extents
// (bin, offset, count, XXH3-64 of the extent) with a checksum of its own.
// A coloured partition (docs/colour.md) follows each extent's triangles with
// their colours (BinColour, in the same order), under the same checksum.
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/world.h"
#include "formats/mesh/triangle_stream.h"
#include "pipeline/tiling.h"

namespace svodag {

enum class BinBy { Tile, Column };

// A triangle's SurfaceColour as the bins hold it: no padding, so its bytes
// (and the extent's checksum) are the same on every run; `texture` indexes
// the partition's textures (every input's, in input order).
struct BinColour {
  float corner[3][3];
  float uv[3][2];
  int32_t texture;
  uint32_t coloured;
};
static_assert(sizeof(BinColour) == 68, "bins hold colours as 17 words");
BinColour binColourOf(const SurfaceColour& colour, int32_t textureBase);
SurfaceColour surfaceColourOf(const BinColour& colour);

struct PartitionSummary {
  uint64_t triangles = 0;  // triangles added
  uint64_t records = 0;    // triangles written (a triangle is written once per bin it meets)
  uint64_t bins = 0;       // bins that hold a triangle
  uint64_t binBytes = 0;   // the file's size
  uint64_t indexChecksum = 0;
};

class AtomicFileWriter;

class TrianglePartitioner {
 public:
  // `coloured`: each triangle comes with its colour (add's `colours`).
  TrianglePartitioner(const TileGrid& grid, const WorldTransform& transform, BinBy by,
                      std::string binsPath, uint64_t bufferBytes, bool coloured = false);
  ~TrianglePartitioner();

  void add(std::span<const Triangle> triangles);
  // A coloured partition: `colours` parallel to `triangles`.
  void add(std::span<const Triangle> triangles, std::span<const BinColour> colours);
  // Writes the last run and the index; the file appears only now.
  PartitionSummary finish();

 private:
  struct Record {
    uint64_t bin;
    Triangle triangle;
  };
  struct ColouredRecord {
    uint64_t bin;
    Triangle triangle;
    BinColour colour;
  };
  void addOne(const Triangle& t, const BinColour* colour);
  template <class R>
  bool grow(std::vector<R>& buffer);
  template <class R>
  void flush(std::vector<R>& buffer);

  static constexpr size_t kFirstBufferRecords = 1024;
  TileGrid grid_;
  WorldTransform transform_;
  BinBy by_;
  bool coloured_;
  size_t bufferRecords_;        // the share of memory the buffer may take, in records
  std::vector<Record> buffer_;  // plain partitions
  std::vector<ColouredRecord> colouredBuffer_;  // coloured ones
  std::vector<uint64_t> extents_;               // bin, offset, count, checksum: four words each
  std::unique_ptr<AtomicFileWriter> bins_;
  PartitionSummary summary_;
};

// The bins of a finished partition, read by the tile builds (thread-safe).
class TriangleBins {
 public:
  // Validates the index (its checksum, and extents that fit in the file).
  explicit TriangleBins(const std::string& binsPath);
  ~TriangleBins();
  TriangleBins(const TriangleBins&) = delete;
  TriangleBins& operator=(const TriangleBins&) = delete;

  const std::string& path() const { return binsPath_; }
  // Bins that hold a triangle, ascending.
  std::vector<uint64_t> bins() const;
  uint64_t triangles(uint64_t bin) const;
  uint64_t indexChecksum() const { return indexChecksum_; }
  // Whether the bins hold each triangle's colour.
  bool coloured() const { return coloured_; }
  // Reads every extent and checks its checksum (what a resumed build does
  // before it trusts bins an earlier run wrote); throws like read().
  void verify() const;

  // Calls `use` with the bin's triangles in batches; verifies each extent's
  // checksum before it is used, and throws Error(Format) naming the file and
  // the byte offset when one does not match.
  void read(uint64_t bin, const std::function<void(std::span<const Triangle>)>& use) const;
  // The same with each triangle's colour (a coloured partition only).
  void readColoured(uint64_t bin,
                    const std::function<void(std::span<const Triangle>,
                                             std::span<const SurfaceColour>)>& use) const;

 private:
  struct Extent {
    uint64_t offset, triangles, checksum;
  };
  std::string binsPath_;
  int fd_ = -1;
  uint64_t indexChecksum_ = 0;
  bool coloured_ = false;
  std::vector<uint64_t> binIds_;              // ascending
  std::vector<std::vector<Extent>> extents_;  // per entry of binIds_
};

}  // namespace svodag
