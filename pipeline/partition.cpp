#include "pipeline/partition.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <xxhash.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "formats/file_io.h"

namespace svodag {

namespace {

constexpr char kIndexMagic[8] = {'S', 'V', 'D', 'B', 'I', 'N', 'S', '1'};
constexpr size_t kRecordBytes = sizeof(Triangle);
// A reader holds one extent at a time: at most 18 MiB.
constexpr size_t kMaxExtentTriangles = size_t{1} << 18;
static_assert(sizeof(Triangle) == 72, "bins hold triangles as 9 doubles");

// The cells a triangle may set in any mode, one cell wider than needed on
// each side (a triangle in a bin too many costs a little time, never a voxel).
bool cellRangeOf(const Triangle& t, const WorldTransform& transform, int64_t gridSize, int64_t lo[3], int64_t hi[3]) {
  for (int a = 0; a < 3; ++a) {
    double mn = INFINITY, mx = -INFINITY;
    for (const Point3& p : t.v) {
      // The same division as the voxelizer's, so the same rounding.
      const double u = (p[a] - transform.origin[a]) / transform.voxelSize;
      mn = std::min(mn, u), mx = std::max(mx, u);
    }
    if (!(mx >= -1) || !(mn <= double(gridSize) + 1)) return false;  // outside the grid, or NaN
    mn = std::clamp(mn, -4.0, double(gridSize) + 4), mx = std::clamp(mx, -4.0, double(gridSize) + 4);
    lo[a] = std::clamp<int64_t>(int64_t(std::floor(mn)) - 2, 0, gridSize - 1);
    hi[a] = std::clamp<int64_t>(int64_t(std::floor(mx)) + 2, 0, gridSize - 1);
  }
  return true;
}

// Solid fill: whether the triangle's xy projection may meet the square
// [x0, x1] x [y0, y1] (voxel units, already widened like cellRangeOf's
// range). No ray of a column whose square it misses crosses it, so the
// column needs none of it (a sliver's bounding box meets T^2 columns, its
// projection about 3T). The separating axes are the projected edges',
// with a tolerance far above their rounding: a column kept by mistake costs
// time, never a voxel. The bounding box's axes were tested by cellRangeOf.
bool projectionMayMeetSquare(const double u[3][2], double x0, double x1, double y0, double y1) {
  double magnitude = std::max({std::abs(x0), std::abs(x1), std::abs(y0), std::abs(y1)});
  for (int i = 0; i < 3; ++i) magnitude = std::max({magnitude, std::abs(u[i][0]), std::abs(u[i][1])});
  for (int i = 0; i < 3; ++i) {
    const double* a = u[i];
    const double* b = u[(i + 1) % 3];
    const double* c = u[(i + 2) % 3];
    const double ex = b[0] - a[0], ey = b[1] - a[1];
    // f(p) = ex (p_y - a_y) - ey (p_x - a_x): 0 on the edge's line; the
    // triangle's values are 0, 0 and f(c).
    auto f = [&](double x, double y) { return ex * (y - a[1]) - ey * (x - a[0]); };
    const double fc = f(c[0], c[1]);
    const double corners[4] = {f(x0, y0), f(x0, y1), f(x1, y0), f(x1, y1)};
    const double lo = *std::min_element(corners, corners + 4), hi = *std::max_element(corners, corners + 4);
    const double tolerance = 1e-9 * (std::abs(ex) + std::abs(ey)) * (magnitude + 1);
    if (hi < std::min(0.0, fc) - tolerance || lo > std::max(0.0, fc) + tolerance) return false;
  }
  return true;
}

}  // namespace

TrianglePartitioner::TrianglePartitioner(const TileGrid& grid, const WorldTransform& transform, BinBy by,
                                         std::string binsPath, uint64_t bufferBytes)
    : grid_(grid), transform_(transform), by_(by),
      bufferRecords_(std::max<size_t>(kFirstBufferRecords, bufferBytes / sizeof(Record))),
      bins_(std::make_unique<AtomicFileWriter>(std::move(binsPath))) {}

TrianglePartitioner::~TrianglePartitioner() = default;

void TrianglePartitioner::add(std::span<const Triangle> triangles) {
  const int64_t gridSize = int64_t{1} << grid_.depth;
  const int k = grid_.tileDepth;
  int64_t lo[3], hi[3];
  for (const Triangle& t : triangles) {
    ++summary_.triangles;
    if (!cellRangeOf(t, transform_, gridSize, lo, hi)) continue;
    for (int a = 0; a < 3; ++a) lo[a] >>= k, hi[a] >>= k;
    if (by_ == BinBy::Column) lo[2] = hi[2] = 0;
    double u[3][2];  // the projection in voxel units, by cellRangeOf's division
    for (int i = 0; i < 3; ++i)
      for (int a = 0; a < 2; ++a) u[i][a] = (t.v[i][a] - transform_.origin[a]) / transform_.voxelSize;
    for (int64_t tx = lo[0]; tx <= hi[0]; ++tx)
      for (int64_t ty = lo[1]; ty <= hi[1]; ++ty)
        for (int64_t tz = lo[2]; tz <= hi[2]; ++tz) {
          if (by_ == BinBy::Column && (lo[0] < hi[0] || lo[1] < hi[1]) &&
              !projectionMayMeetSquare(u, double(tx << k) - 2, double((tx + 1) << k) + 2, double(ty << k) - 2, double((ty + 1) << k) + 2))
            continue;
          const uint64_t bin = by_ == BinBy::Column ? uint64_t(tx) * uint64_t(grid_.tilesPerAxis()) + uint64_t(ty)
                                                    : grid_.tileIndex(tx, ty, tz);
          if (buffer_.size() == buffer_.capacity() && !grow()) flush();
          buffer_.push_back({bin, t});
        }
  }
}

// The buffer takes memory as triangles come, not its whole share up front (a
// small mesh under a large --memory): it doubles while the old and the new
// buffer together fit the share, so it ends between a third and two thirds
// of it. False when it may not grow: then it is flushed.
bool TrianglePartitioner::grow() {
  const size_t next = std::max<size_t>(kFirstBufferRecords, buffer_.capacity() * 2);
  if (buffer_.capacity() + next > bufferRecords_) return false;
  buffer_.reserve(next);
  return true;
}

// One run: the buffer sorted by bin, each bin's triangles one extent.
void TrianglePartitioner::flush() {
  if (buffer_.empty()) return;
  // In place: the order within a bin does not matter (voxels are a set), and
  // a stable sort would allocate a second buffer.
  std::sort(buffer_.begin(), buffer_.end(), [](const Record& a, const Record& b) { return a.bin < b.bin; });
  std::vector<Triangle> out;
  out.reserve(std::min<size_t>(buffer_.size(), 1 << 14));
  for (size_t i = 0; i < buffer_.size();) {
    size_t end = i;
    while (end < buffer_.size() && buffer_[end].bin == buffer_[i].bin && end - i < kMaxExtentTriangles) ++end;
    const uint64_t offset = bins_->written();
    XXH3_state_t* state = XXH3_createState();
    XXH3_64bits_reset(state);
    for (size_t j = i; j < end;) {
      out.clear();
      for (; j < end && out.size() < out.capacity(); ++j) out.push_back(buffer_[j].triangle);
      XXH3_64bits_update(state, out.data(), out.size() * kRecordBytes);
      bins_->write(out.data(), out.size() * kRecordBytes);
    }
    extents_.insert(extents_.end(), {buffer_[i].bin, offset, uint64_t(end - i), XXH3_64bits_digest(state)});
    XXH3_freeState(state);
    summary_.records += end - i;
    i = end;
  }
  buffer_.clear();
}

PartitionSummary TrianglePartitioner::finish() {
  flush();
  // The index goes at the end of the same file (magic, extent count, the
  // extents, XXH3-64 of the index, then the index's offset): the bins and
  // their index are committed together, so they cannot disagree.
  std::vector<uint64_t> bins;
  for (size_t i = 0; i < extents_.size(); i += 4) bins.push_back(extents_[i]);
  std::sort(bins.begin(), bins.end());
  summary_.bins = uint64_t(std::unique(bins.begin(), bins.end()) - bins.begin());
  std::vector<uint8_t> index(sizeof kIndexMagic + 8 + extents_.size() * 8);
  const uint64_t count = extents_.size() / 4;
  std::memcpy(index.data(), kIndexMagic, sizeof kIndexMagic);
  std::memcpy(index.data() + 8, &count, 8);
  std::memcpy(index.data() + 16, extents_.data(), extents_.size() * 8);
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
  auto corrupt = [&](const std::string& fault) { throw Error(ErrorKind::Format, binsPath + ": " + fault); };
  fd_ = ::open(binsPath.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throwIoError(binsPath, "cannot open", errno);
  struct stat st{};
  if (::fstat(fd_, &st) != 0) throwIoError(binsPath, "cannot stat", errno);
  const uint64_t fileBytes = uint64_t(st.st_size);
  uint64_t indexOffset = 0;
  if (fileBytes < 32) corrupt("too short to hold a bin index");
  readExactlyAt(fd_, binsPath, &indexOffset, 8, fileBytes - 8);
  if (indexOffset > fileBytes - 32) corrupt("the bin index offset points outside the file");
  std::vector<uint8_t> index(size_t(fileBytes - 8 - indexOffset));
  readExactlyAt(fd_, binsPath, index.data(), index.size(), indexOffset);
  if (std::memcmp(index.data(), kIndexMagic, 8) != 0) corrupt("no bin index at byte " + std::to_string(indexOffset));
  uint64_t count = 0, stored = 0;
  std::memcpy(&count, index.data() + 8, 8);
  if (count > (index.size() - 24) / 32 || index.size() != 24 + count * 32) corrupt("truncated or overlong bin index");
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
    if (w[2] == 0 || w[2] > indexOffset / kRecordBytes || w[1] > indexOffset - w[2] * kRecordBytes)
      corrupt("extent " + std::to_string(i) + " lies outside the triangles");
    entries[i] = {w[0], {w[1], w[2], w[3]}};
  }
  std::stable_sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.bin < b.bin; });
  for (const Entry& e : entries) {
    if (binIds_.empty() || binIds_.back() != e.bin) binIds_.push_back(e.bin), extents_.emplace_back();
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

void TriangleBins::read(uint64_t bin, const std::function<void(std::span<const Triangle>)>& use) const {
  const auto it = std::lower_bound(binIds_.begin(), binIds_.end(), bin);
  if (it == binIds_.end() || *it != bin) return;
  // A whole extent is read and checked before any of it is used: a torn or
  // corrupt bin must not reach the voxels. Extents are at most one run.
  std::vector<Triangle> batch;
  for (const Extent& e : extents_[size_t(it - binIds_.begin())]) {
    batch.resize(e.triangles);
    auto* bytes = reinterpret_cast<char*>(batch.data());
    const size_t total = e.triangles * kRecordBytes;
    readExactlyAt(fd_, binsPath_, bytes, total, e.offset);
    if (XXH3_64bits(bytes, total) != e.checksum)
      throw Error(ErrorKind::Format, binsPath_ + ": bytes " + std::to_string(e.offset) + ".." + std::to_string(e.offset + total) +
                                         " (bin " + std::to_string(bin) + "): checksum mismatch");
    use(batch);
  }
}

}  // namespace svodag
