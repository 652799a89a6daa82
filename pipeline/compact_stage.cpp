#include "pipeline/compact_stage.h"

#include <fcntl.h>
#include <unistd.h>
#include <xxhash.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstring>
#include <numeric>

#include "core/error.h"
#include "formats/compact.h"
#include "formats/file_io.h"

namespace svodag {

namespace {

// A merged plain level read front to back, through a buffer when it is a file.
class LevelReader {
 public:
  explicit LevelReader(const LevelSource& source) : source_(source) {
    if (source.file.empty()) return;
    fd_ = ::open(source.file.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd_ < 0) throwIoError(source.file, "cannot open", errno);
    const off_t end = ::lseek(fd_, 0, SEEK_END);
    if (end < 0) throwIoError(source.file, "cannot size", errno);
    size_ = uint64_t(end);
  }
  LevelReader(const LevelReader&) = delete;
  LevelReader& operator=(const LevelReader&) = delete;
  ~LevelReader() {
    if (fd_ >= 0) ::close(fd_);
  }
  uint64_t size() const { return fd_ >= 0 ? size_ : source_.bytes.size(); }
  bool done() const { return pos_ >= size(); }
  // The next `count` bytes (count <= kBuffer), valid until the next call.
  const uint8_t* next(size_t count) {
    if (pos_ + count > size())
      throw Error(ErrorKind::Internal, "compact stage: a merged level ends inside a node");
    const uint64_t at = pos_;
    pos_ += count;
    if (fd_ < 0) return source_.bytes.data() + at;
    if (at < start_ || at + count > start_ + buffer_.size()) {
      buffer_.resize(size_t(std::min<uint64_t>(kBuffer, size_ - at)));
      readExactlyAt(fd_, source_.file, buffer_.data(), buffer_.size(), at);
      start_ = at;
    }
    return buffer_.data() + (at - start_);
  }

 private:
  static constexpr size_t kBuffer = size_t{1} << 20;
  const LevelSource& source_;
  int fd_ = -1;
  uint64_t size_ = 0, pos_ = 0, start_ = 0;
  std::vector<uint8_t> buffer_;
};

// Which words of a plain interior level start a node: a reference (a word
// offset) to its node's ordinal in constant time, a bit and a half per word.
class NodeStarts {
 public:
  void add(uint64_t word) {
    if (word / 64 >= bits_.size()) bits_.resize(word / 64 + 1, 0);
    bits_[word / 64] |= uint64_t{1} << (word % 64);
  }
  void finish() {
    before_.resize(bits_.size());
    uint32_t count = 0;
    for (size_t b = 0; b < bits_.size(); ++b) {
      before_[b] = count;
      count += uint32_t(std::popcount(bits_[b]));
    }
  }
  // The ordinal of the node at `word`; Error (Internal) when no node starts there.
  uint32_t ordinal(uint64_t word) const {
    const uint64_t block = word / 64, bit = uint64_t{1} << (word % 64);
    if (block >= bits_.size() || !(bits_[block] & bit))
      throw Error(ErrorKind::Internal, "compact stage: a reference to no node of the merged level");
    return before_[block] + uint32_t(std::popcount(bits_[block] & (bit - 1)));
  }
  uint64_t bytes() const { return bits_.size() * 8 + before_.size() * 4; }

 private:
  std::vector<uint64_t> bits_;
  std::vector<uint32_t> before_;
};

// What the level above needs of a reduced level: each plain node's class
// (by ordinal), where the plain nodes start, and the classes' stabilizers.
struct ClassMap {
  std::vector<uint32_t> node;  // canonical index of each plain node's class
  std::vector<uint8_t> transform;
  NodeStarts starts;                 // interior levels only
  std::vector<uint64_t> stabilizer;  // by canonical index
  uint64_t bytes() const { return node.size() * 5 + starts.bytes() + stabilizer.size() * 8; }
};

// Distinct keys by first appearance, found through an open-addressed table.
class KeyFolder {
 public:
  // The key's id: its index among the distinct keys added so far.
  uint32_t add(const SymNodeKey& key, uint64_t stabilizer) {
    if (2 * (keys_.size() + 1) > table_.size()) grow();
    const size_t length = 8 * size_t(1 + std::popcount(key[0]));
    for (size_t at = XXH3_64bits(key.data(), length) & (table_.size() - 1);;
         at = (at + 1) & (table_.size() - 1)) {
      if (table_[at] == kEmpty) {
        if (keys_.size() >= UINT32_MAX)
          throw Error(ErrorKind::Usage, "a compact DAG level exceeds 2^32 nodes");
        table_[at] = uint32_t(keys_.size());
        keys_.push_back(key);
        stabilizers_.push_back(stabilizer);
        return table_[at];
      }
      if (keys_[table_[at]] == key) return table_[at];
    }
  }
  const std::vector<SymNodeKey>& keys() const { return keys_; }
  const std::vector<uint64_t>& stabilizers() const { return stabilizers_; }
  uint64_t bytes() const {
    return keys_.capacity() * sizeof(SymNodeKey) + stabilizers_.capacity() * 8 + table_.size() * 4;
  }

