#include "pipeline/partition.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <xxhash.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <type_traits>

#include "core/error.h"
#include "formats/file_io.h"
#include "formats/xxh3_stream.h"

namespace svodag {

namespace {

constexpr char kIndexMagic[8] = {'S', 'V', 'D', 'B', 'I', 'N', 'S', '1'};
constexpr char kColouredIndexMagic[8] = {'S', 'V', 'D', 'B', 'I', 'N', 'C', '1'};
constexpr size_t kRecordBytes = sizeof(Triangle);
constexpr size_t kColouredRecordBytes = sizeof(Triangle) + sizeof(BinColour);
// A reader holds one extent at a time: at most 18 MiB.
constexpr size_t kMaxExtentTriangles = size_t{1} << 18;
static_assert(sizeof(Triangle) == 72, "bins hold triangles as 9 doubles");

// The cells a triangle may set in any mode, one cell wider than needed on
// each side (a triangle in a bin too many costs a little time, never a voxel).
bool cellRangeOf(const Triangle& t, const WorldTransform& transform, int64_t gridSize,
                 int64_t lo[3], int64_t hi[3]) {
  for (int a = 0; a < 3; ++a) {
    double mn = INFINITY, mx = -INFINITY;
    for (const Point3& p : t.v) {
      // The same division as the voxelizer's, so the same rounding.
      const double u = (p[a] - transform.origin[a]) / transform.voxelSize;
      if (!std::isfinite(u)) return false;  // std::min and std::max would pass over a NaN
      mn = std::min(mn, u), mx = std::max(mx, u);
    }
    if (mx < -1 || mn > double(gridSize) + 1) return false;  // outside the grid
    mn = std::clamp(mn, -4.0, double(gridSize) + 4),
    mx = std::clamp(mx, -4.0, double(gridSize) + 4);
    lo[a] = std::clamp<int64_t>(int64_t(std::floor(mn)) - 2, 0, gridSize - 1);
    hi[a] = std::clamp<int64_t>(int64_t(std::floor(mx)) + 2, 0, gridSize - 1);
  }
  return true;
}

// Whether the triangle (voxel units) can touch the box [lo, hi] (voxel
// units) widened by
// two cells: the separating-axis test (the box's three axes, the normal, the
// nine edge-by-axis products), each with a margin far above its rounding.
// A zero axis separates nothing and is skipped, so a zero-area triangle is
// tested as its segment. A triangle whose bounding box spans many tiles
// (a diagonal: 64^3 tiles for 64 it crosses) goes only to those it nears.
bool mayTouchBox(const std::array<std::array<double, 3>, 3>& v, const int64_t lo[3],
                 const int64_t hi[3], bool columnsOnly) {
  double centre[3], half[3];
  for (int a = 0; a < 3; ++a) {
    centre[a] = 0.5 * (double(lo[a]) + double(hi[a]));
    half[a] = 0.5 * (double(hi[a]) - double(lo[a])) + 2;
  }
  auto separated = [&](const double axis[3]) {
    if (axis[0] == 0 && axis[1] == 0 && axis[2] == 0) return false;
    double tMin = INFINITY, tMax = -INFINITY, magnitude = 0;
    for (const auto& p : v) {
      const double t = axis[0] * (p[0] - centre[0]) + axis[1] * (p[1] - centre[1]) +
                       axis[2] * (p[2] - centre[2]);
      tMin = std::min(tMin, t), tMax = std::max(tMax, t);
      for (int a = 0; a < 3; ++a) magnitude += std::abs(axis[a] * (p[a] - centre[a]));
    }
    const double radius =
        half[0] * std::abs(axis[0]) + half[1] * std::abs(axis[1]) + half[2] * std::abs(axis[2]);
    const double slack = 1e-9 * (magnitude + radius);
    return tMin > radius + slack || tMax < -radius - slack;
  };
  const double e[3][3] = {{v[1][0] - v[0][0], v[1][1] - v[0][1], v[1][2] - v[0][2]},
                          {v[2][0] - v[1][0], v[2][1] - v[1][1], v[2][2] - v[1][2]},
                          {v[0][0] - v[2][0], v[0][1] - v[2][1], v[0][2] - v[2][2]}};
  if (columnsOnly) {
    // Solid fill's bins are columns of tiles: the projection along z
    // against the column's square (the edges' normals in the xy plane).
    for (const auto& d : e) {
      const double axis[3] = {-d[1], d[0], 0};
      if (separated(axis)) return false;
    }
    return true;
  }
  const double normal[3] = {e[0][1] * e[1][2] - e[0][2] * e[1][1],
                            e[0][2] * e[1][0] - e[0][0] * e[1][2],
                            e[0][0] * e[1][1] - e[0][1] * e[1][0]};
  if (separated(normal)) return false;
  for (const auto& d : e) {
    const double axes[3][3] = {
        {0, -d[2], d[1]}, {d[2], 0, -d[0]}, {-d[1], d[0], 0}};  // d x each box axis
    for (const auto& axis : axes)
      if (separated(axis)) return false;
  }
  return true;
}

}  // namespace

BinColour binColourOf(const SurfaceColour& colour, int32_t textureBase) {
  BinColour out{};
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) out.corner[i][k] = colour.corner[size_t(i)][size_t(k)];
    for (int k = 0; k < 2; ++k) out.uv[i][k] = colour.uv[size_t(i)][size_t(k)];
  }
  out.texture = colour.texture < 0 ? -1 : textureBase + colour.texture;
  out.coloured = colour.coloured ? 1 : 0;
  return out;
}

