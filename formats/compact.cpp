#include "formats/compact.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>
#include <numeric>

#include "core/error.h"
#include "core/little_endian.h"
#include "core/machine_memory.h"
#include "core/node_starts.h"
#include "core/parallel.h"
#include "core/prefetch.h"
#include "formats/compact_walk.h"

namespace svodag {

namespace {

int bitsFor(uint64_t value) { return std::max(1, 64 - std::countl_zero(value)); }

// The three widths (layout 1: two, the third 0), in bits, that make a
// level's references smallest, given how many references need 1..64 bits;
// ties go to the lexicographically least. `bits`: what the references take.
std::array<uint8_t, 3> chooseWidths(const std::array<uint64_t, 65>& needing, int layout,
                                    uint64_t& bits) {
  std::array<uint64_t, 65> atMost{};  // references needing at most b bits
  int widest = 1;
  for (int b = 1; b <= 64; ++b) {
    atMost[b] = atMost[b - 1] + needing[b];
    if (needing[b]) widest = b;
  }
  std::array<uint8_t, 3> best{};
  uint64_t bestCost = UINT64_MAX;
  if (layout == compact::kLayoutFollows) {
    for (int w1 = 1; w1 <= 63; ++w1)
      for (int w2 = std::max(w1 + 1, widest); w2 <= 64; ++w2) {
        const uint64_t cost = atMost[w1] * uint64_t(w1) + (atMost[64] - atMost[w1]) * uint64_t(w2);
        if (cost < bestCost) {
          bestCost = cost;
          best = {uint8_t(w1), uint8_t(w2), 0};
        }
      }
    bits = bestCost;
    return best;
  }
  for (int w1 = 1; w1 <= 62; ++w1)
    for (int w2 = w1 + 1; w2 <= 63; ++w2)
      for (int w3 = std::max(w2 + 1, widest); w3 <= 64; ++w3) {
        const uint64_t cost = atMost[w1] * uint64_t(w1) + (atMost[w2] - atMost[w1]) * uint64_t(w2) +
                              (atMost[64] - atMost[w2]) * uint64_t(w3);
        if (cost < bestCost) {
          bestCost = cost;
          best = {uint8_t(w1), uint8_t(w2), uint8_t(w3)};
        }
      }
  bits = bestCost;
  return best;
}

// The first width that holds the value, 1-based. The widths ascend and the
// widest set one holds every reference (a third width of 0: the second
// does), so it counts the widths below what the value needs, without a branch.
int codeFor(const std::array<uint8_t, 3>& widths, uint64_t value) {
  const int needed = bitsFor(value);
  return 1 + int(needed > widths[0]) + int(needed > widths[1]);
}

// A node's bits, least significant first, stored a word per 64 bits into
// room for the largest node (a 16-bit header and 8 references of 64 bits,
// and the last word's store past its end), zero bits padding the last byte.
constexpr size_t kNodeRoom = 2 + 8 * 8 + 8;
class NodeBits {
 public:
  explicit NodeBits(uint8_t* out) : out_(out) {}
  void put(uint64_t value, int bits) {
    if (bits < 64) value &= (uint64_t{1} << bits) - 1;
    acc_ |= value << pending_;
    if (pending_ + bits < 64) {
      pending_ += bits;
      return;
    }
    std::memcpy(out_ + size_, &acc_, 8);  // little-endian: the first bits first
    size_ += 8;
    acc_ = pending_ == 0 ? 0 : value >> (64 - pending_);
    pending_ += bits - 64;
  }
  // The node's bytes, the last padded.
  size_t finish() {
    std::memcpy(out_ + size_, &acc_, 8);
    return size_ + size_t((pending_ + 7) / 8);
  }

