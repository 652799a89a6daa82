#include "pipeline/compact_stage.h"

#include <fcntl.h>
#include <malloc.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <memory>
#include <numeric>
#include <optional>

#include "core/free_vector.h"
#include "core/node_starts.h"
#include "core/prefetch.h"
#include "core/error.h"
#include "formats/compact.h"
#include "core/parallel.h"
#include "formats/file_io.h"

namespace svodag {

namespace {

namespace fs = std::filesystem;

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
  uint64_t position() const { return pos_; }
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
  // The bytes from here on that are at hand in one piece (up to kBuffer, at
  // least a node's where the level has them), valid until the next call;
  // skip() takes what was used.
  std::span<const uint8_t> window() {
    if (fd_ < 0) return {source_.bytes.data() + pos_, size_t(size() - pos_)};
    // Read again once less than half a buffer is left (a batch's nodes take less).
    const uint64_t least = std::min<uint64_t>(kBuffer / 2, size() - pos_);
    if (pos_ < start_ || pos_ + least > start_ + buffer_.size()) {
      buffer_.resize(size_t(std::min<uint64_t>(kBuffer, size() - pos_)));
      readExactlyAt(fd_, source_.file, buffer_.data(), buffer_.size(), pos_);
      start_ = pos_;
    }
    return {buffer_.data() + (pos_ - start_), size_t(start_ + buffer_.size() - pos_)};
  }
  void skip(uint64_t count) { pos_ += count; }

 private:
  static constexpr size_t kBuffer = size_t{1} << 20;
  const LevelSource& source_;
  int fd_ = -1;
  uint64_t size_ = 0, pos_ = 0, start_ = 0;
  std::vector<uint8_t> buffer_;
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

// The fold's hash of a key: a multiply per word, then a finalizer that
// brings the high bits down to the low ones the table takes. Inline: the
// fold hashes every plain node, and XXH3 was a call that chose by length.
inline uint64_t hashOf(const SymNodeKey& key) {
  uint64_t h = key[0];
  for (int k = 1, n = childCount(uint8_t(key[0])); k <= n; ++k)
    h = (h ^ key[size_t(k)]) * 0x9e3779b97f4a7c15u;
  h ^= h >> 33;  // murmur3's fmix64
  h *= 0xff51afd7ed558ccdu;
  h ^= h >> 33;
  h *= 0xc4ceb9fe1a85ec53u;
  return h ^ h >> 33;
}

SymNodeKey keyAt(const SymLevel& level, uint32_t i) {
  SymNodeKey key{};
  key[0] = level.masks[i];
  for (uint64_t c = level.firstChild[i], k = 1; c < level.firstChild[i + 1]; ++c, ++k)
    key[k] = uint64_t(level.children[c].node) << 8 | level.children[c].transform;
  return key;
}

// The fold of a level's classes into its distinct ones, a batch at a time:
// the threads fold their parts of a batch at once into one open-addressed
// table (a slot is claimed by compare-and-swap), then one thread settles
// the batch in order, numbering its new classes as they first appear. So
// the numbering is that of one thread folding in order, whatever the
// thread count (the bytes do not depend on it: the canonical sort names the
// classes, but the fold's order is kept simple to reason about).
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
  // On one thread, before the threads fold a batch of `count` classes: room
  // in the table for every one of them (it never fills while they fold).
  void beginBatch(const NodeClass* batch, size_t count) {
    const uint64_t nodes = out_.level.nodeCount();
    if (nodes + count >= kEmpty)
      throw Error(ErrorKind::Usage, "a compact DAG level exceeds 2^32 nodes");
    while (4 * (nodes + count) > 3 * table_.size()) grow();
    batch_ = batch;
    base_ = uint32_t(nodes);
    slotOf_.resize(count);  // slots of an earlier batch or 0: prefetchSettle may ask for them
    newId_.assign(count, kEmpty);
  }
  // Asks for the slot a key of this hash probes first: the table is read at
  // random, so the fold waits on memory unless the slot is on its way.
  void prefetch(uint64_t hash) const {
    prefetchLine(table_.data() + (uint32_t(hash) & (table_.size() - 1)));
  }
  // Once that slot is in: asks for the node it names when the tag matches
  // (most keys are folded onto a node already there, compared in full).
  void prefetchMatch(uint64_t hash) const {
    const uint32_t id = matchOf(hash);
    prefetchLine(out_.level.masks.data() + id);
    prefetchLine(out_.level.firstChild.data() + id);
  }
  // Once that node's first child is in: asks for its children.
  void prefetchChildren(uint64_t hash) const {
    prefetchLine(out_.level.children.data() + out_.level.firstChild[matchOf(hash)]);
  }
  // Batch entry r's class (`hash`: hashOf of its key), on any of the
  // threads at once: its index among the classes folded before the batch,
  // or, when it is new, base + the batch entry whose slot it is (settle()
  // numbers it).
  uint32_t find(uint32_t r, uint64_t hash) {
    const SymNodeKey& key = batch_[r].representative;
    const uint32_t tag = uint32_t(hash);
    const uint64_t mine = packSlot(tag, base_ + r);
    const size_t mask = table_.size() - 1;
    for (size_t at = tag & mask;; at = (at + 1) & mask) {
      std::atomic_ref<uint64_t> slot(table_[at]);
      uint64_t seen = slot.load(std::memory_order_acquire);
      if (seen == kEmptySlot) {
        if (slot.compare_exchange_strong(seen, mine, std::memory_order_acq_rel)) {
          slotOf_[r] = at;
          return base_ + r;
        }
        // Another thread took it first: `seen` is its slot, compared below.
      }
      // The tag first: most slots probed hold another node.
      if (uint32_t(seen) == tag && holds(uint32_t(seen >> 32), key)) return uint32_t(seen >> 32);
    }
  }
  // On one thread, entries in batch order once the threads are done: the
  // class index of entry i, which find() gave `found`.
  uint32_t settle(uint32_t i, uint32_t found) {
    if (found < base_) return found;
    const uint32_t r = found - base_;
    if (newId_[r] == kEmpty) {  // entry i is the class's first appearance
      SymLevel& level = out_.level;
      const NodeClass& cls = batch_[i];
      const uint8_t mask = uint8_t(cls.representative[0]);
      newId_[r] = uint32_t(level.nodeCount());
      level.masks.push_back(mask);
      for (int k = 0, n = childCount(mask); k < n; ++k) {
        const uint64_t child = cls.representative[size_t(1 + k)];
        level.children.push_back({uint32_t(child >> 8), uint8_t(child & 0xff)});
      }
      level.firstChild.push_back(level.children.size());
      out_.stabilizer.push_back(cls.stabilizer);
      table_[slotOf_[r]] = packSlot(uint32_t(table_[slotOf_[r]]), newId_[r]);
    }
    return newId_[r];
  }
  // Asks for the slot settle() would renumber for what find() gave `found`.
  void prefetchSettle(uint32_t found) const {
    prefetchLine(table_.data() + slotOf_[found >= base_ ? found - base_ : 0]);
  }
  uint64_t bytes() const { return out_.bytes() + table_.size() * sizeof(uint64_t); }
  // Once the level is folded the table is not needed; the sort that follows has its memory.
  void release() { freeVector(table_); }

