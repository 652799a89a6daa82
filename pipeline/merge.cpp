#include "pipeline/merge.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cerrno>
#include <cstring>
#include <memory>
#include <numeric>
#include <queue>

#include "core/error.h"
#include "formats/file_io.h"
#include "core/parallel.h"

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

// A scratch file of the merge, open for reading and writing at offsets.
class ScratchFile {
 public:
  ScratchFile(std::string path, uint64_t bytes) : path_(std::move(path)) {
    fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd_ < 0) throwIoError(path_, "cannot create", errno);
    if (::ftruncate(fd_, off_t(bytes)) != 0)
      throwIoError(path_, "cannot size to " + std::to_string(bytes) + " bytes", errno);
  }
  ScratchFile(const ScratchFile&) = delete;
  ScratchFile& operator=(const ScratchFile&) = delete;
  ~ScratchFile() {
    ::close(fd_);
    ::unlink(path_.c_str());  // scratch: gone once its level is merged
  }
  int fd() const { return fd_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
};

// A tile's region of a scratch file, read front to back through a small
// buffer: pass B reads every tile's region at once, so the buffers are what
// its memory grows with.
class RegionReader {
 public:
  RegionReader(const ScratchFile* file, uint64_t offset, uint64_t bytes, size_t buffer)
      : file_(file), offset_(offset), bytes_(bytes), capacity_(std::max<size_t>(buffer, 64)) {}
  uint64_t bytes() const { return bytes_; }
  // `count` bytes at `pos` of the region (pos + count <= bytes()).
  const uint8_t* at(uint64_t pos, size_t count) {
    if (pos < start_ || pos + count > start_ + buffer_.size()) {
      buffer_.resize(size_t(std::min<uint64_t>(std::max(capacity_, count), bytes_ - pos)));
      readExactlyAt(file_->fd(), file_->path(), buffer_.data(), buffer_.size(), offset_ + pos);
      start_ = pos;
    }
    return buffer_.data() + (pos - start_);
  }
  void release() { buffer_ = {}; }

 private:
  const ScratchFile* file_;
  uint64_t offset_, bytes_;
  size_t capacity_;
  uint64_t start_ = 0;
  std::vector<uint8_t> buffer_;
};

// A tile's map (its node's reference -> the merged node's reference) for one
// level, written as pass B finds them: entries come in increasing order of
// the tile's reference, so a small window is buffered and written at once.
class MapWriter {
 public:
  MapWriter(const ScratchFile* file, uint64_t offset, uint64_t entries, size_t buffer)
      : file_(file),
        offset_(offset),
        entries_(entries),
        capacity_(std::max<size_t>(buffer / 4, 16)) {}
  void set(uint64_t index, uint32_t value) {
    if (index >= base_ + window_.size() && index < base_ + capacity_ && !window_.empty()) {
      window_.resize(size_t(index - base_) + 1, 0);
    } else if (window_.empty() || index >= base_ + capacity_) {
      flush();
      base_ = index;
      window_.assign(1, 0);
    }
    window_[size_t(index - base_)] = value;
  }
  void flush() {
    if (window_.empty()) return;
    if (base_ + window_.size() > entries_)
      throw Error(ErrorKind::Internal,
                  file_->path() + ": merge: a map entry beyond its tile's level");
    writeExactlyAt(file_->fd(), file_->path(), window_.data(), window_.size() * 4,
                   offset_ + base_ * 4);
    window_ = {};
  }

 private:
  const ScratchFile* file_;
  uint64_t offset_, entries_;
  size_t capacity_;
  uint64_t base_ = 0;
  std::vector<uint32_t> window_;
};

// What the merge knows of one tile: where its levels are in its file.
struct TileState {
  std::string path;
  std::vector<std::pair<uint64_t, uint64_t>>
      levels;  // offset and bytes of each level in the file, root first
};

template <class T>
std::span<const uint8_t> bytesOf(std::span<const T> items) {
  return {reinterpret_cast<const uint8_t*>(items.data()), items.size_bytes()};
}