 private:
  uint8_t* out_;
  uint64_t acc_ = 0;
  size_t size_ = 0;
  int pending_ = 0;
};

// One node's bytes: its header (a width code per set octant) and its
// references; `places[s]`, `transforms[s]`: the s-th child's. In layout 1 a
// child whose position is the end of the earlier sibling's child furthest
// into the level below gets code 3 and only its transform's bits.
// Written at `out`, which has kNodeRoom bytes; returns the node's size.
size_t writeNode(uint8_t* out, const CompactCoding& coding, SymmetryGroup group, uint8_t mask,
                 const uint64_t* places, const uint8_t* transforms) {
  const int tbits = transformBits(group);
  const std::array<uint8_t, 3>& widths = coding.widths;
  const bool follows = coding.layout == compact::kLayoutFollows;
  uint32_t header = 0;
  std::array<int, 8> codes{};
  std::array<uint64_t, 8> values{};
  int slot = 0, furthest = 0;  // compactChildFollows' furthest child, kept as the children go
  for (int o = 0; o < 8; ++o) {
    if (!(mask >> o & 1)) continue;
    const uint64_t position = compact::placePosition(places[slot]);
    values[slot] = position << tbits | transforms[slot];
    const bool follower = follows && slot > 0 && position == compact::placeEnd(places[furthest]);
    codes[slot] = follower ? 3 : codeFor(widths, values[slot]);
    if (position > compact::placePosition(places[furthest])) furthest = slot;
    header |= uint32_t(codes[slot]) << (2 * o);
    ++slot;
  }
  NodeBits bits(out);
  bits.put(header, 16);
  for (int s = 0; s < slot; ++s)
    if (codes[s] == 3 && follows)
      bits.put(transforms[s], tbits);
    else
      bits.put(values[s], widths[codes[s] - 1]);
  return bits.finish();
}

// Each level's nodes in stored order: most referenced first, then canonical index.
std::vector<std::vector<uint32_t>> storedOrder(const SymDag& dag, int layout) {
  const int levels = dag.levelCount();
  std::vector<std::vector<uint32_t>> order(levels);
  order[0] = {0};
  for (int l = 1; l < levels; ++l)
    order[l] = compactStoredOrder(l + 1 == levels ? dag.leaves.size() : dag.interior[l].nodeCount(),
                                  dag.interior[l - 1], layout);
  return order;
}

[[noreturn]] void fail(const std::string& name, int level, int levels, const std::string& fault) {
  const std::string where = level < 0             ? "compact DAG"
                            : level + 1 == levels ? "leaf level " + std::to_string(level)
                                                  : "level " + std::to_string(level);
  throw Error(ErrorKind::Format, name + ": " + where + ": " + fault);
}

struct ParsedNode {
  uint8_t mask = 0;
  std::array<SymChild, 8> kids{};  // child index in the level below's stored order
};

// Outside layout 0: the nodes of level l + 1 referenced once, in stored order, must
// follow their parents' canonical order, then octant. `parsed`: level l's
// nodes in stored order; `canonicalOf`: their canonical indices; `starts`:
// level l + 1's node offsets (empty: the leaves).
void checkOnceOrder(const std::string& name, int l, int levels,
                    const std::vector<ParsedNode>& parsed, const std::vector<uint32_t>& canonicalOf,
                    size_t belowNodes, const std::vector<uint64_t>& starts) {
  std::vector<uint8_t> count(belowNodes, 0);  // references, up to 2
  std::vector<uint64_t> parent(belowNodes, 0);
  for (size_t i = 0; i < parsed.size(); ++i)
    for (int s = 0, n = std::popcount(parsed[i].mask); s < n; ++s) {
      const uint32_t child = parsed[i].kids[size_t(s)].node;
      if (count[child] < 2) ++count[child];
      parent[child] = uint64_t(canonicalOf[i]) << 3 | uint64_t(s);
    }
  bool first = true;
  uint64_t last = 0;
  for (size_t j = 0; j < belowNodes; ++j) {
    if (count[j] != 1) continue;
    if (!first && parent[j] < last)
      fail(name, l + 1, levels,
           (starts.empty() ? "leaf " + std::to_string(j)
                           : "node at byte " + std::to_string(starts[j])) +
               ": referenced once, but stored out of its parent's order (layouts 1 and 2)");
    first = false;
    last = parent[j];
  }
}

}  // namespace

uint64_t CompactLevels::bytes() const {
  uint64_t total = 0;
  for (const auto& level : levels) total += level.size();
  return total;
}

int compactReferenceBits(uint64_t value) { return bitsFor(value); }

CompactCoding compactLevelCoding(const std::array<uint64_t, 65>& all,
                                 const std::array<uint64_t, 65>& stored, SymmetryGroup group,
                                 int layout) {
  uint64_t widthsBits = 0, followsBits = 0;
  const std::array<uint8_t, 3> widths = chooseWidths(all, compact::kLayoutWidths, widthsBits);
  if (layout == compact::kLayoutWidths || layout == compact::kLayoutWidthsInParentOrder)
    return {layout, widths};
  const std::array<uint8_t, 3> follows = chooseWidths(stored, compact::kLayoutFollows, followsBits);
  if (layout == compact::kLayoutFollows) return {layout, follows};
  // A child that follows keeps its transform's bits.
  uint64_t followers = 0;
  for (int b = 1; b <= 64; ++b) followers += all[size_t(b)] - stored[size_t(b)];
  followsBits += followers * uint64_t(transformBits(group));
  if (followsBits <= widthsBits) return {compact::kLayoutFollows, follows};
  return {compact::kLayoutWidthsInParentOrder, widths};
}

std::vector<uint8_t> compactLevelPrefix(const CompactCoding& coding, SymmetryGroup group,
                                        uint8_t rootTransform) {
  const std::array<uint8_t, 3>& w = coding.widths;
  return {w[0], w[1], w[2], uint8_t(groupSize(group)), rootTransform, uint8_t(coding.layout), 0, 0};
}

void appendCompactNode(std::vector<uint8_t>& bytes, const CompactCoding& coding,
                       SymmetryGroup group, uint8_t mask, const uint64_t* places,
                       const uint8_t* transforms) {
  const size_t at = bytes.size();
  bytes.resize(at + kNodeRoom);
  bytes.resize(at + writeNode(bytes.data() + at, coding, group, mask, places, transforms));
}

namespace {

// compactStoredOrder with counts of type Count (4 bytes where they fit: the
// counts are read at random, twice).
template <class Count>
std::vector<uint32_t> storedOrderCounted(uint64_t nodes, const SymLevel& above, int layout,
                                         std::span<const uint32_t> aboveByRank) {
  std::vector<Count> count(nodes, 0);
  for (const SymChild& c : above.children) ++count[c.node];
  std::vector<uint32_t> order(nodes);
  const uint64_t most = nodes == 0 ? 0 : *std::max_element(count.begin(), count.end());
  if (most >= nodes) {  // a histogram of the counts would outgrow the order
    std::iota(order.begin(), order.end(), 0u);
    std::stable_sort(order.begin(), order.end(),
                     [&](uint32_t a, uint32_t b) { return count[a] > count[b]; });
  } else {
    // The same order by counting: most referenced first, by index among equal counts.
    std::vector<uint32_t> start(size_t(most) + 2, 0);  // start[most - c]: where count c goes
    for (uint64_t c : count) ++start[size_t(most - c) + 1];
    for (size_t i = 1; i < start.size(); ++i) start[i] += start[i - 1];
    for (uint32_t i = 0; i < nodes; ++i) order[start[size_t(most - count[i])]++] = i;
  }
  if (!compact::onceInParentOrder(layout)) return order;
  // The run referenced once, in its parents' canonical order, then octant.
  size_t once = 0;
  while (once < order.size() && count[order[once]] > 1) ++once;
  // The parents in canonical order are at random in `above`, and so their
  // children's counts: asked for a few parents ahead, each a step further on.
  const uint64_t parents = above.nodeCount();
  constexpr uint64_t kAhead = 16;
  auto parentAt = [&](uint64_t p) {
    p = std::min(p, parents - 1);
    return aboveByRank.empty() ? p : aboveByRank[p];
  };
  for (uint64_t p = 0; p < parents; ++p) {
    prefetchLine(&above.firstChild[parentAt(p + kAhead)]);
    prefetchLine(above.children.data() + above.firstChild[parentAt(p + kAhead / 2)]);
    const uint64_t soon = parentAt(p + kAhead / 4);
    for (uint64_t c = above.firstChild[soon]; c < above.firstChild[soon + 1]; ++c)
      prefetchLine(&count[above.children[c].node]);
    const uint64_t node = parentAt(p);
    for (uint64_t c = above.firstChild[node]; c < above.firstChild[node + 1]; ++c)
      if (count[above.children[c].node] == 1) order[once++] = above.children[c].node;
  }
  return order;
}

}  // namespace

std::vector<uint32_t> compactStoredOrder(uint64_t nodes, const SymLevel& above, int layout,
                                         std::span<const uint32_t> aboveByRank) {
  if (above.children.size() <= UINT32_MAX)
    return storedOrderCounted<uint32_t>(nodes, above, layout, aboveByRank);
  return storedOrderCounted<uint64_t>(nodes, above, layout, aboveByRank);
}

std::vector<uint64_t> encodeCompactLevel(const SymLevel& level, SymmetryGroup group,
                                         uint8_t rootTransform, std::span<const uint32_t> order,
                                         std::span<const uint64_t> placeOf, const ByteSink& write,
                                         int layout, int threads) {
  threads = std::max(1, threads);
  const int tbits = transformBits(group);
  // The nodes are visited in stored order and their children's references
  // looked up at random: the loops ask for what they read a few steps ahead
  // (clamped, not branched on: GCC drops a prefetch under a condition).
  constexpr size_t kAhead = 32;
  // references needing 1..64 bits; of them not following; each thread's, then summed
  const uint64_t nodeCount = level.nodeCount();
  // A thread a part of kPartLeast nodes or more (core/parallel.h).
  const int parts = int(std::clamp<uint64_t>(nodeCount / kPartLeast, 1, uint64_t(threads)));
  std::vector<std::array<uint64_t, 65>> all(static_cast<size_t>(parts)),
      stored(static_cast<size_t>(parts));
  onThreads(parts, [&](int t) {
    std::array<uint64_t, 65>& allOf = all[size_t(t)];
    std::array<uint64_t, 65>& storedOf = stored[size_t(t)];
    allOf = {}, storedOf = {};
    const auto [begin, end] = partOf(nodeCount, parts, t);
    const uint64_t lastChild = end == begin ? 0 : level.firstChild[end] - 1;
    for (uint64_t i = begin; i < end; ++i) {
      const uint64_t first = level.firstChild[i], n = level.firstChild[i + 1] - first;
      uint64_t furthestPosition = 0, furthestEnd = 0;  // compactChildFollows' furthest child
      for (uint64_t s = 0; s < n; ++s) {
        prefetchLine(&placeOf[level.children[std::min(first + s + kAhead, lastChild)].node]);
        const uint64_t place = placeOf[level.children[first + s].node];
        const uint64_t position = compact::placePosition(place);
        const int bits = bitsFor(position << tbits | level.children[first + s].transform);
        ++allOf[size_t(bits)];
        if (s == 0 || position != furthestEnd) ++storedOf[size_t(bits)];
        if (s == 0 || position > furthestPosition)
          furthestPosition = position, furthestEnd = compact::placeEnd(place);
      }
    }
  });
  for (int t = 1; t < parts; ++t)
    for (size_t b = 0; b < 65; ++b)
      all[0][b] += all[size_t(t)][b], stored[0][b] += stored[size_t(t)][b];
  const CompactCoding coding = compactLevelCoding(all[0], stored[0], group, layout);

  const std::vector<uint8_t> prefix = compactLevelPrefix(coding, group, rootTransform);
  write(prefix);
  // Nodes in runs of kRunNodes, a window of kWindowRuns a thread at a time,
  // each run written in place into its own buffer by the next free thread,
  // its places first relative to the run's start; the buffers handed to
  // `write` in order, and each run's places moved by the run's position
  // while the threads write the next window.
  constexpr size_t kRunNodes = 4096, kWindowRuns = 8;
  struct Run {
    size_t begin = 0, end = 0;  // in `order`
    uint64_t position = 0;      // of its first byte in the level, past the prefix
    std::vector<uint8_t> bytes;
  };
  std::vector<Run> runs(kWindowRuns * size_t(threads));
  std::vector<uint64_t> offsetOf(level.nodeCount());
  auto movePlaces = [&](const Run& run) {
    for (size_t k = run.begin; k < run.end; ++k) offsetOf[order[k]] += run.position;
  };
  uint64_t written = 0;  // bytes handed to `write`, past the prefix
  for (size_t from = 0; from < order.size(); from += kRunNodes * runs.size()) {
    // The window's runs that hold nodes; the others keep the window's before.
    const size_t filled = std::min(runs.size(), (order.size() - from + kRunNodes - 1) / kRunNodes);
    onChunks(threads, filled, 1, [&](size_t r, size_t, int) {
      Run& run = runs[r];
      movePlaces(run);  // the run before, whose position is known now
      run.begin = std::min(order.size(), from + r * kRunNodes);
      run.end = std::min(order.size(), run.begin + kRunNodes);
      size_t used = 0;
      for (size_t k = run.begin; k < run.end; ++k) {
        // Node order[k + 2a]: where its children are; order[k + a]: its
        // children; order[k + a / 2]: their references.
        const uint32_t far = order[std::min(k + 2 * kAhead, run.end - 1)];
        const uint32_t near = order[std::min(k + kAhead, run.end - 1)];
        const uint32_t next = order[std::min(k + kAhead / 2, run.end - 1)];
        prefetchLine(&level.firstChild[far]);
        prefetchLine(&level.masks[far]);
        prefetchLine(level.children.data() + level.firstChild[near]);
        prefetchLine(level.children.data() + level.firstChild[near + 1] - 1);
        for (uint64_t c = level.firstChild[next]; c < level.firstChild[next + 1]; ++c)
          prefetchLine(&placeOf[level.children[c].node]);
        const uint32_t i = order[k];
        std::array<uint64_t, 8> places;
        std::array<uint8_t, 8> transforms;
        for (uint64_t c = level.firstChild[i], s = 0; c < level.firstChild[i + 1]; ++c, ++s) {
          places[s] = placeOf[level.children[c].node];
          transforms[s] = level.children[c].transform;
        }
        if (run.bytes.size() < used + kNodeRoom) run.bytes.resize(2 * (used + kNodeRoom));
        const size_t size = writeNode(run.bytes.data() + used, coding, group, level.masks[i],
                                      places.data(), transforms.data());
        offsetOf[i] = compact::place(used, size);
        used += size;
      }
      run.position = used;  // its size, until the runs are placed
    });
    for (size_t r = 0; r < filled; ++r) {
      Run& run = runs[r];
      const uint64_t size = run.position;
      run.position = written;
      write({run.bytes.data(), size_t(size)});
      written += size;
    }
  }
  onChunks(order.size() < kPartLeast ? 1 : threads, runs.size(), 1,
           [&](size_t r, size_t, int) { movePlaces(runs[r]); });
  return offsetOf;
}

CompactLevels encodeCompact(const SymDag& dag, int layout) {
  const int levels = dag.levelCount();
  const std::vector<std::vector<uint32_t>> order = storedOrder(dag, layout);
  CompactLevels out;
  out.depth = dag.depth;
  out.levels.resize(levels);
  out.nodes.resize(levels);

  // placeOf[i]: where canonical node i of the level below lies (compact::place).
  std::vector<uint64_t> placeOf(dag.leaves.size());
  {
    std::vector<uint8_t>& bytes = out.levels.back();
    for (size_t k = 0; k < order.back().size(); ++k) {
      placeOf[order.back()[k]] = compact::place(k, 1);
      appendLittle(bytes, dag.leaves[order.back()[k]], 8);
    }
    out.nodes.back() = dag.leaves.size();
  }
  for (int l = levels - 2; l >= 0; --l) {
    std::vector<uint8_t>& bytes = out.levels[l];
    placeOf = encodeCompactLevel(
        dag.interior[l], dag.group, uint8_t(l == 0 ? dag.rootTransform : 0), order[l], placeOf,
        [&](std::span<const uint8_t> piece) {
          bytes.insert(bytes.end(), piece.begin(), piece.end());
        },
        layout);
    out.nodes[l] = dag.interior[l].nodeCount();
  }
  return out;
}

std::vector<CompactLevelView> compactLevelViews(
    const std::vector<std::span<const uint8_t>>& levels) {
  std::vector<CompactLevelView> views;
  for (size_t l = 0; l + 1 < levels.size(); ++l)
    views.emplace_back(levels[l], levels[l + 1], l + 2 == levels.size());
  return views;
}

void CompactStructure::fail(int level, const std::string& fault) const {
  svodag::fail(name_, level, depth_ - 1, fault);
}

void CompactStructure::checkPrefix(int level, std::span<const uint8_t> bytes) {
  if (bytes.size() < compact::kLevelPrefixBytes) fail(level, "shorter than its 8-byte prefix");
  const int layout = bytes[compact::kLayoutByte];
  if (layout != compact::kLayoutWidths && layout != compact::kLayoutFollows &&
      layout != compact::kLayoutWidthsInParentOrder)
    fail(level, "byte 5: layout " + std::to_string(layout) + " is unknown (0, 1 or 2)");
  if (level == 0) layout_ = layout;
  // Layout 0's once-runs are in canonical order, the others' in parent order: never mixed.
  if ((layout == compact::kLayoutWidths) != (layout_ == compact::kLayoutWidths))
    fail(level, "byte 5: layout " + std::to_string(layout) + " beside the root level's layout " +
                    std::to_string(layout_) + " (layout 0 stands on every level or on none)");
  const bool widthsOk = layout == compact::kLayoutFollows
                            ? 1 <= bytes[0] && bytes[0] < bytes[1] &&
                                  bytes[1] <= compact::kMaxReferenceBits && bytes[2] == 0
                            : 1 <= bytes[0] && bytes[0] < bytes[1] && bytes[1] < bytes[2] &&
                                  bytes[2] <= compact::kMaxReferenceBits;
  if (!widthsOk)
    fail(level, "bytes 0-2: reference widths " + std::to_string(bytes[0]) + ", " +
                    std::to_string(bytes[1]) + ", " + std::to_string(bytes[2]) +
                    (layout == compact::kLayoutFollows
                         ? " are not two increasing within 1..64 bits and a 0 (byte 5: layout 1)"
                         : " are not increasing within 1..64 bits (byte 5: layout " +
                               std::to_string(layout) + ")"));
  if (level == 0) group_ = bytes[3];
  if (group_ != int(SymmetryGroup::Reflections) && group_ != int(SymmetryGroup::Full))
    fail(level, "byte 3: symmetry group of " + std::to_string(group_) +
                    " transforms is unknown (8 or 48)");
  if (bytes[3] != group_) fail(level, "byte 3: symmetry group differs from the root level's");
  if (level > 0 && bytes[4] != 0) fail(level, "byte 4: a root transform below the root level");
  for (int b = compact::kLayoutByte + 1; b < 8; ++b)
    if (bytes[b] != 0) fail(level, "prefix byte " + std::to_string(b) + " is not zero");
  // A walk composes it with the transforms below: out of the group it would index past them.
  if (level == 0 && bytes[4] >= group_)
    fail(-1, "not canonical: root transform " + std::to_string(bytes[4]) + " is not in the group");
}

void CompactStructure::checkLevel(int level, std::span<const uint8_t> bytes, uint64_t items,
                                  std::span<const uint8_t> above) {
  if (level + 2 == depth_) {
    if (bytes.size() / 8 != items)
      fail(level,
           std::to_string(bytes.size() / 8) + " leaves, the table says " + std::to_string(items));
    // References are held as u32 node indices, as in version 1.
    if (items > UINT32_MAX) fail(level, "more than 2^32-1 leaves");
    if (level > 0) checkReferences(level, bytes, above, items);
    return;
  }
  const uint64_t transformMask = (uint64_t{1} << transformBits(SymmetryGroup(group_))) - 1;
  std::vector<uint64_t> starts((bytes.size() + 63) / 64, 0);
  uint64_t nodes = 0;
  walkCompactNodes(
      bytes,
      [&](uint64_t at, const char* why) {
        fail(level, "node at byte " + std::to_string(at) + why);
      },
      [&](uint64_t at) {
        if (++nodes > UINT32_MAX) fail(level, "more than 2^32-1 nodes");
        starts[at >> 6] |= uint64_t{1} << (at & 63);
      },
      [&](uint64_t at, uint64_t value) {
        if ((value & transformMask) >= uint64_t(group_))
          fail(level, "node at byte " + std::to_string(at) + ": transform " +
                          std::to_string(value & transformMask) + " is not in the group");
      });
  if (nodes != items)
    fail(level, std::to_string(nodes) + " nodes, the table says " + std::to_string(items));
  if (nodes == 0) fail(level, "holds no node");
  if (level == 0 && nodes != 1) fail(level, "the root level must hold exactly one node");
  starts_ = std::move(starts);  // the references into this level must hit it
  if (level > 0) checkReferences(level, bytes, above, 0);
}

void CompactStructure::checkReferences(int level, std::span<const uint8_t> bytes,
                                       std::span<const uint8_t> above, uint64_t leaves) const {
  const bool childIsLeaf = level + 2 == depth_;
  const int transformBitCount = transformBits(SymmetryGroup(group_));
  const bool follows = above[compact::kLayoutByte] == compact::kLayoutFollows;
  walkCompactNodes(
      above, [&](uint64_t, const char*) {}, [](uint64_t) {},
      [&](uint64_t at, uint64_t value, int octant, int code) {
        const uint64_t position = value >> transformBitCount;
        // Named only when it fails (a string per reference was most of this walk's time). A
        // follows child's position is its sibling's end: named as such.
        const auto named = [&](const char* fault) {
          return "node at byte " + std::to_string(at) + ": " +
                 (follows && code == 3
                      ? "octant " + std::to_string(octant) + " follows its sibling to " +
                            (childIsLeaf ? "leaf " : "byte ") + std::to_string(position) + ", "
                      : std::string(childIsLeaf ? "leaf " : "reference ") +
                            std::to_string(position) + " is ") +
                 fault;
        };
        if (childIsLeaf && position >= leaves) fail(level - 1, named("out of range"));
        if (!childIsLeaf && (position >= uint64_t(starts_.size()) * 64 ||
                             !(starts_[position >> 6] >> (position & 63) & 1)))
          fail(level - 1, named("not the start of a node of the level below"));
      },
      bytes, childIsLeaf);
}

SymDag parseCompact(int depth, const std::vector<std::span<const uint8_t>>& levels,
                    const std::vector<uint64_t>& nodes, const std::string& name) {
  if (depth < kMinDepth || depth > kMaxDepth)
    fail(name, -1, 0, "depth " + std::to_string(depth) + " is out of range");
  const int count = depth - 1;
  if (int(levels.size()) != count || int(nodes.size()) != count)
    fail(name, -1, 0,
         "depth " + std::to_string(depth) + " needs " + std::to_string(count) + " levels");
  // A file's section table checks this (SvdagPrefix::checkEntry); a buffer has only its lengths.
  if (levels.back().size() % 8 != 0)
    fail(name, count - 1, count,
         "length " + std::to_string(levels.back().size()) + " is not a multiple of 8");
  // The prefixes first: a group byte that differs is named as such, before the nodes it would
  // misread.
  CompactStructure structure(depth, name);
  for (int l = 0; l + 1 < count; ++l) structure.checkPrefix(l, levels[l]);
  for (int l = 0; l < count; ++l)
    structure.checkLevel(l, levels[l], nodes[l],
                         l > 0 ? levels[l - 1] : std::span<const uint8_t>());
  return canonicalCompact(depth, levels, name);
}

SymDag canonicalCompact(int depth, const std::vector<std::span<const uint8_t>>& levels,
                        const std::string& name) {
  const int count = depth - 1;
  const int group = levels[0][3];
  const int tbits = transformBits(SymmetryGroup(group));
  const uint64_t transformMask = (uint64_t{1} << tbits) - 1;
  const std::span<const uint8_t> leafBytes = levels.back();
  std::vector<uint64_t> storedLeaves(leafBytes.size() / 8);
  for (size_t i = 0; i < storedLeaves.size(); ++i)
    storedLeaves[i] = loadLittle(&leafBytes[8 * i], 8);

  // Bottom-up in stored order: each level's nodes with their children as
  // indices into the level below's stored order. The structure is checked:
  // a fault here is this program's.
  const auto unchecked = [&](uint64_t, const char*) {
    throw Error(ErrorKind::Internal, name + ": compact levels decoded before they were checked");
  };
  // The file's layouts: 0 or 1 on every level (written before layout 2), or chosen per level.
  int layout = levels[0][compact::kLayoutByte];
  for (int l = 0; l + 1 < count; ++l)
    if (levels[size_t(l)][compact::kLayoutByte] != layout ||
        layout == compact::kLayoutWidthsInParentOrder)
      layout = compact::kLayoutPerLevel;
  std::vector<std::vector<ParsedNode>> parsed(count - 1);
  std::vector<std::vector<uint64_t>> starts(count - 1);  // each level's node offsets, ascending
  std::vector<NodeStarts> ordinals(count - 1);           // the same, to an offset's node
  for (int l = count - 2; l >= 0; --l) {
    const CompactLevelView view(levels[l]);
    const bool follows = view.follows();
    const NodeStarts& below = ordinals[l + 2 == count ? 0 : l + 1];
    int slot = 0;
    uint64_t node = 0, furthest = 0;  // the node's offset; its children's last stored index
    walkCompactNodes(
        levels[l], unchecked,
        [&](uint64_t at) {
          starts[l].push_back(at);
          ordinals[l].add(at);
          parsed[l].push_back({uint8_t(CompactLevelView::childMask(view.header(at))), {}});
          node = at;
          slot = 0;
        },
        [&](uint64_t, uint64_t value, int octant, int code) {
          const uint64_t reference = value >> tbits;
          // A search of the starts below was half of opening a compact file.
          const uint64_t child = l + 2 == count ? reference : below.ordinal(reference);
          // The writer's rule: code 3 exactly where the child is the node
          // after the earlier sibling's furthest into the level below.
          if (follows && code != 3 && slot > 0 && child == furthest + 1)
            fail(name, l, count,
                 "node at byte " + std::to_string(node) + ": octant " + std::to_string(octant) +
                     " has a reference where it follows its sibling (code 3 is canonical)");
          if (slot == 0 || child > furthest) furthest = child;
          parsed[l].back().kids[size_t(slot++)] = {uint32_t(child), uint8_t(value & transformMask)};
        },
        levels[l + 1], l + 2 == count);
    ordinals[l].finish();
  }

  // Canonical order, bottom-up: sort each level by content, children renamed.
  SymDag dag;
  dag.depth = depth;
  dag.group = SymmetryGroup(group);
  dag.rootTransform = levels[0][4];
  dag.interior.resize(count - 1);
  std::vector<uint32_t> canonicalOf(storedLeaves.size());
  // Each level's stored index of its k-th node in canonical order: a fault
  // the canonical check finds is named by the node's byte.
  std::vector<std::vector<uint32_t>> storedOf(count);
  {
    // Sorted as (value, stored index) pairs side by side: the order of a stable sort of the
    // indices, without a random read of the value per comparison.
    std::vector<std::pair<uint64_t, uint32_t>> sorted(storedLeaves.size());
    for (size_t i = 0; i < sorted.size(); ++i) sorted[i] = {storedLeaves[i], uint32_t(i)};
    std::sort(sorted.begin(), sorted.end());
    std::vector<uint32_t>& byMask = storedOf.back();
    byMask.resize(sorted.size());
    for (size_t k = 0; k < sorted.size(); ++k) byMask[k] = sorted[k].second;
    for (size_t k = 0; k < byMask.size(); ++k) {
      canonicalOf[byMask[k]] = uint32_t(k);
      dag.leaves.push_back(storedLeaves[byMask[k]]);
    }
  }
  for (int l = count - 2; l >= 0; --l) {
    std::vector<std::array<uint64_t, 9>> keys(parsed[l].size());
    for (size_t i = 0; i < parsed[l].size(); ++i) {
      const ParsedNode& p = parsed[l][i];
      keys[i][0] = p.mask;
      for (int s = 0, n = std::popcount(p.mask); s < n; ++s)
        keys[i][1 + s] = uint64_t(canonicalOf[p.kids[s].node]) << 8 | p.kids[s].transform;
    }
    // By the key's first two words packed (the mask, the first child), beside the stored index,
    // then the whole key and the index where those tie: a stable sort's order of the keys, with
    // the key itself read only on a tie (each of its reads a cache miss, 72 bytes apart).
    std::vector<std::pair<uint64_t, uint32_t>> sorted(keys.size());
    for (size_t i = 0; i < keys.size(); ++i)
      sorted[i] = {keys[i][0] << 56 | keys[i][1], uint32_t(i)};
    std::sort(sorted.begin(), sorted.end(), [&](const auto& a, const auto& b) {
      if (a.first != b.first) return a.first < b.first;
      const auto order = keys[a.second] <=> keys[b.second];
      return order != 0 ? order < 0 : a.second < b.second;
    });
    std::vector<uint32_t>& byKey = storedOf[size_t(l)];
    byKey.resize(keys.size());
    for (size_t k = 0; k < sorted.size(); ++k) byKey[k] = sorted[k].second;
    SymLevel& level = dag.interior[l];
    level.firstChild.push_back(0);
    const size_t belowCount = canonicalOf.size();
    canonicalOf.assign(keys.size(), 0);
    for (size_t k = 0; k < byKey.size(); ++k) canonicalOf[byKey[k]] = uint32_t(k);
    if (compact::onceInParentOrder(layout))
      checkOnceOrder(name, l, count, parsed[l], canonicalOf, belowCount,
                     l + 2 == count ? std::vector<uint64_t>() : starts[l + 1]);
    for (size_t k = 0; k < byKey.size(); ++k) {
      const auto& key = keys[byKey[k]];
      level.masks.push_back(uint8_t(key[0]));
      for (int s = 0, n = std::popcount(key[0]); s < n; ++s)
        level.children.push_back({uint32_t(key[1 + s] >> 8), uint8_t(key[1 + s] & 0xff)});
      level.firstChild.push_back(level.children.size());
    }
  }
  if (const SymmetryFault fault = symmetricMinimalityFault(dag)) {
    if (fault.level < 0) fail(name, -1, count, "not canonical: " + fault.what);
    const auto nodeAt = [&](uint64_t canonical) {
      const uint32_t stored = storedOf[size_t(fault.level)][canonical];
      return fault.leaf ? "leaf " + std::to_string(stored) + " (byte " +
                              std::to_string(8 * uint64_t(stored)) + ")"
                        : "node at byte " + std::to_string(starts[size_t(fault.level)][stored]);
    };
    // Sorted here, a node not after the one before it is equal to it.
    fail(name, fault.level, count,
         nodeAt(fault.node) + ": not canonical: " +
             (fault.unsorted
                  ? "equal to " + nodeAt(fault.node - 1) + " (a level holds no two equal nodes)"
                  : fault.what));
  }

  // What is left is the layout: the order of the nodes, the widths and the
  // codes. It is canonical exactly when the writer gives the same bytes.
  // From the leaves up: the first level that differs has the canonical levels below it.
  const CompactLevels again = encodeCompact(dag, layout);
  for (int l = count - 1; l >= 0; --l) {
    const std::span<const uint8_t> bytes = levels[l];
    const std::vector<uint8_t>& expected = again.levels[l];
    const auto [mine, theirs] =
        std::mismatch(bytes.begin(), bytes.end(), expected.begin(), expected.end());
    // The layout byte decides the widths before it: named first.
    const size_t at = compact::kLayoutByte;
    if (l + 1 < count && bytes[at] != expected[at])
      fail(name, l, count,
           "byte 5: layout " + std::to_string(bytes[at]) + ", but layout " +
               std::to_string(expected[at]) +
               " takes fewer reference bits (the canonical choice; ties go to 1)");
    if (mine != bytes.end() || theirs != expected.end())
      fail(name, l, count,
           "byte " + std::to_string(mine - bytes.begin()) +
               " differs from the canonical layout (nodes by reference count, least widths, "
               "shortest codes)");
  }
  return dag;
}

bool compactVoxelAt(const std::vector<std::span<const uint8_t>>& levels, int depth, uint32_t x,
                    uint32_t y, uint32_t z) {
  const int count = depth - 1;
  const int tbits = transformBits(SymmetryGroup(levels[0][3]));
  const std::vector<CompactLevelView> views = compactLevelViews(levels);
  int world = levels[0][4];  // the voxels are world(stored node)
  uint64_t at = 0;           // the node's byte offset in its level, or the leaf's index
  for (int l = 0; l + 1 < count; ++l) {
    const int b = depth - 1 - l;
    const int octant = int(x >> b & 1) | int(y >> b & 1) << 1 | int(z >> b & 1) << 2;
    const int stored = transformOctant(inverseTransform(world), octant);
    const uint32_t header = views[size_t(l)].header(at);
    if ((header >> (2 * stored) & 3) == 0) return false;
    const uint64_t value = views[size_t(l)].reference(at, header, stored);
    world = composeTransforms(world, int(value & ((uint64_t{1} << tbits) - 1)));
    at = value >> tbits;
  }
  const uint64_t mask = loadLittle(levels.back().data() + 8 * at, 8);
  const int bit = int(x & 1) | int(y & 1) << 1 | int(z & 1) << 2 | int(x >> 1 & 1) << 3 |
                  int(y >> 1 & 1) << 4 | int(z >> 1 & 1) << 5;
  return mask >> transformBrickBit(inverseTransform(world), bit) & 1;
}

std::shared_ptr<const Dag> expandReducedDag(const SymDag& dag, const std::string& name) {
  // About 48 bytes a plain node while it is expanded (pairs, words, order).
  // Half of the memory this process may use: a container's limit, not the host's.
  const MachineMemory memory = machineMemory();
  return std::make_shared<const Dag>(
      plainDagOf(dag, memory.bytes / 2 / 48, name, "half of " + memory.source));
}

uint64_t writeCompactSvdag(const std::string& path, const DagView& dag, SymmetryGroup group,
                           const WorldTransform& transform, const std::string& metadataJson,
                           WriteOptions write, int layout) {
  if (dag.interior.empty() || dag.interior[0].empty())
    throw Error(ErrorKind::Usage, path + ": refusing to write an empty DAG (no voxels)");
  if (const std::string fault = findMinimalityFault(dag); !fault.empty())
    throw Error(ErrorKind::Internal,
                path + ": refusing to write a DAG that is not minimal: " + fault);
  const CompactLevels compact = encodeCompact(symmetricDagOf(dag, group), layout);
  std::vector<LevelSource> levels;
  for (size_t l = 0; l < compact.levels.size(); ++l)
    levels.push_back({compact.levels[l], {}, compact.nodes[l]});
  write.symmetryGroup = groupSize(group);
  return writeSvdagLevels(path, dag.depth, levels, transform, countTree(dag).voxels, metadataJson,
                          write);
}

std::string compactEncodingKey(SymmetryGroup group) {
  return group == SymmetryGroup::Full ? "compact_full" : "compact_reflections";
}

std::string compactEncodingName(SymmetryGroup group) {
  return group == SymmetryGroup::Full ? "compact DAG, 48 transforms" : "compact DAG, 8 reflections";
}

std::vector<uint8_t> compactBuffer(const CompactLevels& levels) {
  std::vector<uint8_t> out;
  appendLittle(out, uint64_t(levels.depth), 8);
  for (size_t l = 0; l < levels.levels.size(); ++l) {
    appendLittle(out, levels.levels[l].size(), 8);
    appendLittle(out, levels.nodes[l], 8);
  }
  for (const auto& level : levels.levels) out.insert(out.end(), level.begin(), level.end());
  return out;
}

SymDag parseCompactBuffer(std::span<const uint8_t> bytes, const std::string& name) {
  if (bytes.size() < 8) fail(name, -1, 0, "shorter than its 8-byte depth");
  const uint64_t depth = loadLittle(bytes.data(), 8);
  if (depth < uint64_t(kMinDepth) || depth > uint64_t(kMaxDepth))
    fail(name, -1, 0, "depth " + std::to_string(depth) + " is out of range");
  const uint64_t count = depth - 1;
  if ((bytes.size() - 8) / 16 < count) fail(name, -1, 0, "the level table is cut short");
  uint64_t at = 8 + 16 * count;
  std::vector<std::span<const uint8_t>> levels;
  std::vector<uint64_t> nodes;
  for (uint64_t l = 0; l < count; ++l) {
    const uint64_t length = loadLittle(&bytes[8 + 16 * l], 8);
    if (length > bytes.size() - at)
      fail(name, int(l), int(count), "runs past the end of the buffer");
    levels.push_back(bytes.subspan(at, length));
    nodes.push_back(loadLittle(&bytes[16 + 16 * l], 8));
    at += length;
  }
  if (at != bytes.size())
    fail(name, -1, 0, std::to_string(bytes.size() - at) + " bytes after the last level");
  return parseCompact(int(depth), levels, nodes, name);
}

}  // namespace svodag