 private:
  static constexpr uint32_t kEmpty = UINT32_MAX;
  // A slot: the low 32 bits of the key's hash (its tag: where it goes, at
  // any table size), then the node's index.
  static constexpr uint64_t packSlot(uint32_t tag, uint32_t id) { return uint64_t(id) << 32 | tag; }
  static constexpr uint64_t kEmptySlot = uint64_t{kEmpty} << 32;  // tag 0, no node
  static constexpr size_t kMatchProbes = 8;
  // The node that the probe of this hash would compare with first (the first
  // slot whose tag matches, up to an empty one, in a few slots); else 0.
  uint32_t matchOf(uint64_t hash) const {
    const size_t mask = table_.size() - 1;
    for (size_t at = uint32_t(hash) & mask, k = 0; k < kMatchProbes; ++k, at = (at + 1) & mask) {
      const uint64_t slot =
          std::atomic_ref<const uint64_t>(table_[at]).load(std::memory_order_relaxed);
      if (slot == kEmptySlot) break;
      if (uint32_t(slot) == uint32_t(hash))
        return uint32_t(slot >> 32) < base_ ? uint32_t(slot >> 32) : 0;
    }
    return 0;
  }
  // Whether node `id` (folded before the batch, or a batch entry's) is `key`,
  // compared where it lies (no key built).
  bool holds(uint32_t id, const SymNodeKey& key) const {
    const int n = childCount(uint8_t(key[0]));
    if (id >= base_) {
      const SymNodeKey& other = batch_[id - base_].representative;
      return std::equal(key.begin(), key.begin() + 1 + n, other.begin());
    }
    const SymLevel& level = out_.level;
    if (level.masks[id] != key[0]) return false;
    const SymChild* kids = level.children.data() + level.firstChild[id];
    for (int k = 0; k < n; ++k)
      if ((uint64_t(kids[k].node) << 8 | kids[k].transform) != key[size_t(1 + k)]) return false;
    return true;
  }
  void grow() {
    std::vector<uint64_t> old = std::move(table_);
    table_.assign(std::max<size_t>(1024, 2 * old.size()), kEmptySlot);
    for (const uint64_t slot : old) {
      if (slot == kEmptySlot) continue;
      size_t at = uint32_t(slot) & (table_.size() - 1);
      while (table_[at] != kEmptySlot) at = (at + 1) & (table_.size() - 1);
      table_[at] = slot;
    }
  }
  FoldedLevel& out_;
  std::vector<uint64_t> table_;
  // The batch being folded: its classes, the index its first new class
  // takes, the slot each new entry took and the index settle() gave it.
  const NodeClass* batch_ = nullptr;
  uint32_t base_ = 0;
  std::vector<size_t> slotOf_;
  std::vector<uint32_t> newId_;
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
  onParts(threads, count, [&](size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) {
      const LeafClass c = classOfLeaf(group, masks[i]);
      least[i] = c.representative;
      map.transform[i] = uint8_t(c.transform | (c.stabilizer != 1 ? kSymmetric : 0));
      stabilizer[i] = c.stabilizer;
    }
  });
  freeVector(masks);
  std::vector<uint64_t> distinct = least;
  parallelSort(distinct.begin(), distinct.end(), std::less<uint64_t>(), threads);
  distinct.erase(std::unique(distinct.begin(), distinct.end()), distinct.end());
  peak = std::max(peak, (3 * count + distinct.size()) * 8 + count);
  map.node.resize(count);
  map.stabilizer.resize(distinct.size());
  onParts(threads, count, [&](size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i)
      map.node[i] =
          uint32_t(std::lower_bound(distinct.begin(), distinct.end(), least[i]) - distinct.begin());
  });
  for (size_t i = 0; i < count; ++i) map.stabilizer[map.node[i]] = stabilizer[i];
  return distinct;
}