// Byte offsets of each tile's region in a file laid out tile after tile.
std::vector<uint64_t> regions(const std::vector<uint64_t>& sizes) {
  std::vector<uint64_t> offsets(sizes.size() + 1, 0);
  for (size_t t = 0; t < sizes.size(); ++t) offsets[t + 1] = offsets[t] + sizes[t];
  return offsets;
}

// Each tile's buffers in pass B: `bytes` for all of them together (a read
// and a map buffer per tile); beyond 256 KiB a buffer reads no faster.
size_t bufferPerTile(size_t tiles, uint64_t bytes) {
  return size_t(
      std::clamp<uint64_t>(bytes / 2 / std::max<size_t>(1, tiles), 256, uint64_t{256} << 10));
}

// Pass A of a level: every tile's nodes with their children's references
// replaced by the merged ones (from the level below's map), into the tile's
// region of `remapped`. One tile at a time per thread: its level and its
// child map are all it holds. Leaves are copied as they are.
void remapLevel(const std::vector<TileState>& tiles, int l, bool leaves,
                const ScratchFile* childMap, const std::vector<uint64_t>& childMapRegions,
                const ScratchFile& remapped, const std::vector<uint64_t>& remappedRegions,
                int threads, const Interrupter& interrupter) {
  std::atomic<size_t> next{0};
  onThreads(threads, [&](int) {
    std::vector<uint32_t> words, map;
    std::vector<uint8_t> bytes;
    for (size_t t; (t = next.fetch_add(1)) < tiles.size();) {
      interrupter.check("while merging the tiles");
      const auto [offset, size] = tiles[t].levels[size_t(l)];
      bytes.resize(size_t(size));
      const int fd = ::open(tiles[t].path.c_str(), O_RDONLY | O_CLOEXEC);
      if (fd < 0) throwIoError(tiles[t].path, "cannot open", errno);
      try {
        readExactlyAt(fd, tiles[t].path, bytes.data(), bytes.size(), offset);
      } catch (...) {
        ::close(fd);
        throw;
      }
      ::close(fd);
      if (!leaves && !bytes.empty()) {  // memcpy from an empty vector's null data() is undefined
        map.resize(size_t((childMapRegions[t + 1] - childMapRegions[t]) / 4));
        readExactlyAt(childMap->fd(), childMap->path(), map.data(), map.size() * 4,
                      childMapRegions[t]);
        words.resize(bytes.size() / 4);
        std::memcpy(words.data(), bytes.data(), bytes.size());
        for (size_t w = 0; w < words.size();) {
          const int children = std::popcount(childMaskOf(words[w]));
          for (int k = 1; k <= children; ++k) words[w + size_t(k)] = map.at(words[w + size_t(k)]);
          w += 1 + size_t(children);
        }
        std::memcpy(bytes.data(), words.data(), bytes.size());
      }
      writeExactlyAt(remapped.fd(), remapped.path(), bytes.data(), bytes.size(),
                     remappedRegions[t]);
    }
  });
}

// Pass B of the leaf level: a k-way merge of the tiles' sorted leaves.
uint64_t mergeLeaves(size_t tileCount, const ScratchFile& remapped,
                     const std::vector<uint64_t>& regionsOf, const ScratchFile& map,
                     const std::vector<uint64_t>& mapRegions, const std::string& path,
                     size_t buffer) {
  using Head = std::pair<uint64_t, uint32_t>;  // mask, tile
  std::priority_queue<Head, std::vector<Head>, std::greater<Head>> heap;
  std::vector<uint64_t> pos(tileCount, 0);
  std::vector<RegionReader> readers;
  std::vector<MapWriter> maps;
  auto leafAt = [&](uint32_t t) {
    uint64_t mask;
    std::memcpy(&mask, readers[t].at(pos[t] * 8, 8), 8);
    return mask;
  };
  for (uint32_t t = 0; t < tileCount; ++t) {
    readers.emplace_back(&remapped, regionsOf[t], regionsOf[t + 1] - regionsOf[t], buffer);
    maps.emplace_back(&map, mapRegions[t], (mapRegions[t + 1] - mapRegions[t]) / 4, buffer);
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
    maps[t].set(pos[t], uint32_t(count - 1));
    if (++pos[t] * 8 < readers[t].bytes()) {
      heap.push({leafAt(t), t});
    } else {
      readers[t].release();
      maps[t].flush();
    }
  }
  out.commit();
  return count;
}

