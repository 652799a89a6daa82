#include "pipeline/merge.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstring>
#include <numeric>
#include <queue>

#include "core/error.h"
#include "formats/file_io.h"

namespace svodag {

namespace {

// A merged level, written front to back through a buffer.
class LevelWriter {
 public:
  // Unflushed: merged levels live only until the file is written.
  explicit LevelWriter(const std::string& path) : out_(path, false) { buffer_.reserve(kBuffer); }
  template <class T>
  void put(const T* items, size_t count) {
    const auto* bytes = reinterpret_cast<const uint8_t*>(items);
    buffer_.insert(buffer_.end(), bytes, bytes + count * sizeof(T));
    if (buffer_.size() >= kBuffer) flush();
  }
  void commit() {
    flush();
    out_.commit();
  }

 private:
  static constexpr size_t kBuffer = size_t{1} << 20;
  void flush() {
    out_.write(buffer_.data(), buffer_.size());
    buffer_.clear();
  }
  AtomicFileWriter out_;
  std::vector<uint8_t> buffer_;
};

// Word offset -> node ordinal in an interior level: one bit per word where a
// node starts, and the count of starts before each 64-word block.
class NodeStarts {
 public:
  NodeStarts() = default;
  // Built while a cursor walks the level: mark() every node's first word in
  // order, then finish(). (Walking the level again would read it back in.)
  explicit NodeStarts(size_t words) : bits_(words / 64 + 1, 0) {}
  void mark(size_t offset) { bits_[offset / 64] |= uint64_t{1} << (offset % 64); }
  void finish() {
    before_.resize(bits_.size());
    uint32_t count = 0;
    for (size_t b = 0; b < bits_.size(); ++b) before_[b] = count, count += uint32_t(std::popcount(bits_[b]));
  }
  uint32_t ordinal(uint32_t offset) const {
    return before_[offset / 64] + uint32_t(std::popcount(bits_[offset / 64] & ((uint64_t{1} << (offset % 64)) - 1)));
  }

 private:
  std::vector<uint64_t> bits_;
  std::vector<uint32_t> before_;
};

// One level of a tile's file, read front to back through a small buffer
// with pread: the merge reads thousands of tiles at once, and memory-mapped
// files would keep a page (or a large folio) of each resident, counted in
// the build's memory. The file is opened for each refill, so the number of
// open files does not grow with the number of tiles.
class SectionReader {
 public:
  SectionReader() = default;
  SectionReader(std::string path, uint64_t offset, uint64_t bytes, size_t buffer)
      : path_(std::move(path)), offset_(offset), bytes_(bytes), capacity_(std::max<size_t>(buffer, 64)) {}

  uint64_t bytes() const { return bytes_; }
  // `count` bytes at `pos` of the section (pos + count <= bytes()).
  const uint8_t* at(uint64_t pos, size_t count) {
    if (pos < start_ || pos + count > start_ + buffer_.size()) refill(pos);
    return buffer_.data() + (pos - start_);
  }
  void release() { buffer_ = {}; }

 private:
  void refill(uint64_t pos) {
    const size_t want = size_t(std::min<uint64_t>(capacity_, bytes_ - pos));
    buffer_.resize(want);
    const int fd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) throwIoError(path_, "cannot open", errno);
    for (size_t done = 0; done < want;) {
      const ssize_t n = ::pread(fd, buffer_.data() + done, want - done, off_t(offset_ + pos + done));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        const int err = n < 0 ? errno : EIO;
        ::close(fd);
        throwIoError(path_, "read failed at byte " + std::to_string(offset_ + pos + done) + " (did the tile change after it was checked?)", err);
      }
      done += size_t(n);
    }
    ::close(fd);
    start_ = pos;
  }

  std::string path_;
  uint64_t offset_ = 0, bytes_ = 0;
  size_t capacity_ = 64;
  uint64_t start_ = 0;
  std::vector<uint8_t> buffer_;
};

// What the merge keeps of one tile while it works up through the levels.
struct TileState {
  std::string path;
  std::vector<std::pair<uint64_t, uint64_t>> levels;  // offset and bytes of each level in the file, root first
  std::vector<uint32_t> childMap;  // node ordinal in the level below -> merged reference
  NodeStarts childStarts;          // for an interior level below
};

// Each tile reads through a buffer of its own: about 32 MiB for all of them.
size_t readBuffer(size_t tiles) { return std::clamp<size_t>((size_t{32} << 20) / std::max<size_t>(1, tiles), 4096, size_t{1} << 20); }

template <class T>
std::span<const uint8_t> bytesOf(std::span<const T> items) {
  return {reinterpret_cast<const uint8_t*>(items.data()), items.size_bytes()};
}

