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
#include "core/parallel.h"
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

// In a map's transform byte: the class has a stabilizer beyond the identity.
constexpr uint8_t kSymmetric = 0x80;

// What the level above needs of a reduced level: each plain node's class
// (by ordinal), where the plain nodes start, and the classes' stabilizers.
struct ClassMap {
  std::vector<uint32_t> node;        // canonical index of each plain node's class
  std::vector<uint8_t> transform;    // below 48, | kSymmetric
  NodeStarts starts;                 // interior levels only
  std::vector<uint64_t> stabilizer;  // by canonical index
  uint64_t bytes() const { return node.size() * 5 + starts.bytes() + stabilizer.size() * 8; }
};

// A reduced level in the order its nodes first appeared, folded through an
// open-addressed table, and its canonical order: the nodes are not moved
// into that order (a second copy of the level), they are named through it.
struct FoldedLevel {
  SymLevel level;                    // distinct nodes, by first appearance
  std::vector<uint64_t> stabilizer;  // by first appearance
  std::vector<uint32_t> byRank;      // canonical index -> first appearance
  uint64_t bytes() const {           // those touched: the reserved rest is never resident
    return level.masks.size() + level.firstChild.size() * 8 +
           level.children.size() * sizeof(SymChild) + stabilizer.size() * 8 + byRank.size() * 4;
  }
};

uint64_t hashOf(const SymNodeKey& key) {
  return XXH3_64bits(key.data(), 8 * size_t(1 + std::popcount(key[0])));
}

SymNodeKey keyAt(const SymLevel& level, uint32_t i) {
  SymNodeKey key{};
  key[0] = level.masks[i];
  for (uint64_t c = level.firstChild[i], k = 1; c < level.firstChild[i + 1]; ++c, ++k)
    key[k] = uint64_t(level.children[c].node) << 8 | level.children[c].transform;
  return key;
}

class NodeFolder {
 public:
  NodeFolder(FoldedLevel& out, uint64_t plainNodes, uint64_t plainWords) : out_(out) {
    out.level.firstChild.push_back(0);
    // At most the plain level's nodes: reserved once, no copy while growing.
    out.level.masks.reserve(size_t(plainNodes));
    out.level.firstChild.reserve(size_t(plainNodes + 1));
    out.level.children.reserve(size_t(plainWords - plainNodes));
    out.stabilizer.reserve(size_t(plainNodes));
    grow();  // never empty: prefetch() needs a slot to point at
  }
  // Asks for the slot a key of this hash probes first: the table is read at
  // random, so the fold waits on memory unless the slot is on its way.
  void prefetch(uint64_t hash) const {
    __builtin_prefetch(table_.data() + (uint32_t(hash) & (table_.size() - 1)));
  }
  // The node's index among the distinct nodes folded so far; `hash`: hashOf(key).
  uint32_t add(const SymNodeKey& key, uint64_t hash, uint64_t stabilizer) {
    SymLevel& level = out_.level;
    if (4 * (level.nodeCount() + 1) > 3 * table_.size()) grow();  // at most 3/4 full
    const uint32_t tag = uint32_t(hash);
    for (size_t at = tag & (table_.size() - 1);; at = (at + 1) & (table_.size() - 1)) {
      const Slot slot = table_[at];
      if (slot.id == kEmpty) {
        if (level.nodeCount() >= UINT32_MAX)
          throw Error(ErrorKind::Usage, "a compact DAG level exceeds 2^32 nodes");
        table_[at] = {tag, uint32_t(level.nodeCount())};
        level.masks.push_back(uint8_t(key[0]));
        for (int i = 0, n = std::popcount(key[0]); i < n; ++i)
          level.children.push_back({uint32_t(key[1 + i] >> 8), uint8_t(key[1 + i] & 0xff)});
        level.firstChild.push_back(level.children.size());
        out_.stabilizer.push_back(stabilizer);
        return table_[at].id;
      }
      // The tag first: most slots probed hold another node.
      if (slot.tag == tag && level.masks[slot.id] == key[0] && keyAt(level, slot.id) == key)
        return slot.id;
    }
  }
  uint64_t bytes() const { return out_.bytes() + table_.size() * sizeof(Slot); }
  // Once the level is folded the table is not needed; the sort that follows has its memory.
  void release() { table_ = {}; }