// Pass B of an interior level: a k-way merge of the tiles' remapped nodes
// (sorted, because the remapping is increasing), equal nodes folded.
uint64_t mergeInterior(size_t tileCount, const ScratchFile& remapped,
                       const std::vector<uint64_t>& regionsOf, const ScratchFile& map,
                       const std::vector<uint64_t>& mapRegions, const std::string& path,
                       size_t buffer) {
  struct Cursor {
    RegionReader reader;
    MapWriter map;
    uint64_t pos = 0;  // word offset in the tile's level
    uint32_t node[9] = {};
    int length = 0;
  };
  std::vector<Cursor> cursors;
  auto load = [&](uint32_t t) {
    Cursor& c = cursors[t];
    std::memcpy(&c.node[0], c.reader.at(c.pos * 4, 4), 4);
    const int children = std::popcount(childMaskOf(c.node[0]));
    if ((c.pos + 1 + uint64_t(children)) * 4 > c.reader.bytes())
      throw Error(ErrorKind::Internal, "merge: a node runs past its level");
    std::memcpy(&c.node[1], c.reader.at(c.pos * 4 + 4, size_t(children) * 4), size_t(children) * 4);
    c.length = 1 + children;
  };
  auto greater = [&](uint32_t a, uint32_t b) {
    const Cursor &ca = cursors[a], &cb = cursors[b];
    return std::lexicographical_compare(cb.node, cb.node + cb.length, ca.node, ca.node + ca.length);
  };
  std::priority_queue<uint32_t, std::vector<uint32_t>, decltype(greater)> heap(greater);
  for (uint32_t t = 0; t < tileCount; ++t) {
    cursors.push_back(
        {RegionReader(&remapped, regionsOf[t], regionsOf[t + 1] - regionsOf[t], buffer),
         MapWriter(&map, mapRegions[t], (mapRegions[t + 1] - mapRegions[t]) / 4, buffer)});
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
      if (words + uint64_t(c.length) > UINT32_MAX)
        throw Error(ErrorKind::Usage, "a DAG level exceeds 2^32 words");
      out.put(c.node, size_t(c.length));
      lastOffset = uint32_t(words);
      words += uint64_t(c.length);
      std::copy(c.node, c.node + c.length, last);
      lastLength = c.length;
      ++count;
    }
    c.map.set(c.pos, lastOffset);
    c.pos += uint64_t(c.length);
    if (c.pos * 4 < c.reader.bytes()) {
      load(t);
      heap.push(t);
    } else {
      c.reader.release();
      c.map.flush();
    }
  }
  out.commit();
  return count;
}