uint64_t mergeLeaves(std::vector<TileState>& tiles, const std::string& path) {
  using Head = std::pair<uint64_t, uint32_t>;  // mask, tile
  std::priority_queue<Head, std::vector<Head>, std::greater<Head>> heap;
  std::vector<uint64_t> pos(tiles.size(), 0);
  std::vector<SectionReader> readers(tiles.size());
  auto leafAt = [&](uint32_t t) {
    uint64_t mask;
    std::memcpy(&mask, readers[t].at(pos[t] * 8, 8), 8);
    return mask;
  };
  for (uint32_t t = 0; t < tiles.size(); ++t) {
    const auto [offset, bytes] = tiles[t].levels.back();
    readers[t] = SectionReader(tiles[t].path, offset, bytes, readBuffer(tiles.size()));
    tiles[t].childMap.clear();
    tiles[t].childMap.reserve(bytes / 8);
    heap.push({leafAt(t), t});
  }
  LevelWriter out(path);
  uint64_t count = 0, last = 0;
  while (!heap.empty()) {
    const auto [mask, t] = heap.top();
    heap.pop();
    if (count == 0 || mask != last) {
      if (count == UINT32_MAX) throw Error(ErrorKind::Usage, "the leaf level exceeds 2^32 nodes");
      out.put(&mask, 1);
      last = mask, ++count;
    }
    tiles[t].childMap.push_back(uint32_t(count - 1));
    if (++pos[t] * 8 < readers[t].bytes()) heap.push({leafAt(t), t});
    else readers[t].release();
  }
  out.commit();
  return count;
}

// One interior level of the tiles (tile-local level l), merged.
uint64_t mergeInterior(std::vector<TileState>& tiles, int l, bool childIsLeaf, const std::string& path) {
  struct Cursor {
    SectionReader reader;
    uint64_t pos = 0;  // word offset in the level
    uint64_t words = 0;
    uint32_t node[9];
    int length = 0;
  };
  std::vector<Cursor> cursors(tiles.size());
  auto load = [&](uint32_t t) {
    Cursor& c = cursors[t];
    uint32_t header;
    std::memcpy(&header, c.reader.at(c.pos * 4, 4), 4);
    const int children = std::popcount(childMaskOf(header));
    if (c.pos + 1 + uint64_t(children) > c.words) throw Error(ErrorKind::Internal, tiles[t].path + ": a node runs past its level");
    uint32_t refs[8];
    std::memcpy(refs, c.reader.at(c.pos * 4 + 4, size_t(children) * 4), size_t(children) * 4);
    c.node[0] = header;
    for (int k = 0; k < children; ++k) c.node[1 + k] = tiles[t].childMap[childIsLeaf ? refs[k] : tiles[t].childStarts.ordinal(refs[k])];
    c.length = 1 + children;
  };
  auto greater = [&](uint32_t a, uint32_t b) {
    const Cursor &ca = cursors[a], &cb = cursors[b];
    return std::lexicographical_compare(cb.node, cb.node + cb.length, ca.node, ca.node + ca.length);
  };
  std::priority_queue<uint32_t, std::vector<uint32_t>, decltype(greater)> heap(greater);
  std::vector<std::vector<uint32_t>> maps(tiles.size());
  std::vector<NodeStarts> starts;
  for (uint32_t t = 0; t < tiles.size(); ++t) {
    const auto [offset, bytes] = tiles[t].levels[size_t(l)];
    cursors[t].reader = SectionReader(tiles[t].path, offset, bytes, readBuffer(tiles.size()));
    cursors[t].words = bytes / 4;
    starts.emplace_back(size_t(bytes / 4));
    load(t);
    heap.push(t);
  }
  LevelWriter out(path);
  uint64_t count = 0, words = 0;
  uint32_t last[9];
  int lastLength = 0;
  uint32_t lastOffset = 0;
  while (!heap.empty()) {
    const uint32_t t = heap.top();
    heap.pop();
    Cursor& c = cursors[t];
    if (count == 0 || !std::equal(c.node, c.node + c.length, last, last + lastLength)) {
      if (words + uint64_t(c.length) > UINT32_MAX) throw Error(ErrorKind::Usage, "a DAG level exceeds 2^32 words");
      out.put(c.node, size_t(c.length));
      lastOffset = uint32_t(words);
      words += uint64_t(c.length);
      std::copy(c.node, c.node + c.length, last);
      lastLength = c.length;
      ++count;
    }
    maps[t].push_back(lastOffset);
    starts[t].mark(size_t(c.pos));
    c.pos += uint64_t(c.length);
    if (c.pos < c.words) {
      load(t);
      heap.push(t);
    } else {
      c.reader.release();
    }
  }
  out.commit();
  for (uint32_t t = 0; t < tiles.size(); ++t) {
    starts[t].finish();
    tiles[t].childStarts = std::move(starts[t]);
    tiles[t].childMap = std::move(maps[t]);
  }
  return count;
}