SurfaceColour surfaceColourOf(const BinColour& colour) {
  SurfaceColour out;
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) out.corner[size_t(i)][size_t(k)] = colour.corner[i][k];
    for (int k = 0; k < 2; ++k) out.uv[size_t(i)][size_t(k)] = colour.uv[i][k];
  }
  out.texture = colour.texture;
  out.coloured = colour.coloured != 0;
  return out;
}

TrianglePartitioner::TrianglePartitioner(const TileGrid& grid, const WorldTransform& transform,
                                         BinBy by, std::string binsPath, uint64_t bufferBytes,
                                         bool coloured)
    : grid_(grid),
      transform_(transform),
      by_(by),
      coloured_(coloured),
      bufferRecords_(std::max<size_t>(
          kFirstBufferRecords, bufferBytes / (coloured ? sizeof(ColouredRecord) : sizeof(Record)))),
      bins_(std::make_unique<AtomicFileWriter>(std::move(binsPath))) {}

TrianglePartitioner::~TrianglePartitioner() = default;

void TrianglePartitioner::add(std::span<const Triangle> triangles) {
  if (coloured_) throw Error(ErrorKind::Internal, "partition: a coloured partition needs colours");
  for (const Triangle& t : triangles) addOne(t, nullptr);
}

void TrianglePartitioner::add(std::span<const Triangle> triangles,
                              std::span<const BinColour> colours) {
  if (!coloured_ || colours.size() != triangles.size())
    throw Error(ErrorKind::Internal, "partition: a colour for each triangle expected");
  for (size_t i = 0; i < triangles.size(); ++i) addOne(triangles[i], &colours[i]);
}

void TrianglePartitioner::addOne(const Triangle& t, const BinColour* colour) {
  const int64_t gridSize = int64_t{1} << grid_.depth;
  const int k = grid_.tileDepth;
  int64_t lo[3], hi[3];
  {
    ++summary_.triangles;
    if (!cellRangeOf(t, transform_, gridSize, lo, hi)) return;
    for (int a = 0; a < 3; ++a) lo[a] >>= k, hi[a] >>= k;
    if (by_ == BinBy::Column) lo[2] = hi[2] = 0;
    const bool oneBin = lo[0] == hi[0] && lo[1] == hi[1] && lo[2] == hi[2];
    std::array<std::array<double, 3>, 3> v{};
    for (int i = 0; i < 3 && !oneBin; ++i)
      for (int a = 0; a < 3; ++a)
        v[i][a] = (t.v[i][a] - transform_.origin[a]) / transform_.voxelSize;
    for (int64_t tx = lo[0]; tx <= hi[0]; ++tx)
      for (int64_t ty = lo[1]; ty <= hi[1]; ++ty)
        for (int64_t tz = lo[2]; tz <= hi[2]; ++tz) {
          if (!oneBin) {
            // The tile's closed cells span [t << k, (t + 1) << k] in voxel units.
            const int64_t boxLo[3] = {tx << k, ty << k, by_ == BinBy::Column ? 0 : tz << k};
            const int64_t boxHi[3] = {(tx + 1) << k, (ty + 1) << k,
                                      by_ == BinBy::Column ? gridSize : (tz + 1) << k};
            if (!mayTouchBox(v, boxLo, boxHi, by_ == BinBy::Column)) continue;
          }
          const uint64_t bin = by_ == BinBy::Column
                                   ? uint64_t(tx) * uint64_t(grid_.tilesPerAxis()) + uint64_t(ty)
                                   : grid_.tileIndex(tx, ty, tz);
          if (colour) {
            if (colouredBuffer_.size() == colouredBuffer_.capacity() && !grow(colouredBuffer_))
              flush(colouredBuffer_);
            colouredBuffer_.push_back({bin, t, *colour});
          } else {
            if (buffer_.size() == buffer_.capacity() && !grow(buffer_)) flush(buffer_);
            buffer_.push_back({bin, t});
          }
        }
  }
}