 private:
  static constexpr uint32_t kEmpty = UINT32_MAX;
  void grow() {
    table_.assign(std::max<size_t>(1024, 2 * table_.size()), kEmpty);
    for (uint32_t id = 0; id < keys_.size(); ++id) {
      const size_t length = 8 * size_t(1 + std::popcount(keys_[id][0]));
      size_t at = XXH3_64bits(keys_[id].data(), length) & (table_.size() - 1);
      while (table_[at] != kEmpty) at = (at + 1) & (table_.size() - 1);
      table_[at] = id;
    }
  }
  std::vector<SymNodeKey> keys_;
  std::vector<uint64_t> stabilizers_;
  std::vector<uint32_t> table_;
};

// A compact level's file, written front to back.
class CompactLevelFile {
 public:
  // Unflushed, as the merged levels: they live only until the file is written.
  explicit CompactLevelFile(const std::string& path) : path_(path), out_(path, false) {}
  void write(std::span<const uint8_t> bytes) { out_.write(bytes.data(), bytes.size()); }
  LevelSource commit(uint64_t nodes) {
    out_.commit();
    return {{}, path_, nodes};
  }

 private:
  std::string path_;
  AtomicFileWriter out_;
};

// The leaf level's classes: the distinct least masks ascending, and the map.
std::vector<uint64_t> reduceLeaves(const LevelSource& plain, SymmetryGroup group, ClassMap& map,
                                   uint64_t& peak) {
  LevelReader reader(plain);
  std::vector<uint64_t> least;
  least.reserve(size_t(reader.size() / 8));
  map.transform.reserve(size_t(reader.size() / 8));
  while (!reader.done()) {
    uint64_t mask;
    std::memcpy(&mask, reader.next(8), 8);
    const LeafClass c = classOfLeaf(group, mask);
    least.push_back(c.representative);
    map.transform.push_back(c.transform);
  }
  std::vector<uint64_t> distinct = least;
  std::sort(distinct.begin(), distinct.end());
  distinct.erase(std::unique(distinct.begin(), distinct.end()), distinct.end());
  peak = std::max(peak, (least.size() + distinct.size()) * 8 + least.size());
  map.node.resize(least.size());
  for (size_t i = 0; i < least.size(); ++i)
    map.node[i] =
        uint32_t(std::lower_bound(distinct.begin(), distinct.end(), least[i]) - distinct.begin());
  map.stabilizer.resize(distinct.size());
  for (size_t k = 0; k < distinct.size(); ++k)
    map.stabilizer[k] = classOfLeaf(group, distinct[k]).stabilizer;
  return distinct;
}

// An interior level's classes over the reduced level below (`below`), in
// canonical order, and this level's map (replacing `below`).
SymLevel reduceInterior(const LevelSource& plain, SymmetryGroup group, bool childrenAreLeaves,
                        ClassMap& below, uint64_t& peak) {
  LevelReader reader(plain);
  KeyFolder folder;
  ClassMap map;
  std::vector<uint32_t> id;  // each plain node's key id, then its canonical index
  SymChild kids[8];
  for (uint64_t word = 0; !reader.done();) {
    uint32_t header;
    std::memcpy(&header, reader.next(4), 4);
    const uint8_t mask = uint8_t(childMaskOf(header));
    const int n = std::popcount(mask);
    const uint8_t* refs = reader.next(size_t(n) * 4);
    for (int c = 0; c < n; ++c) {
      uint32_t ref;
      std::memcpy(&ref, refs + 4 * c, 4);
      const uint32_t ordinal = childrenAreLeaves ? ref : below.starts.ordinal(ref);
      if (ordinal >= below.node.size())
        throw Error(ErrorKind::Internal, "compact stage: a reference beyond the merged level");
      kids[c] = {below.node[ordinal], below.transform[ordinal]};
    }
    const NodeClass cls = classOfNode(group, mask, kids, below.stabilizer);
    id.push_back(folder.add(cls.representative, cls.stabilizer));
    map.transform.push_back(cls.transform);
    map.starts.add(word);
    word += 1 + uint64_t(n);
  }
  map.starts.finish();
  peak = std::max(peak, below.bytes() + folder.bytes() + id.size() * 9 + map.starts.bytes());

  const std::vector<SymNodeKey>& keys = folder.keys();
  std::vector<uint32_t> order(keys.size());
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) { return keys[a] < keys[b]; });
  std::vector<uint32_t> canonical(keys.size());
  SymLevel level;
  level.firstChild.push_back(0);
  map.stabilizer.resize(keys.size());
  for (uint32_t k = 0; k < order.size(); ++k) {
    const SymNodeKey& key = keys[order[k]];
    canonical[order[k]] = k;
    map.stabilizer[k] = folder.stabilizers()[order[k]];
    level.masks.push_back(uint8_t(key[0]));
    for (int i = 0, n = std::popcount(key[0]); i < n; ++i)
      level.children.push_back({uint32_t(key[1 + i] >> 8), uint8_t(key[1 + i] & 0xff)});
    level.firstChild.push_back(level.children.size());
  }
  for (uint32_t& i : id) i = canonical[i];
  map.node = std::move(id);
  below = std::move(map);
  return level;
}