// Plain nodes read and classified at a time, on the threads, a chunk each.
constexpr size_t kBatchNodes = 16384;
constexpr size_t kChunkNodes = 2048;
// How many keys apart the fold's three prefetch steps are: about a miss's
// latency of folding work.
constexpr size_t kFoldAhead = 16;
// The same for the map of the level below, in nodes (up to 8 children each),
// and for the node starts of the level below.
constexpr size_t kMapAhead = 16;
constexpr size_t kStartsAhead = 16;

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
  // Allocated once: a node is written before it is read, so it need not be zeroed.
  std::vector<PlainNode> batch(kBatchNodes);
  std::vector<NodeClass> classes;
  std::vector<uint64_t> hashes;  // of the classes' keys, computed on the threads
  std::vector<uint32_t> found;   // NodeFolder::find's, on the threads
  std::vector<CosetLeast> cosets(static_cast<size_t>(threads));  // one per thread
  std::vector<uint32_t> at(kBatchNodes);  // where each node of the batch starts in `bytes`
  for (uint64_t word = 0; !reader.done();) {
    // The batch: whole nodes of the bytes at hand, their headers read here,
    // their references by the threads.
    const std::span<const uint8_t> bytes = reader.window();
    size_t count = 0, used = 0;
    while (count < kBatchNodes && used + 4 <= bytes.size()) {
      uint32_t header;
      std::memcpy(&header, bytes.data() + used, 4);
      const uint8_t mask = uint8_t(childMaskOf(header));
      const size_t size = 4 + 4 * size_t(childCount(mask));
      if (used + size > bytes.size()) break;
      batch[count].mask = mask;
      at[count++] = uint32_t(used);
      map.starts.add(word);
      word += size / 4;
      used += size;
    }
    if (count == 0)
      throw Error(ErrorKind::Internal, "compact stage: a merged level ends inside a node");
    reader.skip(used);
    // On the threads, a chunk of the batch at a time: the references to
    // ordinals, the classes below, the node's class and its fold.
    classes.resize(count);
    hashes.resize(count);
    found.resize(count);
    folder.beginBatch(classes.data(), count);
    onChunks(threads, count, kChunkNodes, [&](size_t begin, size_t end, int t) {
      for (size_t i = begin; i < end; ++i) {
        const uint8_t* refs = bytes.data() + at[i] + 4;
        for (int c = 0, n = childCount(batch[i].mask); c < n; ++c)
          std::memcpy(&batch[i].kids[c].node, refs + 4 * c, 4);
      }
      // The blocks of the starts below are read at random, so a node
      // kStartsAhead on asks for its blocks first.
      for (size_t i = begin; i < end; ++i) {
        if (!childrenAreLeaves) {
          const PlainNode& ahead = batch[std::min(i + kStartsAhead, end - 1)];
          for (int c = 0, n = childCount(ahead.mask); c < n; ++c)
            below.starts.prefetch(ahead.kids[c].node);
        }
        PlainNode& node = batch[i];
        for (int c = 0, n = childCount(node.mask); c < n; ++c) {
          const uint32_t ref = node.kids[c].node;
          const uint32_t ordinal = childrenAreLeaves ? ref : below.starts.ordinal(ref);
          if (ordinal >= below.node.size())
            throw Error(ErrorKind::Internal, "compact stage: a reference beyond the merged level");
          node.kids[c].node = ordinal;  // its class below, once the part is read
        }
      }
      // The map below is read at random: the children of a node kMapAhead
      // nodes on are asked for while this one's are looked up.
      for (size_t i = begin; i < end; ++i) {
        if (i + kMapAhead < end) {
          const PlainNode& ahead = batch[i + kMapAhead];
          for (int c = 0, n = childCount(ahead.mask); c < n; ++c) {
            prefetchLine(&below.node[ahead.kids[c].node]);
            prefetchLine(&below.transform[ahead.kids[c].node]);
          }
        }
        PlainNode& node = batch[i];
        for (int c = 0, n = childCount(node.mask); c < n; ++c) {
          const uint32_t ordinal = node.kids[c].node;
          const uint8_t transform = below.transform[ordinal];
          node.kids[c] = {below.node[ordinal], uint8_t(transform & ~kSymmetric)};
          // Most classes are their own image under no transform but the identity.
          node.stabilizers[c] = transform & kSymmetric ? below.stabilizer[node.kids[c].node] : 1;
        }
      }
      for (size_t i = begin; i < end; ++i) {
        classes[i] = classOfNode(group, batch[i].mask, batch[i].kids, batch[i].stabilizers,
                                 &cosets[size_t(t)]);
        hashes[i] = hashOf(classes[i].representative);
      }
      for (size_t i = begin; i < end; ++i) {
        // Three steps, each read kFoldAhead keys after the one before asked for it.
        folder.prefetch(hashes[std::min(i + 3 * kFoldAhead, end - 1)]);
        folder.prefetchMatch(hashes[std::min(i + 2 * kFoldAhead, end - 1)]);
        folder.prefetchChildren(hashes[std::min(i + kFoldAhead, end - 1)]);
        found[i] = folder.find(uint32_t(i), hashes[i]);
      }
    });
    // In order: the new classes numbered as they first appear.
    for (size_t i = 0; i < count; ++i) {
      folder.prefetchSettle(found[std::min(i + kFoldAhead, count - 1)]);
      const NodeClass& cls = classes[i];
      id.push_back(folder.settle(uint32_t(i), found[i]));
      map.transform.push_back(uint8_t(cls.transform | (cls.stabilizer != 1 ? kSymmetric : 0)));
    }
  }
  map.starts.finish();
  peak = std::max(peak, below.bytes() + folder.bytes() + id.size() * 5 + map.starts.bytes());

  folder.release();
  // Canonical order: by a 96-bit prefix of the key (the mask, then as many
  // children as 88 bits hold, each in the bits the level below's indices
  // need: 3 children or more, where most nodes have 1 to 4; a tie is a walk
  // of two child lists at random), then by the whole key only where the
  // prefixes are equal. 16 bytes a node, as the 64-bit prefix took.
  const SymLevel& level = out.level;
  struct Prefixed {
    uint64_t prefix;  // the first 64 bits
    uint32_t more;    // the next 32
    uint32_t id;
  };
  constexpr int kPrefixBits = 96;
  const int childBits = int(std::bit_width(uint64_t(below.stabilizer.size()))) + 8;
  std::vector<Prefixed> sorted(level.nodeCount());
  onParts(threads, sorted.size(), [&](size_t begin, size_t end) {
    for (uint32_t i = uint32_t(begin); i < end; ++i) {
      unsigned __int128 prefix = level.masks[i];
      int room = kPrefixBits - 8;
      for (uint64_t c = level.firstChild[i]; room > 0 && c < level.firstChild[i + 1]; ++c) {
        const uint64_t child = uint64_t(level.children[c].node) << 8 | level.children[c].transform;
        const int take = std::min(room, childBits);
        prefix = prefix << take | child >> (childBits - take);  // a cut child: its high bits
        room -= take;
      }
      prefix <<= room;  // no more children: zeros (equal masks, equal child counts)
      sorted[i] = {uint64_t(prefix >> 32), uint32_t(prefix), i};
    }
  });
  auto childLess = [](const SymChild& x, const SymChild& y) {
    return x.node != y.node ? x.node < y.node : x.transform < y.transform;
  };
  // The keys are distinct, so the order is one whatever the thread count.
  parallelSort(
      sorted.begin(), sorted.end(),
      [&](const Prefixed& a, const Prefixed& b) {
        if (a.prefix != b.prefix) return a.prefix < b.prefix;
        if (a.more != b.more) return a.more < b.more;
        return std::lexicographical_compare(&level.children[level.firstChild[a.id]],
                                            &level.children[level.firstChild[a.id + 1]],
                                            &level.children[level.firstChild[b.id]],
                                            &level.children[level.firstChild[b.id + 1]], childLess);
      },
      threads);
  peak = std::max(peak, below.bytes() + out.bytes() + sorted.size() * sizeof(Prefixed) +
                            id.size() * 5 + map.starts.bytes());
  out.byRank.resize(sorted.size());
  for (size_t k = 0; k < sorted.size(); ++k) out.byRank[k] = sorted[k].id;
  freeVector(sorted);  // before the ranks and stabilizers, as large (levelBound)
  std::vector<uint32_t> rank(level.nodeCount());
  map.stabilizer.resize(level.nodeCount());
  onParts(threads, out.byRank.size(), [&](size_t begin, size_t end) {
    for (size_t k = begin; k < end; ++k) {
      rank[out.byRank[k]] = uint32_t(k);
      map.stabilizer[k] = out.stabilizer[out.byRank[k]];
    }
  });
  freeVector(out.stabilizer);
  onParts(threads, id.size(), [&](size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) id[i] = rank[id[i]];
  });
  map.node = std::move(id);
  below = std::move(map);
  return out;
}

// A reduced level's bytes, prefix first: `referenceOf` (places,
// compact::place) by canonical index of the level below in, the same of
// this level out.
std::vector<uint64_t> writeInterior(const FoldedLevel& folded, const FoldedLevel& above,
                                    SymmetryGroup group, uint8_t rootTransform,
                                    const std::vector<uint64_t>& referenceOf,
                                    CompactLevelFile& file, int threads) {
  // The level above names this level's nodes by canonical index.
  std::vector<uint32_t> order =
      compactStoredOrder(folded.level.nodeCount(), above.level, compact::kLayout, above.byRank);
  onParts(threads, order.size(), [&](size_t begin, size_t end) {
    for (size_t k = begin; k < end; ++k) order[k] = folded.byRank[order[k]];
  });
  const std::vector<uint64_t> offsetOf = encodeCompactLevel(
      folded.level, group, rootTransform, order, referenceOf,
      [&](std::span<const uint8_t> piece) { file.write(piece); }, compact::kLayout, threads);
  std::vector<uint64_t> byRank(offsetOf.size());
  onParts(threads, byRank.size(), [&](size_t begin, size_t end) {
    for (size_t k = begin; k < end; ++k) byRank[k] = offsetOf[folded.byRank[k]];
  });
  return byRank;
}

// ---- The spilling path: the same reduction and bytes, every level-sized
// structure held as sorted runs in unlinked files of the work directory
// (docs/compact.md, "Spilling past the share"). Each step is a stream of fixed-size
// records into an external sort, merged into the next step in order.

// The memory the spilling path's buffers share: what each sort may hold
// before it writes a run, and what each merge's run buffers take.
struct SpillSpace {
  std::function<std::string(const std::string&)> path;
  uint64_t sortBytes = 0, readBytes = 0;
  uint64_t now = 0, peak = 0;  // the buffers' bytes held, now and at most
  int files = 0;
  void hold(uint64_t bytes) {
    now += bytes;
    peak = std::max(peak, now);
  }
  void drop(uint64_t bytes) { now -= bytes; }
};