// The buffer takes memory as triangles come, not its whole share up front (a
// small mesh under a large --memory): it doubles while the old and the new
// buffer together fit the share, so it ends between a third and two thirds
// of it. False when it may not grow: then it is flushed.
template <class R>
bool TrianglePartitioner::grow(std::vector<R>& buffer) {
  const size_t next = std::max<size_t>(kFirstBufferRecords, buffer.capacity() * 2);
  if (buffer.capacity() + next > bufferRecords_) return false;
  buffer.reserve(next);
  return true;
}

// One run: the buffer sorted by bin, each bin's triangles one extent (then,
// coloured, their colours in the same order).
template <class R>
void TrianglePartitioner::flush(std::vector<R>& buffer) {
  if (buffer.empty()) return;
  // In place: the order within a bin does not matter (voxels are a set, the
  // colour sums are integers), and a stable sort would allocate a second buffer.
  std::sort(buffer.begin(), buffer.end(), [](const R& a, const R& b) { return a.bin < b.bin; });
  std::vector<Triangle> out;
  std::vector<BinColour> colours;
  const size_t chunk = std::min<size_t>(buffer.size(), 1 << 14);
  out.reserve(chunk);
  for (size_t i = 0; i < buffer.size();) {
    size_t end = i;
    while (end < buffer.size() && buffer[end].bin == buffer[i].bin && end - i < kMaxExtentTriangles)
      ++end;
    const uint64_t offset = bins_->written();
    Xxh3Stream state;
    for (size_t j = i; j < end;) {
      out.clear();
      for (; j < end && out.size() < chunk; ++j) out.push_back(buffer[j].triangle);
      state.update(out.data(), out.size() * kRecordBytes);
      bins_->write(out.data(), out.size() * kRecordBytes);
    }
    if constexpr (std::is_same_v<R, ColouredRecord>) {
      colours.reserve(chunk);
      for (size_t j = i; j < end;) {
        colours.clear();
        for (; j < end && colours.size() < chunk; ++j) colours.push_back(buffer[j].colour);
        state.update(colours.data(), colours.size() * sizeof(BinColour));
        bins_->write(colours.data(), colours.size() * sizeof(BinColour));
      }
    }
    extents_.insert(extents_.end(), {buffer[i].bin, offset, uint64_t(end - i), state.digest()});
    summary_.records += end - i;
    i = end;
  }
  buffer.clear();
}

PartitionSummary TrianglePartitioner::finish() {
  flush(buffer_);
  flush(colouredBuffer_);
  // The index goes at the end of the same file (magic, extent count, the
  // extents, XXH3-64 of the index, then the index's offset): the bins and
  // their index are committed together, so they cannot disagree.
  std::vector<uint64_t> bins;
  for (size_t i = 0; i < extents_.size(); i += 4) bins.push_back(extents_[i]);
  std::sort(bins.begin(), bins.end());
  summary_.bins = uint64_t(std::unique(bins.begin(), bins.end()) - bins.begin());
  std::vector<uint8_t> index(sizeof kIndexMagic + 8 + extents_.size() * 8);
  const uint64_t count = extents_.size() / 4;
  std::memcpy(index.data(), coloured_ ? kColouredIndexMagic : kIndexMagic, sizeof kIndexMagic);
  std::memcpy(index.data() + 8, &count, 8);
  // (no extents: an empty vector's data() is null, which memcpy may not take even for 0 bytes)
  if (!extents_.empty()) std::memcpy(index.data() + 16, extents_.data(), extents_.size() * 8);
  summary_.indexChecksum = XXH3_64bits(index.data(), index.size());
  const uint64_t indexOffset = bins_->written();
  bins_->write(index.data(), index.size());
  bins_->write(&summary_.indexChecksum, 8);
  bins_->write(&indexOffset, 8);
  summary_.binBytes = bins_->written();
  bins_->commit();
  return summary_;
}