 private:
  static constexpr uint32_t kEmpty = UINT32_MAX;
  struct Slot {
    uint32_t tag = 0;  // the low bits of the key's hash: where it goes, at any table size
    uint32_t id = kEmpty;
  };
  void grow() {
    std::vector<Slot> old = std::move(table_);
    table_.assign(std::max<size_t>(1024, 2 * old.size()), Slot{});
    for (const Slot& slot : old) {
      if (slot.id == kEmpty) continue;
      size_t at = slot.tag & (table_.size() - 1);
      while (table_[at].id != kEmpty) at = (at + 1) & (table_.size() - 1);
      table_[at] = slot;
    }
  }
  FoldedLevel& out_;
  std::vector<Slot> table_;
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
std::vector<uint64_t> reduceLeaves(const LevelSource& plain, SymmetryGroup group, int threads,
                                   ClassMap& map, uint64_t& peak) {
  LevelReader reader(plain);
  const size_t count = size_t(reader.size() / 8);
  std::vector<uint64_t> masks(count), least(count), stabilizer(count);
  for (size_t i = 0; i < count; ++i) std::memcpy(&masks[i], reader.next(8), 8);
  map.transform.resize(count);
  const size_t share = (count + size_t(threads) - 1) / size_t(threads);
  onThreads(threads, [&](int t) {
    for (size_t i = size_t(t) * share; i < std::min(count, size_t(t + 1) * share); ++i) {
      const LeafClass c = classOfLeaf(group, masks[i]);
      least[i] = c.representative;
      map.transform[i] = uint8_t(c.transform | (c.stabilizer != 1 ? kSymmetric : 0));
      stabilizer[i] = c.stabilizer;
    }
  });
  masks = {};
  std::vector<uint64_t> distinct = least;
  std::sort(distinct.begin(), distinct.end());
  distinct.erase(std::unique(distinct.begin(), distinct.end()), distinct.end());
  peak = std::max(peak, (3 * count + distinct.size()) * 8 + count);
  map.node.resize(count);
  map.stabilizer.resize(distinct.size());
  for (size_t i = 0; i < count; ++i) {
    map.node[i] =
        uint32_t(std::lower_bound(distinct.begin(), distinct.end(), least[i]) - distinct.begin());
    map.stabilizer[map.node[i]] = stabilizer[i];
  }
  return distinct;
}

// Plain nodes read and classified at a time, on the threads.
constexpr size_t kBatchNodes = 16384;
// How many keys ahead the fold prefetches their first slots: about a miss's
// latency of folding work.
constexpr size_t kFoldAhead = 16;
// The same for the map of the level below, in nodes (up to 8 children each).
constexpr size_t kMapAhead = 4;

// One plain node as read: its child mask and its children's classes.
struct PlainNode {
  uint8_t mask = 0;
  SymChild kids[8];
  uint64_t stabilizers[8];
};

// An interior level's classes over the reduced level below (`below`), and
// this level's map (replacing `below`).
FoldedLevel reduceInterior(const LevelSource& plain, SymmetryGroup group, bool childrenAreLeaves,
                           ClassMap& below, int threads, uint64_t& peak) {
  LevelReader reader(plain);
  FoldedLevel out;
  NodeFolder folder(out, plain.nodes, reader.size() / 4);
  ClassMap map;
  std::vector<uint32_t> id;  // each plain node's first appearance, then its canonical index
  id.reserve(size_t(plain.nodes));
  map.transform.reserve(size_t(plain.nodes));
  std::vector<PlainNode> batch;
  std::vector<NodeClass> classes;
  std::vector<uint64_t> hashes;  // of the classes' keys, computed on the threads
  for (uint64_t word = 0; !reader.done();) {
    batch.clear();
    while (!reader.done() && batch.size() < kBatchNodes) {
      PlainNode& node = batch.emplace_back();
      uint32_t header;
      std::memcpy(&header, reader.next(4), 4);
      node.mask = uint8_t(childMaskOf(header));
      const int n = std::popcount(node.mask);
      const uint8_t* refs = reader.next(size_t(n) * 4);
      for (int c = 0; c < n; ++c) {
        uint32_t ref;
        std::memcpy(&ref, refs + 4 * c, 4);
        const uint32_t ordinal = childrenAreLeaves ? ref : below.starts.ordinal(ref);
        if (ordinal >= below.node.size())
          throw Error(ErrorKind::Internal, "compact stage: a reference beyond the merged level");
        node.kids[c].node = ordinal;  // its class below, once the batch is read
      }
      map.starts.add(word);
      word += 1 + uint64_t(n);
    }
    // The map below is read at random: the children of a node kMapAhead
    // nodes on are asked for while this one's are looked up.
    for (size_t i = 0; i < batch.size(); ++i) {
      if (i + kMapAhead < batch.size()) {
        const PlainNode& ahead = batch[i + kMapAhead];
        for (int c = 0, n = std::popcount(ahead.mask); c < n; ++c) {
          __builtin_prefetch(&below.node[ahead.kids[c].node]);
          __builtin_prefetch(&below.transform[ahead.kids[c].node]);
        }
      }
      PlainNode& node = batch[i];
      for (int c = 0, n = std::popcount(node.mask); c < n; ++c) {
        const uint32_t ordinal = node.kids[c].node;
        const uint8_t transform = below.transform[ordinal];
        node.kids[c] = {below.node[ordinal], uint8_t(transform & ~kSymmetric)};
        // Most classes are their own image under no transform but the identity.
        node.stabilizers[c] = transform & kSymmetric ? below.stabilizer[node.kids[c].node] : 1;
      }
    }
    // The classes are independent of each other; the folding is in order.
    classes.resize(batch.size());
    hashes.resize(batch.size());
    const size_t share = (batch.size() + size_t(threads) - 1) / size_t(threads);
    onThreads(threads, [&](int t) {
      for (size_t i = size_t(t) * share; i < std::min(batch.size(), size_t(t + 1) * share); ++i) {
        classes[i] = classOfNode(group, batch[i].mask, batch[i].kids, batch[i].stabilizers);
        hashes[i] = hashOf(classes[i].representative);
      }
    });
    for (size_t i = 0; i < classes.size(); ++i) {
      if (i + kFoldAhead < classes.size()) folder.prefetch(hashes[i + kFoldAhead]);
      const NodeClass& cls = classes[i];
      id.push_back(folder.add(cls.representative, hashes[i], cls.stabilizer));
      map.transform.push_back(uint8_t(cls.transform | (cls.stabilizer != 1 ? kSymmetric : 0)));
    }
  }
  map.starts.finish();
  peak = std::max(peak, below.bytes() + folder.bytes() + id.size() * 5 + map.starts.bytes());

  folder.release();
  // Canonical order: by a 64-bit prefix of the key (mask, first child),
  // then by the whole key only where the prefixes are equal.
  const SymLevel& level = out.level;
  struct Prefixed {
    uint64_t prefix;
    uint32_t id;
  };
  std::vector<Prefixed> sorted(level.nodeCount());
  for (uint32_t i = 0; i < sorted.size(); ++i) {
    const SymChild first = level.children[level.firstChild[i]];
    sorted[i] = {uint64_t(level.masks[i]) << 56 |
                     std::min<uint64_t>(uint64_t(first.node) << 8 | first.transform,
                                        (uint64_t{1} << 56) - 1),
                 i};
  }
  auto childLess = [](const SymChild& x, const SymChild& y) {
    return x.node != y.node ? x.node < y.node : x.transform < y.transform;
  };
  std::sort(sorted.begin(), sorted.end(), [&](const Prefixed& a, const Prefixed& b) {
    if (a.prefix != b.prefix) return a.prefix < b.prefix;
    return std::lexicographical_compare(&level.children[level.firstChild[a.id]],
                                        &level.children[level.firstChild[a.id + 1]],
                                        &level.children[level.firstChild[b.id]],
                                        &level.children[level.firstChild[b.id + 1]], childLess);
  });
  peak = std::max(peak, below.bytes() + out.bytes() + sorted.size() * sizeof(Prefixed) +
                            id.size() * 5 + map.starts.bytes());
  out.byRank.resize(sorted.size());
  for (size_t k = 0; k < sorted.size(); ++k) out.byRank[k] = sorted[k].id;
  sorted = {};
  std::vector<uint32_t> rank(level.nodeCount());
  map.stabilizer.resize(level.nodeCount());
  for (uint32_t k = 0; k < out.byRank.size(); ++k) {
    rank[out.byRank[k]] = k;
    map.stabilizer[k] = out.stabilizer[out.byRank[k]];
  }
  out.stabilizer = {};
  for (uint32_t& i : id) i = rank[i];
  map.node = std::move(id);
  below = std::move(map);
  return out;
}

// A reduced level's bytes, prefix first: `referenceOf` by canonical index
// of the level below in, the same of this level out.
std::vector<uint64_t> writeInterior(const FoldedLevel& folded, const SymLevel& above,
                                    SymmetryGroup group, uint8_t rootTransform,
                                    const std::vector<uint64_t>& referenceOf,
                                    CompactLevelFile& file) {
  // The level above names this level's nodes by canonical index.
  std::vector<uint32_t> order = compactStoredOrder(folded.level.nodeCount(), above);
  for (uint32_t& i : order) i = folded.byRank[i];
  const std::vector<uint64_t> offsetOf =
      encodeCompactLevel(folded.level, group, rootTransform, order, referenceOf,
                         [&](std::span<const uint8_t> piece) { file.write(piece); });
  std::vector<uint64_t> byRank(offsetOf.size());
  for (size_t k = 0; k < byRank.size(); ++k) byRank[k] = offsetOf[folded.byRank[k]];
  return byRank;
}

}  // namespace