// A file of the work directory unlinked once opened: a kill leaves nothing
// behind, and the space comes back when it is closed.
class SpillFile {
 public:
  explicit SpillFile(SpillSpace& space)
      : path_(space.path("compact-spill-" + std::to_string(space.files++))) {
    fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    if (fd_ < 0) throwIoError(path_, "cannot create", errno);
    ::unlink(path_.c_str());
  }
  SpillFile(const SpillFile&) = delete;
  SpillFile& operator=(const SpillFile&) = delete;
  ~SpillFile() { ::close(fd_); }
  void append(const void* data, size_t bytes) {
    writeExactlyAt(fd_, path_, data, bytes, size_);
    size_ += bytes;
  }
  void read(void* data, size_t bytes, uint64_t at) const {
    readExactlyAt(fd_, path_, data, bytes, at);
  }
  uint64_t size() const { return size_; }

 private:
  std::string path_;
  int fd_ = -1;
  uint64_t size_ = 0;
};

// Records of [begin, end) of a spill file, front to back through a buffer.
template <class T>
class RunReader {
 public:
  RunReader(const SpillFile& file, uint64_t begin, uint64_t end, size_t bufferRecords)
      : file_(&file), at_(begin), end_(end), buffer_(std::max<size_t>(1, bufferRecords)) {
    fill();
  }
  bool empty() const { return pos_ == count_; }
  const T& front() const { return buffer_[pos_]; }
  void pop() {
    if (++pos_ == count_) fill();
  }

 private:
  void fill() {
    count_ = size_t(std::min<uint64_t>(buffer_.size(), (end_ - at_) / sizeof(T)));
    pos_ = 0;
    if (count_ == 0) return;
    file_->read(buffer_.data(), count_ * sizeof(T), at_);
    at_ += count_ * sizeof(T);
  }
  const SpillFile* file_;
  uint64_t at_, end_;
  std::vector<T> buffer_;
  size_t pos_ = 0, count_ = 0;
};

// Records appended to a spill file through a buffer, then read back (as
// often as asked) front to back.
template <class T>
class RecordFile {
 public:
  explicit RecordFile(SpillSpace& space) : space_(space), file_(space) {}
  void push(const T& record) {
    if (buffer_.empty()) buffer_.reserve(kRecords);
    buffer_.push_back(record);
    last_ = record;
    if (buffer_.size() == kRecords) flush();
  }
  const T& last() const { return last_; }  // the record pushed last
  void finish() {
    flush();
    freeVector(buffer_);
  }
  uint64_t count() const { return (file_.size() / sizeof(T)) + buffer_.size(); }
  RunReader<T> reader() const {
    return RunReader<T>(file_, 0, file_.size(), size_t(space_.readBytes / 4 / sizeof(T)));
  }

 private:
  static constexpr size_t kRecords = (size_t{256} << 10) / sizeof(T);
  void flush() {
    if (!buffer_.empty()) file_.append(buffer_.data(), buffer_.size() * sizeof(T));
    buffer_.clear();
  }
  SpillSpace& space_;
  SpillFile file_;
  std::vector<T> buffer_;
  T last_{};
};

// An external sort: records pushed, written in sorted runs of the space's
// sortBytes, then merged (a run per buffer of readBytes / fan-in; more
// runs than that are merged in rounds first) and read once, in order.
template <class T, class Less>
class SpillSorter {
 public:
  explicit SpillSorter(SpillSpace& space)
      : space_(space),
        file_(std::make_unique<SpillFile>(space)),
        bufferRecords_(std::max<size_t>(1, size_t(space.sortBytes / sizeof(T)))) {}
  SpillSorter(const SpillSorter&) = delete;
  SpillSorter& operator=(const SpillSorter&) = delete;
  ~SpillSorter() {
    release();
    closeReaders();
  }
  void push(const T& record) {
    if (buffer_.capacity() == 0) {
      buffer_.reserve(bufferRecords_);
      space_.hold(bufferRecords_ * sizeof(T));
    }
    buffer_.push_back(record);
    if (buffer_.size() == bufferRecords_) writeRun();
  }
  // Records already in order, none pushed otherwise (a level the in-memory
  // path reduced, handed over): one run, through a small buffer, unsorted.
  void pushInOrder(const T& record) {
    if (ordered_.capacity() == 0) {
      ordered_.reserve(kOrderedRecords);
      space_.hold(kOrderedRecords * sizeof(T));
    }
    ordered_.push_back(record);
    if (ordered_.size() == kOrderedRecords) flushOrdered();
  }
  // After the last push: the last run written and the buffer let go.
  void finish() {
    writeRun();
    flushOrdered();
    release();
  }
  // The next record in order; false after the last. Push no more once called.
  bool next(T& out) {
    if (!merging_) startMerge();
    if (mergeOne(out)) return true;
    closeReaders();
    return false;
  }

 private:
  struct Run {
    uint64_t begin, end;
  };
  auto greater() {
    return [this](size_t a, size_t b) { return Less{}(readers_[b].front(), readers_[a].front()); };
  }
  void writeRun() {
    if (buffer_.empty()) return;
    std::sort(buffer_.begin(), buffer_.end(), Less{});
    const uint64_t begin = file_->size();
    file_->append(buffer_.data(), buffer_.size() * sizeof(T));
    runs_.push_back({begin, file_->size()});
    buffer_.clear();
  }
  void flushOrdered() {
    if (ordered_.empty()) return;
    if (runs_.empty()) runs_.push_back({file_->size(), file_->size()});
    file_->append(ordered_.data(), ordered_.size() * sizeof(T));
    runs_.back().end = file_->size();
    ordered_.clear();
  }
  void release() {
    if (buffer_.capacity() != 0) space_.drop(bufferRecords_ * sizeof(T));
    if (ordered_.capacity() != 0) space_.drop(kOrderedRecords * sizeof(T));
    freeVector(buffer_);
    freeVector(ordered_);
  }
  size_t fanIn() const { return size_t(std::max<uint64_t>(2, space_.readBytes / kMinRunBuffer)); }
  void openReaders(size_t from, size_t to) {
    if (from == to) return;  // nothing was pushed
    const size_t each = size_t(space_.readBytes / sizeof(T) / (to - from));
    space_.hold(space_.readBytes);
    held_ = true;
    for (size_t r = from; r < to; ++r) {
      readers_.emplace_back(*file_, runs_[r].begin, runs_[r].end, each);
      if (!readers_.back().empty()) heap_.push_back(readers_.size() - 1);
    }
    std::make_heap(heap_.begin(), heap_.end(), greater());
  }
  void closeReaders() {
    readers_.clear();
    heap_.clear();
    if (held_) space_.drop(space_.readBytes);
    held_ = false;
  }
  void startMerge() {
    merging_ = true;
    finish();
    // Rounds of fanIn() runs into one, into a second file, until one merge takes them all.
    while (runs_.size() > fanIn()) {
      auto merged = std::make_unique<SpillFile>(space_);
      std::vector<Run> next;
      for (size_t from = 0; from < runs_.size(); from += fanIn()) {
        openReaders(from, std::min(runs_.size(), from + fanIn()));
        std::vector<T> out;
        out.reserve(kMinRunBuffer / sizeof(T) + 1);
        const uint64_t begin = merged->size();
        for (T record; mergeOne(record);) {
          out.push_back(record);
          if (out.size() * sizeof(T) >= kMinRunBuffer) {
            merged->append(out.data(), out.size() * sizeof(T));
            out.clear();
          }
        }
        merged->append(out.data(), out.size() * sizeof(T));
        next.push_back({begin, merged->size()});
        closeReaders();
      }
      file_ = std::move(merged);
      runs_ = std::move(next);
    }
    openReaders(0, runs_.size());
  }
  bool mergeOne(T& out) {
    if (heap_.empty()) return false;
    std::pop_heap(heap_.begin(), heap_.end(), greater());
    RunReader<T>& reader = readers_[heap_.back()];
    out = reader.front();
    reader.pop();
    if (reader.empty())
      heap_.pop_back();
    else
      std::push_heap(heap_.begin(), heap_.end(), greater());
    return true;
  }
  static constexpr uint64_t kMinRunBuffer = uint64_t{16} << 10;
  static constexpr size_t kOrderedRecords = (size_t{256} << 10) / sizeof(T);
  SpillSpace& space_;
  std::unique_ptr<SpillFile> file_;
  size_t bufferRecords_;
  std::vector<T> buffer_;
  std::vector<T> ordered_;  // pushInOrder's
  std::vector<Run> runs_;
  std::vector<RunReader<T>> readers_;
  std::vector<size_t> heap_;  // readers not yet drained, least front first
  bool merging_ = false, held_ = false;
};