TriangleBins::TriangleBins(const std::string& binsPath) : binsPath_(binsPath) {
  auto corrupt = [&](const std::string& fault) {
    throw Error(ErrorKind::Format, binsPath + ": " + fault);
  };
  fd_ = ::open(binsPath.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throwIoError(binsPath, "cannot open", errno);
  struct stat st {};
  if (::fstat(fd_, &st) != 0) throwIoError(binsPath, "cannot stat", errno);
  const uint64_t fileBytes = uint64_t(st.st_size);
  uint64_t indexOffset = 0;
  if (fileBytes < 32) corrupt("too short to hold a bin index");
  readExactlyAt(fd_, binsPath, &indexOffset, 8, fileBytes - 8);
  if (indexOffset > fileBytes - 32) corrupt("the bin index offset points outside the file");
  std::vector<uint8_t> index(size_t(fileBytes - 8 - indexOffset));
  readExactlyAt(fd_, binsPath, index.data(), index.size(), indexOffset);
  coloured_ = std::memcmp(index.data(), kColouredIndexMagic, 8) == 0;
  if (!coloured_ && std::memcmp(index.data(), kIndexMagic, 8) != 0)
    corrupt("no bin index at byte " + std::to_string(indexOffset));
  const size_t recordBytes = coloured_ ? kColouredRecordBytes : kRecordBytes;
  uint64_t count = 0, stored = 0;
  std::memcpy(&count, index.data() + 8, 8);
  if (count > (index.size() - 24) / 32 || index.size() != 24 + count * 32)
    corrupt("truncated or overlong bin index");
  std::memcpy(&stored, index.data() + index.size() - 8, 8);
  if (XXH3_64bits(index.data(), index.size() - 8) != stored) corrupt("bin index checksum mismatch");
  indexChecksum_ = stored;
  struct Entry {
    uint64_t bin;
    Extent extent;
  };
  std::vector<Entry> entries(count);
  for (uint64_t i = 0; i < count; ++i) {
    uint64_t w[4];
    std::memcpy(w, index.data() + 16 + i * 32, 32);
    if (w[2] == 0 || w[2] > indexOffset / recordBytes || w[1] > indexOffset - w[2] * recordBytes)
      corrupt("extent " + std::to_string(i) + " lies outside the triangles");
    entries[i] = {w[0], {w[1], w[2], w[3]}};
  }
  std::stable_sort(entries.begin(), entries.end(),
                   [](const Entry& a, const Entry& b) { return a.bin < b.bin; });
  for (const Entry& e : entries) {
    if (binIds_.empty() || binIds_.back() != e.bin)
      binIds_.push_back(e.bin), extents_.emplace_back();
    extents_.back().push_back(e.extent);
  }
}

TriangleBins::~TriangleBins() {
  if (fd_ >= 0) ::close(fd_);
}

std::vector<uint64_t> TriangleBins::bins() const { return binIds_; }

uint64_t TriangleBins::triangles(uint64_t bin) const {
  const auto it = std::lower_bound(binIds_.begin(), binIds_.end(), bin);
  if (it == binIds_.end() || *it != bin) return 0;
  uint64_t n = 0;
  for (const Extent& e : extents_[size_t(it - binIds_.begin())]) n += e.triangles;
  return n;
}

void TriangleBins::verify() const {
  for (uint64_t bin : binIds_) read(bin, [](std::span<const Triangle>) {});
}

void TriangleBins::read(uint64_t bin,
                        const std::function<void(std::span<const Triangle>)>& use) const {
  readColoured(bin, [&](std::span<const Triangle> t, std::span<const SurfaceColour>) { use(t); });
}

void TriangleBins::readColoured(
    uint64_t bin,
    const std::function<void(std::span<const Triangle>, std::span<const SurfaceColour>)>& use)
    const {
  const auto it = std::lower_bound(binIds_.begin(), binIds_.end(), bin);
  if (it == binIds_.end() || *it != bin) return;
  // A whole extent is read and checked before any of it is used: a torn or
  // corrupt bin must not reach the voxels. Extents are at most one run.
  std::vector<Triangle> batch;
  std::vector<BinColour> binColours;
  std::vector<SurfaceColour> colours;
  for (const Extent& e : extents_[size_t(it - binIds_.begin())]) {
    batch.resize(e.triangles);
    binColours.resize(coloured_ ? e.triangles : 0);
    const size_t triangleBytes = e.triangles * kRecordBytes;
    const size_t colourBytes = binColours.size() * sizeof(BinColour);
    readExactlyAt(fd_, binsPath_, batch.data(), triangleBytes, e.offset);
    readExactlyAt(fd_, binsPath_, binColours.data(), colourBytes, e.offset + triangleBytes);
    Xxh3Stream state;
    state.update(batch.data(), triangleBytes);
    state.update(binColours.data(), colourBytes);
    const uint64_t checksum = state.digest();
    if (checksum != e.checksum)
      throw Error(ErrorKind::Format, binsPath_ + ": bytes " + std::to_string(e.offset) + ".." +
                                         std::to_string(e.offset + triangleBytes + colourBytes) +
                                         " (bin " + std::to_string(bin) + "): checksum mismatch");
    colours.clear();
    for (const BinColour& c : binColours) colours.push_back(surfaceColourOf(c));
    use(batch, colours);
  }
}

}  // namespace svodag