// The levels above the tiles, in memory: at most one node per tile per level.
void buildTopLevels(const TileGrid& grid, std::vector<std::pair<uint64_t, uint32_t>> entries, MergedDag& out) {
  for (int g = grid.tileLevels() - 1; g >= 0; --g) {
    // Group the entries (key, reference) by parent: one node per parent.
    std::vector<std::vector<uint32_t>> nodes;
    std::vector<uint64_t> parents;
    for (const auto& [key, ref] : entries) {
      if (parents.empty() || parents.back() != key >> 3) parents.push_back(key >> 3), nodes.push_back({0});
      nodes.back()[0] |= 1u << (key & 7);
      nodes.back().push_back(ref);
    }
    std::vector<uint32_t> order(nodes.size());
    std::iota(order.begin(), order.end(), 0u);
    std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) { return nodes[a] < nodes[b]; });
    std::vector<uint32_t>& words = out.topLevels[size_t(g)];
    std::vector<uint32_t> offsetOf(nodes.size());
    uint64_t count = 0;
    for (size_t r = 0; r < order.size(); ++r) {
      const auto& node = nodes[order[r]];
      if (r == 0 || node != nodes[order[r - 1]]) {
        offsetOf[order[r]] = uint32_t(words.size());
        words.insert(words.end(), node.begin(), node.end());
        ++count;
      } else {
        offsetOf[order[r]] = offsetOf[order[r - 1]];
      }
    }
    out.nodesPerLevel[size_t(g)] = count;
    entries.clear();
    for (size_t i = 0; i < nodes.size(); ++i) entries.push_back({parents[i], offsetOf[i]});
  }
}

}  // namespace

std::vector<LevelSource> MergedDag::levels() const {
  std::vector<LevelSource> out;
  for (size_t g = 0; g < topLevels.size(); ++g) out.push_back({bytesOf(std::span<const uint32_t>(topLevels[g])), {}, nodesPerLevel[g]});
  for (size_t i = 0; i < levelFiles.size(); ++i) out.push_back({{}, levelFiles[i], nodesPerLevel[topLevels.size() + i]});
  return out;
}

MergedDag mergeTileDags(const TileGrid& grid, const std::vector<TileDagFile>& tiles,
                        const std::function<std::string(int)>& levelPath, const std::function<void(int)>& onLevel) {
  if (tiles.empty()) throw Error(ErrorKind::Internal, "merge: no tiles");
  std::vector<TileState> states;
  states.reserve(tiles.size());
  for (size_t i = 0; i < tiles.size(); ++i) {
    if (i > 0 && tiles[i].tile <= tiles[i - 1].tile) throw Error(ErrorKind::Internal, "merge: tiles out of order");
    // Validated in full (one tile mapped at a time), then read with pread.
    const SvdagFile file = SvdagFile::open(tiles[i].path);
    const DagView& dag = file.contents().dag;
    if (dag.depth != grid.tileDepth)
      throw Error(ErrorKind::Format, tiles[i].path + ": tile of depth " + std::to_string(dag.depth) +
                                         ", the build's tiles have depth " + std::to_string(grid.tileDepth));
    TileState state;
    state.path = tiles[i].path;
    const uint8_t* base = file.bytes().data();
    for (const auto& level : dag.interior)
      state.levels.push_back({uint64_t(reinterpret_cast<const uint8_t*>(level.data()) - base), level.size_bytes()});
    state.levels.push_back({uint64_t(reinterpret_cast<const uint8_t*>(dag.leaves.data()) - base), dag.leaves.size_bytes()});
    states.push_back(std::move(state));
  }
  const int leafLevel = grid.depth - 2;
  MergedDag out;
  out.topLevels.resize(size_t(grid.tileLevels()));
  out.nodesPerLevel.resize(size_t(grid.depth - 1));
  out.levelFiles.resize(size_t(grid.tileDepth - 1));
  // Tile-local level l is global level l + tileLevels.
  const int tileLeaf = grid.tileDepth - 2;
  out.levelFiles[size_t(tileLeaf)] = levelPath(leafLevel);
  out.nodesPerLevel[size_t(leafLevel)] = mergeLeaves(states, out.levelFiles[size_t(tileLeaf)]);
  onLevel(leafLevel);
  for (int l = tileLeaf - 1; l >= 0; --l) {
    const int g = l + grid.tileLevels();
    out.levelFiles[size_t(l)] = levelPath(g);
    out.nodesPerLevel[size_t(g)] = mergeInterior(states, l, l + 1 == tileLeaf, out.levelFiles[size_t(l)]);
    onLevel(g);
  }
  // Every tile's root is the first (only) node of its level 0.
  std::vector<std::pair<uint64_t, uint32_t>> roots;
  for (size_t i = 0; i < tiles.size(); ++i) roots.push_back({tiles[i].tile, states[i].childMap.at(0)});
  states.clear();
  buildTopLevels(grid, std::move(roots), out);
  return out;
}

}  // namespace svodag