// A plain node's class, as the level above reads it: `at` is its word
// offset (interior levels) or its index (the leaves), the map's order.
struct MapRecord {
  uint64_t at, stabilizer;
  uint32_t k;         // canonical index of its class
  uint8_t transform;  // below 48, | kSymmetric
};
struct ByAt {
  bool operator()(const MapRecord& a, const MapRecord& b) const { return a.at < b.at; }
};
using SpilledMap = SpillSorter<MapRecord, ByAt>;

// A value by canonical index: a stored rank, or what a reference holds.
struct IndexedValue {
  uint64_t value;
  uint32_t k;
};
struct ByIndex {
  bool operator()(const IndexedValue& a, const IndexedValue& b) const { return a.k < b.k; }
};
using SpilledValues = SpillSorter<IndexedValue, ByIndex>;

using ClassFile = RecordFile<SymNodeKey>;  // a reduced level's nodes, canonical order

struct LeafRecord {
  uint64_t least, stabilizer;
  uint32_t index;
  uint8_t transform;
};
struct ByLeast {
  bool operator()(const LeafRecord& a, const LeafRecord& b) const {
    return a.least != b.least ? a.least < b.least : a.index < b.index;
  }
};

uint8_t mapTransform(uint8_t transform, uint64_t stabilizer) {
  return uint8_t(transform | (stabilizer != 1 ? kSymmetric : 0));
}

// The leaf level's classes (the distinct least masks ascending, into
// `classes`) and its map, as reduceLeaves.
std::unique_ptr<SpilledMap> spillLeaves(const LevelSource& plain, SymmetryGroup group, int threads,
                                        SpillSpace& space, RecordFile<uint64_t>& classes) {
  LevelReader reader(plain);
  SpillSorter<LeafRecord, ByLeast> sorted(space);
  std::vector<uint64_t> masks;
  std::vector<LeafRecord> batch;
  for (uint32_t index = 0; reader.size() - reader.position() >= 8;) {
    masks.clear();
    while (reader.size() - reader.position() >= 8 && masks.size() < kBatchNodes)
      std::memcpy(&masks.emplace_back(), reader.next(8), 8);
    batch.resize(masks.size());
    const size_t share = (masks.size() + size_t(threads) - 1) / size_t(threads);
    onThreads(threads, [&](int t) {
      for (size_t i = size_t(t) * share; i < std::min(masks.size(), size_t(t + 1) * share); ++i) {
        const LeafClass c = classOfLeaf(group, masks[i]);
        batch[i] = {c.representative, c.stabilizer, uint32_t(index + i),
                    mapTransform(c.transform, c.stabilizer)};
      }
    });
    for (const LeafRecord& leaf : batch) sorted.push(leaf);
    index += uint32_t(masks.size());
  }
  auto map = std::make_unique<SpilledMap>(space);
  uint32_t k = 0;
  bool first = true;
  for (LeafRecord leaf; sorted.next(leaf);) {
    if (!first && leaf.least != classes.last()) ++k;
    if (first || leaf.least != classes.last()) classes.push(leaf.least);
    first = false;
    map->push({leaf.index, leaf.stabilizer, k, leaf.transform});
  }
  classes.finish();
  map->finish();
  return map;
}

struct ChildReference {
  uint64_t reference;  // the plain child's word offset, or leaf index
  uint32_t node;
  uint8_t slot;
};
struct ByReference {
  bool operator()(const ChildReference& a, const ChildReference& b) const {
    if (a.reference != b.reference) return a.reference < b.reference;
    return a.node != b.node ? a.node < b.node : a.slot < b.slot;
  }
};
struct ResolvedChild {
  uint64_t stabilizer;
  uint32_t node, k;
  uint8_t slot, transform;
};
template <class T>
struct ByNodeSlot {
  bool operator()(const T& a, const T& b) const {
    return a.node != b.node ? a.node < b.node : a.slot < b.slot;
  }
};
struct FoldRecord {
  SymNodeKey key;
  uint64_t stabilizer, at;
  uint8_t transform;
};
// The canonical order (reduceInterior's sort: the mask, then the children),
// then the plain order.
struct ByKey {
  bool operator()(const FoldRecord& a, const FoldRecord& b) const {
    return a.key != b.key ? a.key < b.key : a.at < b.at;
  }
};

// An interior level's classes over the level below (its map `below`), in
// canonical order into `classes`, and this level's map, as reduceInterior.
std::unique_ptr<SpilledMap> spillInterior(const LevelSource& plain, SymmetryGroup group,
                                          std::unique_ptr<SpilledMap> below, int threads,
                                          SpillSpace& space, ClassFile& classes) {
  // The children's classes: the references sorted, read against the map below in its order.
  SpillSorter<ResolvedChild, ByNodeSlot<ResolvedChild>> resolved(space);
  {
    SpillSorter<ChildReference, ByReference> references(space);
    LevelReader reader(plain);
    for (uint32_t node = 0; !reader.done(); ++node) {
      uint32_t header;
      std::memcpy(&header, reader.next(4), 4);
      const int n = childCount(uint8_t(childMaskOf(header)));
      const uint8_t* refs = reader.next(size_t(n) * 4);
      for (int c = 0; c < n; ++c) {
        uint32_t ref;
        std::memcpy(&ref, refs + 4 * c, 4);
        references.push({ref, node, uint8_t(c)});
      }
    }
    MapRecord m{};
    bool have = below->next(m);
    for (ChildReference r; references.next(r);) {
      while (have && m.at < r.reference) have = below->next(m);
      if (!have || m.at != r.reference)
        throw Error(ErrorKind::Internal,
                    "compact stage: a reference to no node of the merged level");
      resolved.push({m.stabilizer, r.node, m.k, r.slot, m.transform});
    }
    resolved.finish();
    below.reset();
  }
  // Each node's class, a batch on the threads, folded by a sort on the key.
  SpillSorter<FoldRecord, ByKey> folding(space);
  {
    LevelReader reader(plain);
    std::vector<PlainNode> batch;
    std::vector<uint64_t> at;
    std::vector<NodeClass> classOf;
    std::vector<CosetLeast> cosets(static_cast<size_t>(threads));  // one per thread
    uint64_t word = 0;
    uint32_t node = 0;
    ResolvedChild child{};
    while (!reader.done()) {
      batch.clear();
      at.clear();
      while (!reader.done() && batch.size() < kBatchNodes) {
        PlainNode& p = batch.emplace_back();
        uint32_t header;
        std::memcpy(&header, reader.next(4), 4);
        p.mask = uint8_t(childMaskOf(header));
        const int n = childCount(p.mask);
        reader.next(size_t(n) * 4);
        for (int c = 0; c < n; ++c) {
          if (!resolved.next(child) || child.node != node || child.slot != c)
            throw Error(ErrorKind::Internal, "compact stage: a spilled child out of order");
          p.kids[c] = {child.k, uint8_t(child.transform & ~kSymmetric)};
          p.stabilizers[c] = child.transform & kSymmetric ? child.stabilizer : 1;
        }
        at.push_back(word);
        word += 1 + uint64_t(n);
        ++node;
      }
      classOf.resize(batch.size());
      const size_t share = (batch.size() + size_t(threads) - 1) / size_t(threads);
      onThreads(threads, [&](int t) {
        for (size_t i = size_t(t) * share; i < std::min(batch.size(), size_t(t + 1) * share); ++i)
          classOf[i] = classOfNode(group, batch[i].mask, batch[i].kids, batch[i].stabilizers,
                                   &cosets[size_t(t)]);
      });
      for (size_t i = 0; i < batch.size(); ++i)
        folding.push({classOf[i].representative, classOf[i].stabilizer, at[i],
                      mapTransform(classOf[i].transform, classOf[i].stabilizer)});
    }
  }
  // A class's index is its rank in key order; its stabilizer its first node's.
  auto map = std::make_unique<SpilledMap>(space);
  uint32_t k = 0;
  uint64_t stabilizer = 0;
  bool first = true;
  for (FoldRecord f; folding.next(f);) {
    if (first || f.key != classes.last()) {
      if (!first) ++k;
      classes.push(f.key);
      stabilizer = f.stabilizer;
      first = false;
    }
    map->push({f.at, stabilizer, k, f.transform});
  }
  classes.finish();
  map->finish();
  return map;
}