// The levels above the tiles, in memory: at most one node per tile per level.
void buildTopLevels(const TileGrid& grid, std::vector<std::pair<uint64_t, uint32_t>> entries,
                    MergedDag& out) {
  for (int g = grid.tileLevels() - 1; g >= 0; --g) {
    // Group the entries (key, reference) by parent: one node per parent.
    std::vector<std::vector<uint32_t>> nodes;
    std::vector<uint64_t> parents;
    for (const auto& [key, ref] : entries) {
      if (parents.empty() || parents.back() != key >> 3)
        parents.push_back(key >> 3), nodes.push_back({0});
      nodes.back()[0] |= 1u << (key & 7);
      nodes.back().push_back(ref);
    }
    std::vector<uint32_t> order(nodes.size());
    std::iota(order.begin(), order.end(), 0u);
    std::sort(order.begin(), order.end(),
              [&](uint32_t a, uint32_t b) { return nodes[a] < nodes[b]; });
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
  for (size_t g = 0; g < topLevels.size(); ++g)
    out.push_back({bytesOf(std::span<const uint32_t>(topLevels[g])), {}, nodesPerLevel[g]});
  for (size_t i = 0; i < levelFiles.size(); ++i)
    out.push_back({{}, levelFiles[i], nodesPerLevel[topLevels.size() + i]});
  return out;
}

MergedDag mergeTileDags(const TileGrid& grid, const std::vector<TileDagFile>& tiles,
                        const MergeOptions& options) {
  if (tiles.empty()) throw Error(ErrorKind::Internal, "merge: no tiles");
  std::vector<TileState> states;
  states.reserve(tiles.size());
  for (size_t i = 0; i < tiles.size(); ++i) {
    if (i > 0 && tiles[i].tile <= tiles[i - 1].tile)
      throw Error(ErrorKind::Internal, "merge: tiles out of order");
    // Validated in full (one tile mapped at a time), then read with pread.
    const SvdagFile file = SvdagFile::open(tiles[i].path);
    const DagView& dag = file.contents().dag;
    if (dag.depth != grid.tileDepth)
      throw Error(ErrorKind::Format,
                  tiles[i].path + ": tile of depth " + std::to_string(dag.depth) +
                      ", the build's tiles have depth " + std::to_string(grid.tileDepth));
    TileState state;
    state.path = tiles[i].path;
    const uint8_t* base = file.bytes().data();
    for (const auto& level : dag.interior)
      state.levels.push_back(
          {uint64_t(reinterpret_cast<const uint8_t*>(level.data()) - base), level.size_bytes()});
    state.levels.push_back({uint64_t(reinterpret_cast<const uint8_t*>(dag.leaves.data()) - base),
                            dag.leaves.size_bytes()});
    states.push_back(std::move(state));
  }
  MergedDag out;
  out.topLevels.resize(size_t(grid.tileLevels()));
  out.nodesPerLevel.resize(size_t(grid.depth - 1));
  out.levelFiles.resize(size_t(grid.tileDepth - 1));
  // Tile-local level l is global level l + tileLevels. Its map has one entry
  // per reference into the level: per leaf, or per word of an interior level.
  const int tileLeaf = grid.tileDepth - 2;
  auto levelSizes = [&](int l) {
    std::vector<uint64_t> sizes;
    for (const TileState& s : states) sizes.push_back(s.levels[size_t(l)].second);
    return sizes;
  };
  auto mapSizes = [&](int l) {
    std::vector<uint64_t> sizes;
    for (const TileState& s : states)
      sizes.push_back(s.levels[size_t(l)].second / (l == tileLeaf ? 8 : 4) * 4);
    return sizes;
  };
  std::unique_ptr<ScratchFile> childMap;
  std::vector<uint64_t> childMapRegions;
  for (int l = tileLeaf; l >= 0; --l) {
    const int g = l + grid.tileLevels();
    const auto remappedRegions = regions(levelSizes(l));
    const auto mapRegions = regions(mapSizes(l));
    auto remapped =
        std::make_unique<ScratchFile>(options.scratchPath("remapped"), remappedRegions.back());
    remapLevel(states, l, l == tileLeaf, childMap.get(), childMapRegions, *remapped,
               remappedRegions, options.threads,
               options.interrupter ? *options.interrupter : Interrupter::never());
    childMap.reset();
    auto map = std::make_unique<ScratchFile>(options.scratchPath("map"), mapRegions.back());
    out.levelFiles[size_t(l)] = options.levelPath(g);
    const size_t buffer = bufferPerTile(states.size(), options.bufferBytes);
    out.bufferPerTile = buffer;
    out.nodesPerLevel[size_t(g)] =
        l == tileLeaf ? mergeLeaves(states.size(), *remapped, remappedRegions, *map, mapRegions,
                                    out.levelFiles[size_t(l)], buffer)
                      : mergeInterior(states.size(), *remapped, remappedRegions, *map, mapRegions,
                                      out.levelFiles[size_t(l)], buffer);
    remapped.reset();
    childMap = std::move(map);
    childMapRegions = mapRegions;
    if (options.onLevel) options.onLevel(g);
  }
  // Every tile's root is the first (only) node of its level 0.
  std::vector<std::pair<uint64_t, uint32_t>> roots;
  for (size_t i = 0; i < tiles.size(); ++i) {
    uint32_t root = 0;
    readExactlyAt(childMap->fd(), childMap->path(), &root, 4, childMapRegions[i]);
    roots.push_back({tiles[i].tile, root});
  }
  childMap.reset();
  buildTopLevels(grid, std::move(roots), out);
  return out;
}

}  // namespace svodag