CompactedDag compactMergedLevels(int depth, const std::vector<LevelSource>& plain,
                                 const CompactStageOptions& options) {
  const int count = depth - 1;  // levels, the last the leaves
  if (int(plain.size()) != count)
    throw Error(ErrorKind::Internal, "compact stage: the merge gave the wrong number of levels");
  const Interrupter& interrupter =
      options.interrupter ? *options.interrupter : Interrupter::never();
  const int threads = std::max(1, options.threads);
  CompactedDag out;
  out.levels.resize(size_t(count));
  ClassMap map;
  uint64_t peak = 0;

  // The leaves; they are written once the level above says their order.
  std::vector<uint64_t> leaves = reduceLeaves(plain.back(), options.group, threads, map, peak);
  out.nodes += leaves.size();
  if (options.onLevel) options.onLevel(count - 1);
  std::vector<uint64_t> referenceOf;  // by canonical index of the level below: leaf or byte
  FoldedLevel pending;                // the reduced level below, not yet written
  for (int g = count - 2; g >= 0; --g) {
    interrupter.check("while reducing the merged levels");
    FoldedLevel folded =
        reduceInterior(plain[size_t(g)], options.group, g + 2 == count, map, threads, peak);
    out.nodes += folded.level.nodeCount();
    peak = std::max(peak, map.bytes() + folded.bytes() + pending.bytes() +
                              referenceOf.capacity() * 8 + leaves.capacity() * 8);
    if (peak > options.memoryLimit)
      throw Error(ErrorKind::Limit,
                  "reducing merged level " + std::to_string(g) + " (" +
                      std::to_string(plain[size_t(g)].nodes) + " nodes) to compact levels took " +
                      std::to_string(peak >> 20) + " MiB, more than the " +
                      std::to_string(options.memoryLimit >> 20) +
                      " MiB --memory leaves it (3/4); give more --memory, or build plain levels "
                      "and svodag convert");
    // The level below can be written now: this one says its order.
    const int below = g + 1;
    CompactLevelFile file(options.levelPath(below));
    if (below + 1 == count) {
      const std::vector<uint32_t> order = compactStoredOrder(leaves.size(), folded.level);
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
      referenceOf = writeInterior(pending, folded.level, options.group, 0, referenceOf, file);
      out.levels[size_t(below)] = file.commit(pending.level.nodeCount());
    }
    pending = std::move(folded);
    if (options.onLevel) options.onLevel(g);
  }
  if (pending.level.nodeCount() != 1 || map.transform.size() != 1)
    throw Error(ErrorKind::Internal, "compact stage: the merged root level is not one node");
  CompactLevelFile file(options.levelPath(0));
  const uint32_t root[1] = {0};
  encodeCompactLevel(pending.level, options.group, uint8_t(map.transform[0] & ~kSymmetric), root,
                     referenceOf, [&](std::span<const uint8_t> piece) { file.write(piece); });
  out.levels[0] = file.commit(1);
  out.peakBytes = peak;
  return out;
}

}  // namespace svodag