struct CountRecord {
  uint64_t count;
  uint64_t parent;  // its first reference: the parent's canonical index << 3 | slot
  uint32_t k;
};
// compactStoredOrder's: most references first, ties by canonical index;
// outside layout 0 the nodes referenced once by their parent's order.
struct MostReferenced {
  bool operator()(const CountRecord& a, const CountRecord& b) const {
    if (a.count != b.count) return a.count > b.count;
    if (compact::onceInParentOrder(compact::kLayout) && a.count == 1) return a.parent < b.parent;
    return a.k < b.k;
  }
};
struct ChildOfParent {
  uint32_t child;
  uint64_t parent;  // canonical index << 3 | slot
};
struct ByChildThenParent {
  bool operator()(const ChildOfParent& a, const ChildOfParent& b) const {
    return a.child != b.child ? a.child < b.child : a.parent < b.parent;
  }
};

// The stored rank of each of the `nodes` nodes of the level below `above`, by canonical index.
std::unique_ptr<SpilledValues> storedRanks(uint64_t nodes, const ClassFile& above,
                                           SpillSpace& space) {
  SpillSorter<ChildOfParent, ByChildThenParent> children(space);
  uint64_t parent = 0;
  for (RunReader<SymNodeKey> r = above.reader(); !r.empty(); r.pop(), ++parent)
    for (int c = 0, n = childCount(uint8_t(r.front()[0])); c < n; ++c)
      children.push({uint32_t(r.front()[1 + c] >> 8), parent << 3 | uint64_t(c)});
  SpillSorter<CountRecord, MostReferenced> counts(space);
  uint32_t k = 0;
  uint64_t count = 0, first = 0;
  for (ChildOfParent child; children.next(child);) {
    if (child.child >= nodes)
      throw Error(ErrorKind::Internal, "compact stage: a child beyond the level below");
    for (; k < child.child; ++k, count = 0) counts.push({count, first, k});
    if (count++ == 0) first = child.parent;
  }
  for (; k < nodes; ++k, count = 0) counts.push({count, first, k});
  counts.finish();
  auto ranks = std::make_unique<SpilledValues>(space);
  uint64_t rank = 0;
  for (CountRecord c; counts.next(c);) ranks->push({rank++, c.k});
  ranks->finish();
  return ranks;
}

struct RankedLeaf {
  uint64_t rank, mask;
};
struct ByLeafRank {
  bool operator()(const RankedLeaf& a, const RankedLeaf& b) const { return a.rank < b.rank; }
};

// The leaf level in stored order into `file`; returns what a reference to
// each leaf holds (its stored index), by canonical index.
std::unique_ptr<SpilledValues> writeSpilledLeaves(const RecordFile<uint64_t>& leaves,
                                                  SpilledValues& ranks, SpillSpace& space,
                                                  CompactLevelFile& file) {
  SpillSorter<RankedLeaf, ByLeafRank> stored(space);
  auto referenceOf = std::make_unique<SpilledValues>(space);
  RunReader<uint64_t> mask = leaves.reader();
  for (IndexedValue r; ranks.next(r); mask.pop()) {
    if (mask.empty()) throw Error(ErrorKind::Internal, "compact stage: a spilled leaf lost");
    stored.push({r.value, mask.front()});
    referenceOf->push({compact::place(r.value, 1), r.k});
  }
  referenceOf->finish();
  std::vector<uint64_t> out;
  for (RankedLeaf leaf; stored.next(leaf);) {
    out.push_back(leaf.mask);
    if (out.size() == (size_t{1} << 17)) {
      file.write({reinterpret_cast<const uint8_t*>(out.data()), out.size() * 8});
      out.clear();
    }
  }
  file.write({reinterpret_cast<const uint8_t*>(out.data()), out.size() * 8});
  return referenceOf;
}

struct ChildUse {
  uint32_t child, node;
  uint8_t slot, transform;
};
struct ByChild {
  bool operator()(const ChildUse& a, const ChildUse& b) const {
    if (a.child != b.child) return a.child < b.child;
    return a.node != b.node ? a.node < b.node : a.slot < b.slot;
  }
};
struct SlotValue {
  uint64_t place;  // the child's, compact::place
  uint32_t node;
  uint8_t slot, transform;
};
struct StoredNode {
  uint64_t places[8];
  uint8_t transforms[8];
  uint64_t rank;
  uint32_t k;
  uint8_t mask;
};
struct ByStoredRank {
  bool operator()(const StoredNode& a, const StoredNode& b) const { return a.rank < b.rank; }
};