uint64_t levelBytes(const SymLevel& level) {
  return level.masks.capacity() + level.firstChild.capacity() * 8 +
         level.children.capacity() * sizeof(SymChild);
}

}  // namespace

CompactedDag compactMergedLevels(int depth, const std::vector<LevelSource>& plain,
                                 const CompactStageOptions& options) {
  const int count = depth - 1;  // levels, the last the leaves
  if (int(plain.size()) != count)
    throw Error(ErrorKind::Internal, "compact stage: the merge gave the wrong number of levels");
  const Interrupter& interrupter =
      options.interrupter ? *options.interrupter : Interrupter::never();
  CompactedDag out;
  out.levels.resize(size_t(count));
  ClassMap map;
  uint64_t peak = 0;

  // The leaves; they are written once the level above says their order.
  std::vector<uint64_t> leaves = reduceLeaves(plain.back(), options.group, map, peak);
  out.nodes += leaves.size();
  if (options.onLevel) options.onLevel(count - 1);
  std::vector<uint64_t> referenceOf;  // each node of the level below's position (leaf or byte)
  SymLevel pending;                   // the reduced level below, not yet written
  for (int g = count - 2; g >= 0; --g) {
    interrupter.check("while reducing the merged levels");
    SymLevel level = reduceInterior(plain[size_t(g)], options.group, g + 2 == count, map, peak);
    out.nodes += level.nodeCount();
    peak = std::max(peak, map.bytes() + levelBytes(level) + levelBytes(pending) +
                              referenceOf.capacity() * 8 + leaves.capacity() * 8);
    // The level below can be written now: `level` says its order.
    const int below = g + 1;
    CompactLevelFile file(options.levelPath(below));
    if (below + 1 == count) {
      const std::vector<uint32_t> order = compactStoredOrder(leaves.size(), level);
      referenceOf.assign(leaves.size(), 0);
      std::vector<uint64_t> stored(order.size());
      for (size_t k = 0; k < order.size(); ++k) {
        referenceOf[order[k]] = k;
        stored[k] = leaves[order[k]];
      }
      file.write({reinterpret_cast<const uint8_t*>(stored.data()), stored.size() * 8});
      out.levels[size_t(below)] = file.commit(leaves.size());
      leaves = {};
    } else {
      const std::vector<uint32_t> order = compactStoredOrder(pending.nodeCount(), level);
      referenceOf = encodeCompactLevel(pending, options.group, 0, order, referenceOf,
                                       [&](std::span<const uint8_t> piece) { file.write(piece); });
      out.levels[size_t(below)] = file.commit(pending.nodeCount());
    }
    pending = std::move(level);
    if (options.onLevel) options.onLevel(g);
  }
  if (pending.nodeCount() != 1 || map.transform.size() != 1)
    throw Error(ErrorKind::Internal, "compact stage: the merged root level is not one node");
  CompactLevelFile file(options.levelPath(0));
  const uint32_t root[1] = {0};
  encodeCompactLevel(pending, options.group, map.transform[0], root, referenceOf,
                     [&](std::span<const uint8_t> piece) { file.write(piece); });
  out.levels[0] = file.commit(1);
  out.peakBytes = peak;
  return out;
}

}  // namespace svodag