// An interior level's bytes (classes in canonical order, `ranks` their
// stored order, `referenceBelow` the places of the level below's nodes),
// as encodeCompactLevel writes them; returns each node's place, by
// canonical index.
std::unique_ptr<SpilledValues> encodeSpilled(const ClassFile& level, SpilledValues& ranks,
                                             SpilledValues& referenceBelow, SymmetryGroup group,
                                             uint8_t rootTransform, SpillSpace& space,
                                             CompactLevelFile& file) {
  const int tbits = transformBits(group);
  SpillSorter<SlotValue, ByNodeSlot<SlotValue>> values(space);
  std::array<uint64_t, 65> all{}, notFollowing{};  // as encodeCompactLevel counts them
  {
    SpillSorter<ChildUse, ByChild> uses(space);
    uint32_t node = 0;
    for (RunReader<SymNodeKey> r = level.reader(); !r.empty(); r.pop(), ++node)
      for (int s = 0, n = childCount(uint8_t(r.front()[0])); s < n; ++s)
        uses.push(
            {uint32_t(r.front()[1 + s] >> 8), node, uint8_t(s), uint8_t(r.front()[1 + s] & 0xff)});
    IndexedValue ref{};
    bool have = referenceBelow.next(ref);
    for (ChildUse u; uses.next(u);) {
      while (have && ref.k < u.child) have = referenceBelow.next(ref);
      if (!have || ref.k != u.child)
        throw Error(ErrorKind::Internal, "compact stage: a spilled child with no reference");
      values.push({ref.value, u.node, u.slot, u.transform});
    }
    values.finish();
  }
  SpillSorter<StoredNode, ByStoredRank> stored(space);
  {
    RunReader<SymNodeKey> r = level.reader();
    SlotValue v{};
    uint32_t node = 0;
    for (IndexedValue rank; ranks.next(rank); r.pop(), ++node) {
      if (r.empty() || rank.k != node)
        throw Error(ErrorKind::Internal, "compact stage: a spilled rank out of order");
      StoredNode s{};
      s.rank = rank.value;
      s.k = node;
      s.mask = uint8_t(r.front()[0]);
      for (int c = 0, n = childCount(s.mask); c < n; ++c) {
        if (!values.next(v) || v.node != node || v.slot != c)
          throw Error(ErrorKind::Internal, "compact stage: a spilled value out of order");
        s.places[c] = v.place;
        s.transforms[c] = v.transform;
        const int bits =
            compactReferenceBits(compact::placePosition(v.place) << tbits | v.transform);
        ++all[size_t(bits)];
        if (!compactChildFollows(compact::kLayoutFollows, s.places, c))
          ++notFollowing[size_t(bits)];
      }
      stored.push(s);
    }
    if (!r.empty()) throw Error(ErrorKind::Internal, "compact stage: a spilled node with no rank");
  }
  const CompactCoding coding = compactLevelCoding(all, notFollowing, group);
  auto offsetOf = std::make_unique<SpilledValues>(space);
  std::vector<uint8_t> bytes = compactLevelPrefix(coding, group, rootTransform);
  uint64_t written = 0;  // bytes handed to the file, prefix included
  for (StoredNode s; stored.next(s);) {
    const uint64_t at = written + bytes.size();
    appendCompactNode(bytes, coding, group, s.mask, s.places, s.transforms);
    offsetOf->push(
        {compact::place(at - compact::kLevelPrefixBytes, written + bytes.size() - at), s.k});
    if (bytes.size() >= (size_t{1} << 20)) {
      file.write(bytes);
      written += bytes.size();
      bytes.clear();
    }
  }
  file.write(bytes);
  offsetOf->finish();
  return offsetOf;
}

// What the spilling path holds beside its sorts: the plain level's read
// buffer, a batch of plain nodes and their classes, the record files' buffers.
constexpr uint64_t kSpillFixedBytes = uint64_t{8} << 20;
// The least the sorts must have: below it, the build stops (Limit).
constexpr uint64_t kSpillLeastSortBytes = uint64_t{1} << 20;

// What the spilling path carries from one level to the next: the map of
// the level below, and that level reduced but not yet written (the leaves,
// or an interior level and what references to the level under it hold).
struct SpillCarry {
  std::unique_ptr<SpilledMap> map;
  std::unique_ptr<RecordFile<uint64_t>> leaves;
  std::unique_ptr<ClassFile> pending;
  std::unique_ptr<SpilledValues> referenceOf;
};

SpillSpace spillSpaceOf(const CompactStageOptions& options) {
  SpillSpace space;
  space.path = options.spillPath;
  const uint64_t sorts = options.memoryLimit - kSpillFixedBytes;
  space.sortBytes = options.spillSortBytes ? options.spillSortBytes : sorts / 4;
  space.readBytes = space.sortBytes / 2;
  return space;
}

// The spilling path from plain level `from` up (`from` = the leaves: from
// the start; otherwise `carry` holds the levels below, `out` their files).
void compactSpilling(int from, const std::vector<LevelSource>& plain,
                     const CompactStageOptions& options, SpillSpace& space, SpillCarry carry,
                     CompactedDag& out) {
  const int count = int(plain.size());
  const Interrupter& interrupter =
      options.interrupter ? *options.interrupter : Interrupter::never();
  const int threads = std::max(1, options.threads);
  if (from == count - 1) {
    carry.leaves = std::make_unique<RecordFile<uint64_t>>(space);
    carry.map = spillLeaves(plain.back(), options.group, threads, space, *carry.leaves);
    out.nodes += carry.leaves->count();
    ++out.reductions;
    if (options.onLevel) options.onLevel(count - 1);
    --from;
  }
  for (int g = from; g >= 0; --g) {
    interrupter.check("while reducing the merged levels");
    auto folded = std::make_unique<ClassFile>(space);
    carry.map = spillInterior(plain[size_t(g)], options.group, std::move(carry.map), threads, space,
                              *folded);
    out.nodes += folded->count();
    ++out.reductions;
    const int below = g + 1;
    CompactLevelFile file(options.levelPath(below));
    if (below + 1 == count) {
      const std::unique_ptr<SpilledValues> ranks =
          storedRanks(carry.leaves->count(), *folded, space);
      carry.referenceOf = writeSpilledLeaves(*carry.leaves, *ranks, space, file);
      out.levels[size_t(below)] = file.commit(carry.leaves->count());
      carry.leaves.reset();
    } else {
      const std::unique_ptr<SpilledValues> ranks =
          storedRanks(carry.pending->count(), *folded, space);
      carry.referenceOf =
          encodeSpilled(*carry.pending, *ranks, *carry.referenceOf, options.group, 0, space, file);
      out.levels[size_t(below)] = file.commit(carry.pending->count());
    }
    carry.pending = std::move(folded);
    malloc_trim(0);  // the level's sorts freed their buffers; the heap gives them back
    if (options.onLevel) options.onLevel(g);
  }
  MapRecord root{}, extra{};
  if (!carry.pending || carry.pending->count() != 1 || !carry.map->next(root) ||
      carry.map->next(extra))
    throw Error(ErrorKind::Internal, "compact stage: the merged root level is not one node");
  CompactLevelFile file(options.levelPath(0));
  SpilledValues first(space);
  first.push({0, 0});
  first.finish();
  encodeSpilled(*carry.pending, first, *carry.referenceOf, options.group,
                uint8_t(root.transform & ~kSymmetric), space, file);
  out.levels[0] = file.commit(1);
  out.peakBytes = std::max(out.peakBytes, space.peak + kSpillFixedBytes);
}

// A plain level's 32-bit words, in memory or in its file.
uint64_t wordsOf(const LevelSource& level) { return levelByteCount(level) / 4; }

// At least what the in-memory path's vectors would hold at once while it
// reduces plain level g, were every node of it its own class (classes are
// fewer, never more), given what it holds of the levels below: the map
// below, the reduced level waiting below (`waitingNodes` of `waitingBytes`)
// and the references two levels down. Its phases: folded (the folded nodes,
// the table, the ids and bitmap), sorted (the table gone, the sort; then the
// ranks and stabilizers, as large), and the level below encoded (this
// level's map and folded nodes, the stored order, offsets and counts below).
uint64_t levelBound(const LevelSource& level, uint64_t mapBytes, uint64_t waitingNodes,
                    uint64_t waitingBytes, uint64_t referenceBytes) {
  const uint64_t p = level.nodes;
  const uint64_t w = wordsOf(level);
  const uint64_t folded = 21 * p + 8 * (w > p ? w - p : 0);
  const uint64_t common = mapBytes + waitingBytes + referenceBytes + 5 * p + w / 4 + folded + 4096;
  const uint64_t table = 8 * std::bit_ceil(std::max<uint64_t>(1024, 4 * p / 3 + 4));
  const uint64_t encoded =
      13 * p + w / 4 + folded + waitingBytes + referenceBytes + 32 * waitingNodes;
  return std::max({common + table, common + 16 * p, encoded});
}

// At most what the spilled runs of one level take on disk at once: its
// nodes' fold records, their children's records (the references and their
// classes), twice over while runs are merged in rounds into a second file.
uint64_t spillDiskBound(const std::vector<LevelSource>& plain) {
  uint64_t most = 0;
  for (const LevelSource& level : plain) {
    const uint64_t words = wordsOf(level);
    most = std::max(most, 2 * (sizeof(FoldRecord) * level.nodes +
                               (sizeof(ChildReference) + sizeof(ResolvedChild)) * words));
  }
  return most + (uint64_t{1} << 20);
}

// What the in-memory path holds between levels: handed to the spilling
// path when the next level's bound does not fit, so no level is reduced twice.
struct MemoryCarry {
  ClassMap map;                       // of the level below
  std::vector<uint64_t> leaves;       // the leaf classes, until the level above orders them
  FoldedLevel pending;                // the reduced interior level below, not yet written
  std::vector<uint64_t> referenceOf;  // by canonical index of the level under it: leaf or byte
  uint64_t bytes() const {
    return map.bytes() + leaves.size() * 8 + pending.bytes() + referenceOf.size() * 8;
  }
};

// The in-memory carry as the spilling path's, each part freed once written
// out: the level below `g` (the leaves when it is the last).
SpillCarry handOver(MemoryCarry& held, bool belowIsLeaves, SpillSpace& space) {
  SpillCarry carry;
  carry.map = std::make_unique<SpilledMap>(space);
  const ClassMap& map = held.map;
  auto pushMap = [&](uint64_t at, uint32_t ordinal) {
    const uint32_t k = map.node[ordinal];
    carry.map->pushInOrder({at, map.stabilizer[k], k, map.transform[ordinal]});
  };
  if (belowIsLeaves) {
    for (uint32_t i = 0; i < map.node.size(); ++i) pushMap(i, i);
  } else {
    uint32_t ordinal = 0;
    map.starts.forEachStart([&](uint64_t word) { pushMap(word, ordinal++); });
  }
  carry.map->finish();
  held.map = {};
  if (belowIsLeaves) {
    carry.leaves = std::make_unique<RecordFile<uint64_t>>(space);
    for (uint64_t leaf : held.leaves) carry.leaves->push(leaf);
    carry.leaves->finish();
    freeVector(held.leaves);
  } else {
    carry.pending = std::make_unique<ClassFile>(space);
    for (uint32_t i : held.pending.byRank) carry.pending->push(keyAt(held.pending.level, i));
    carry.pending->finish();
    held.pending = {};
    carry.referenceOf = std::make_unique<SpilledValues>(space);
    for (uint32_t k = 0; k < held.referenceOf.size(); ++k)
      carry.referenceOf->pushInOrder({held.referenceOf[k], k});
    carry.referenceOf->finish();
    freeVector(held.referenceOf);
  }
  malloc_trim(0);  // what the in-memory path held is freed: the spilling path has it
  return carry;
}

// The stage in memory, level by level while each level's bound fits the
// limit. Returns -1 when done; otherwise the level it did not reduce, the
// levels below it in `held` and `out` (the leaves' level: none reduced).
int compactInMemory(const std::vector<LevelSource>& plain, const CompactStageOptions& options,
                    MemoryCarry& held, CompactedDag& out) {
  const int count = int(plain.size());
  const Interrupter& interrupter =
      options.interrupter ? *options.interrupter : Interrupter::never();
  const int threads = std::max(1, options.threads);
  ClassMap& map = held.map;
  uint64_t& peak = out.peakBytes;

  // The leaves; they are written once the level above says their order.
  if (41 * plain.back().nodes > options.memoryLimit) return count - 1;  // reduceLeaves' vectors
  std::vector<uint64_t>& leaves = held.leaves;
  leaves = reduceLeaves(plain.back(), options.group, threads, map, peak);
  out.nodes += leaves.size();
  ++out.reductions;
  if (options.onLevel) options.onLevel(count - 1);
  std::vector<uint64_t>& referenceOf = held.referenceOf;
  FoldedLevel& pending = held.pending;
  for (int g = count - 2; g >= 0; --g) {
    const uint64_t bound =
        g + 2 == count
            ? levelBound(plain[size_t(g)], map.bytes(), leaves.size(), leaves.capacity() * 8, 0)
            : levelBound(plain[size_t(g)], map.bytes(), pending.level.nodeCount(), pending.bytes(),
                         referenceOf.capacity() * 8);
    if (bound > options.memoryLimit || g == options.spillAtLevel) return g;
    interrupter.check("while reducing the merged levels");
    FoldedLevel folded =
        reduceInterior(plain[size_t(g)], options.group, g + 2 == count, map, threads, peak);
    out.nodes += folded.level.nodeCount();
    ++out.reductions;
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
      const std::vector<uint32_t> order =
          compactStoredOrder(leaves.size(), folded.level, compact::kLayout, folded.byRank);
      referenceOf.assign(leaves.size(), 0);
      std::vector<uint64_t> stored(order.size());
      for (size_t k = 0; k < order.size(); ++k) {
        referenceOf[order[k]] = compact::place(k, 1);
        stored[k] = leaves[order[k]];
      }
      file.write({reinterpret_cast<const uint8_t*>(stored.data()), stored.size() * 8});
      out.levels[size_t(below)] = file.commit(leaves.size());
      freeVector(leaves);
    } else {
      referenceOf = writeInterior(pending, folded, options.group, 0, referenceOf, file, threads);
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
  return -1;
}

}  // namespace

CompactedDag compactMergedLevels(int depth, const std::vector<LevelSource>& plain,
                                 const CompactStageOptions& options) {
  const int count = depth - 1;  // levels, the last the leaves
  if (int(plain.size()) != count)
    throw Error(ErrorKind::Internal, "compact stage: the merge gave the wrong number of levels");
  // The stages before leave freed heap resident: handed back, it is not counted against --memory.
  malloc_trim(0);
  CompactedDag out;
  out.levels.resize(size_t(count));
  MemoryCarry held;
  int from = count - 1;  // the first level not reduced
  if (!options.spill) {
    from = compactInMemory(plain, options, held, out);
    if (from < 0) return out;
  }
  if (options.memoryLimit < kSpillFixedBytes + 8 * kSpillLeastSortBytes || !options.spillPath)
    throw Error(ErrorKind::Limit,
                "reducing the merged levels to compact levels needs " +
                    std::to_string((kSpillFixedBytes + 8 * kSpillLeastSortBytes) >> 20) +
                    " MiB at least, more than the " + std::to_string(options.memoryLimit >> 20) +
                    " MiB --memory leaves it (3/4); give more --memory");
  if (options.beforeSpilling) options.beforeSpilling(spillDiskBound(plain));
  SpillSpace space = spillSpaceOf(options);
  SpillCarry carry;
  if (from < count - 1) {
    const uint64_t heldBytes = held.bytes();
    carry = handOver(held, from + 2 == count, space);
    out.peakBytes = std::max(out.peakBytes, heldBytes + space.peak);  // held until written out
  }
  compactSpilling(from, plain, options, space, std::move(carry), out);
  return out;
}

}  // namespace svodag
