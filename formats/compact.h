#pragma once
// The compact encoding of a symmetry-reduced DAG (docs/format.md, part II;
// docs/compact.md): the levels of a SymDag as bytes a tracer can walk in
// place. Each level below the root lists its nodes by how often the level
// above references them, most first, so the most used nodes get the
// shortest references; a reference is 1 to 64 bits, one of three widths the
// level declares, and carries the child's transform.
#include <array>
#include <cstdint>
#include <cstring>
#include <functional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "core/symmetry.h"
#include "formats/svdag.h"

namespace svodag {

namespace compact {
inline constexpr uint64_t kLevelPrefixBytes = 8;  // widths, group, root transform, layout, zeros
inline constexpr int kMaxReferenceBits = 64;
inline constexpr int kLayoutByte = 5;  // of the prefix
// A level's layout byte (docs/format.md, section 14). Layout 0: three
// widths (files written before layout 1, on every level). Layout 1: two
// widths and code 3 "follows". Layout 2: three widths, as 0, in a file whose
// once-referenced runs are in parent order (as under 1).
inline constexpr int kLayoutWidths = 0, kLayoutFollows = 1, kLayoutWidthsInParentOrder = 2;
// What an encoder writes (the `layout` arguments below): 0 or 1 on every
// level (the files written before layout 2), 2 on every level (not
// canonical: tests), or per level the one of 1 and 2 whose references take
// fewer bits (ties: 1): the writer's.
inline constexpr int kLayoutPerLevel = 3, kLayout = kLayoutPerLevel;
// Whether the once-referenced run of each level is in its parents' order.
inline bool onceInParentOrder(int layout) { return layout != kLayoutWidths; }
// A node's place as the encoder hands it to the level above: its position
// (leaf index or byte offset) and, from bit 56, its size (1 for a leaf, its
// bytes for an interior node): a child follows its sibling when its position
// is the sibling's position plus that size.
inline constexpr int kSizeShift = 56;
inline uint64_t place(uint64_t position, uint64_t size) { return position | size << kSizeShift; }
inline uint64_t placePosition(uint64_t place) { return place & ((uint64_t{1} << kSizeShift) - 1); }
inline uint64_t placeEnd(uint64_t place) { return placePosition(place) + (place >> kSizeShift); }
}  // namespace compact

// The levels as bytes, root first; the last is the leaf level.
struct CompactLevels {
  int depth = 0;
  std::vector<std::vector<uint8_t>> levels;
  std::vector<uint64_t> nodes;  // per level
  uint64_t bytes() const;
};

// One compact interior level read in place (section 14), for a tracer: a
// node is named by its byte offset after the prefix. Reads past the end of
// the bytes give zero bits (a mapped file rewritten under the reader must
// give a wrong picture, never a fault); the bytes are validated first.
// `below` is the level below (its section: interior with its prefix, or
// the leaves), which a layout-1 level's "follows" children are found in;
// without it their positions are 0.
class CompactLevelView {
 public:
  CompactLevelView() = default;
  explicit CompactLevelView(std::span<const uint8_t> level, std::span<const uint8_t> below = {},
                            bool belowIsLeaves = false)
      : base_(level.data() + compact::kLevelPrefixBytes),
        size_(level.size() - compact::kLevelPrefixBytes),
        group_(level[3]),
        rootTransform_(level[4]),
        follows_(level[compact::kLayoutByte] == compact::kLayoutFollows),
        transformBits_(level[3] == 8 ? 3 : 6) {
    const std::array<uint8_t, 4> width = {0, level[0], level[1],
                                          follows_ ? uint8_t(transformBits_) : level[2]};
    fillOffsets(width, offsetsOf_);
    for (int code = 1; code < 4; ++code) {
      width_[code] = width[code];
      valueMask_[code] = width[code] >= 64 ? ~uint64_t{0} : (uint64_t{1} << width[code]) - 1;
      straddles_ = straddles_ || width[code] > 57;
    }
    if (!follows_) return;
    followsCode_ = 3;
    belowLeaves_ = belowIsLeaves;
    if (belowIsLeaves) {
      belowSize_ = below.size() / 8;
    } else if (below.size() >= compact::kLevelPrefixBytes) {
      belowBase_ = below.data() + compact::kLevelPrefixBytes;
      belowSize_ = below.size() - compact::kLevelPrefixBytes;
      const bool belowFollows = below[compact::kLayoutByte] == compact::kLayoutFollows;
      fillOffsets({0, below[0], below[1], belowFollows ? uint8_t(transformBits_) : below[2]},
                  belowOffsetsOf_);
    }
  }
  uint64_t size() const { return size_; }  // bytes of nodes
  int group() const { return group_; }
  int rootTransform() const { return rootTransform_; }
  bool follows() const { return follows_; }  // layout 1
  int width(int code) const { return width_[code]; }

  // The node's 16-bit header: two bits of code per octant.
  uint32_t header(uint64_t node) const {
    if (node + 2 > size_) return 0;
    return uint32_t(base_[node]) | uint32_t(base_[node + 1]) << 8;
  }
  // The octants with a child.
  static uint32_t childMask(uint32_t header) {
    return kOctantsOfByte[header & 0xff] | uint32_t(kOctantsOfByte[header >> 8 & 0xff]) << 4;
  }
  // Octant `octant`'s reference (position << B | transform), for a set
  // octant; a follows child's position found through its siblings.
  uint64_t reference(uint64_t node, uint32_t header, int octant) const {
    const uint64_t value = stored(node, header, octant);
    if (follows(header, octant)) [[unlikely]] {
      uint64_t note = 0;
      return value | followsPosition(node, header, octant, note) << transformBits_;
    }
    return value;
  }
  // Whether octant `octant`'s child follows (code 3 in a layout-1 level).
  bool follows(uint32_t header, int octant) const {
    return int(header >> (2 * octant) & 3) == followsCode_;
  }
  // The bits octant `octant`'s code stores (a follows child: its transform alone).
  uint64_t stored(uint64_t node, uint32_t header, int octant) const {
    return bitsAt(8 * node + 16 + offsetOf(offsetsOf_, header, octant),
                  int(header >> (2 * octant) & 3));
  }
  // A follows child's position: the end of the earlier sibling's child that
  // lies furthest into the level below. `note` (below kNoteLimit; 0: none)
  // carries what an earlier call resolved for this node, and this call's
  // on to the next: a walk that takes several follows children of one node
  // in octant order reads each sibling's position and size once, not once
  // per later sibling.
  static constexpr uint64_t kNoteLimit = uint64_t{1} << 40;
  uint64_t followsPosition(uint64_t node, uint32_t header, int octant, uint64_t& note) const {
    // The note: the last follows child resolved, position << 4 | octant << 1
    // | 1; its position is the furthest of the children up to its octant.
    int from = 0;
    uint64_t furthest = 0;
    if ((note & 1) && int(note >> 1 & 7) < octant)
      from = int(note >> 1 & 7) + 1, furthest = note >> 4;
    bool any = from > 0;
    uint64_t bit = 8 * node + 16 + offsetOf(offsetsOf_, header, from);
    for (int o = from; o < octant; ++o) {
      const int code = int(header >> (2 * o) & 3);
      if (code == followsCode_) {
        // Past every earlier child: it is the furthest now.
        furthest = any ? furthest + belowBytes(furthest) : 0;  // none: refused by the validator
        any = true;
      } else if (code != 0) {
        const uint64_t position = bitsAt(bit, code) >> transformBits_;
        if (!any || position > furthest) furthest = position;
        any = true;
      }
      bit += width_[code];
    }
    const uint64_t position = any ? furthest + belowBytes(furthest) : 0;
    note = position < (kNoteLimit >> 4) ? position << 4 | uint64_t(octant) << 1 | 1 : 0;
    return position;
  }

 private:
  // Per header byte (4 octants' codes), the bit offsets of their references
  // from the byte's first: field p (9 bits from bit 9p, p = 0..4) holds the
  // widths of codes 0..p-1. The lookup depends on the header alone, not on
  // the octant the walk takes, so it is done before the octant is known; the
  // octant only picks a field (the bits before a code were two lookups of
  // the header masked to the codes before it).
  using ByteOffsets = std::array<uint64_t, 256>;
  static void fillOffsets(const std::array<uint8_t, 4>& width, ByteOffsets& out) {
    for (int b = 0; b < 256; ++b) {
      uint64_t bits = 0, fields = 0;
      for (int p = 0; p < 4; ++p) fields |= (bits += width[b >> (2 * p) & 3]) << (9 * (p + 1));
      out[size_t(b)] = fields;
    }
  }
  // The bits of the references before octant `octant`'s (0..8; 8: all).
  static uint64_t offsetOf(const ByteOffsets& offsets, uint32_t header, int octant) {
    const int low = octant < 4 ? octant : 4, high = octant < 4 ? 0 : octant - 4;
    return (offsets[header & 0xff] >> (9 * low) & 511) +
           (offsets[header >> 8 & 0xff] >> (9 * high) & 511);
  }
  // The `code`'s bits from bit `bit` of the nodes.
  uint64_t bitsAt(uint64_t bit, int code) const {
    const uint64_t at = bit / 8, shift = bit % 8;
    uint64_t value = 0;
    if (at + 9 <= size_) [[likely]] {
      std::memcpy(&value, base_ + at, 8);
      value >>= shift;
      // Only widths over 57 bits reach a ninth byte.
      // (shift 0: the eight bytes hold all 64 bits, and a shift by 64 is undefined)
      if (straddles_ && shift != 0 && shift + width_[code] > 64)
        value |= uint64_t(base_[at + 8]) << (64 - shift);
    } else {
      for (uint64_t i = 0; i < 9 && at + i < size_; ++i) {
        const int64_t to = int64_t(8 * i) - int64_t(shift);  // where the byte's bit 0 lands
        if (to < 0)
          value |= uint64_t(base_[at + i]) >> -to;
        else if (to < 64)
          value |= uint64_t(base_[at + i]) << to;
      }
    }
    return value & valueMask_[code];
  }
  // The size of the node of the level below at `position` (a leaf: 1).
  uint64_t belowBytes(uint64_t position) const {
    if (belowLeaves_) return 1;
    const uint32_t h = position + 2 <= belowSize_ ? uint32_t(belowBase_[position]) |
                                                        uint32_t(belowBase_[position + 1]) << 8
                                                  : 0;
    return (16 + offsetOf(belowOffsetsOf_, h, 8) + 7) / 8;
  }
  // The 4 octants of a header byte that hold a child.
  static constexpr std::array<uint8_t, 256> kOctantsOfByte = [] {
    std::array<uint8_t, 256> table{};
    for (int b = 0; b < 256; ++b)
      for (int o = 0; o < 4; ++o) table[b] |= uint8_t((b >> (2 * o) & 3) != 0) << o;
    return table;
  }();
  const uint8_t* base_ = nullptr;
  uint64_t size_ = 0;
  int group_ = 0, rootTransform_ = 0;
  bool follows_ = false;
  int transformBits_ = 6;
  int followsCode_ = 4;     // 3 in layout 1; no code is 4
  bool straddles_ = false;  // a reference may reach a ninth byte
  ByteOffsets offsetsOf_{};
  std::array<uint8_t, 4> width_{};
  std::array<uint64_t, 4> valueMask_{};
  // The level below, for follows children.
  const uint8_t* belowBase_ = nullptr;
  uint64_t belowSize_ = 0;  // bytes of nodes, or leaves
  bool belowLeaves_ = false;
  ByteOffsets belowOffsetsOf_{};
};

// Views of every interior level of `levels` (root first, leaves last), each
// with the level below.
std::vector<CompactLevelView> compactLevelViews(
    const std::vector<std::span<const uint8_t>>& levels);

// Deterministic: the same SymDag gives the same bytes. `layout`: the
// writer's (per level), or 0 or 1 for the bytes of files written before.
CompactLevels encodeCompact(const SymDag& dag, int layout = compact::kLayout);

// encodeCompact one level at a time (the out-of-core build, bottom up, one
// level behind the reduction). The stored order of a level below the root:
// its `nodes` by the number of references `above` makes to each, most
// first, ties by canonical index; outside layout 0 the run referenced once by
// the parent's canonical index, then octant (`aboveByRank`: canonical index
// of above -> its node in `above`; empty: above is in canonical order).
std::vector<uint32_t> compactStoredOrder(uint64_t nodes, const SymLevel& above,
                                         int layout = compact::kLayout,
                                         std::span<const uint32_t> aboveByRank = {});
// An interior level's bytes, prefix first, its nodes in `order`, handed to
// `write` in pieces of about a MiB; `placeOf[i]`: the place (compact::place)
// of canonical node i of the level below. Returns each node's place, by
// canonical index. `threads`: encode runs of nodes on that many threads at
// once; the bytes are the same for every count.
using ByteSink = std::function<void(std::span<const uint8_t>)>;
std::vector<uint64_t> encodeCompactLevel(const SymLevel& level, SymmetryGroup group,
                                         uint8_t rootTransform, std::span<const uint32_t> order,
                                         std::span<const uint64_t> placeOf, const ByteSink& write,
                                         int layout = compact::kLayout, int threads = 1);

// encodeCompactLevel in pieces, for a level encoded from records on disk
// (the stage's spilling path, pipeline/compact_stage.h): the bits a
// reference value (reference << B | transform) needs; the widths from how
// many values that do not follow need 1..64 bits; the level's prefix; one
// node appended, `places` its children's in octant order (compact::place).
int compactReferenceBits(uint64_t value);
// A level's layout byte and widths under the file's `layout`: `all`, how
// many of its references need 1..64 bits; `stored`, how many of those that
// do not follow (compactChildFollows under layout 1) do.
struct CompactCoding {
  int layout = compact::kLayoutWidths;
  std::array<uint8_t, 3> widths{};
};
CompactCoding compactLevelCoding(const std::array<uint64_t, 65>& all,
                                 const std::array<uint64_t, 65>& stored, SymmetryGroup group,
                                 int layout = compact::kLayout);
// Whether child s of a node (its children's places in octant order)
// follows: its position is the end of the earlier child furthest into the
// level below. `layout`: the level's layout byte.
inline bool compactChildFollows(int layout, const uint64_t* places, int s) {
  if (layout != compact::kLayoutFollows || s == 0) return false;
  int furthest = 0;
  for (int k = 1; k < s; ++k)
    if (compact::placePosition(places[k]) > compact::placePosition(places[furthest])) furthest = k;
  return compact::placePosition(places[s]) == compact::placeEnd(places[furthest]);
}
std::vector<uint8_t> compactLevelPrefix(const CompactCoding& coding, SymmetryGroup group,
                                        uint8_t rootTransform);
void appendCompactNode(std::vector<uint8_t>& bytes, const CompactCoding& coding,
                       SymmetryGroup group, uint8_t mask, const uint64_t* places,
                       const uint8_t* transforms);

// The one owner of the compact levels' structure (section 14), checked
// root first, one level at a time, as SvdagPrefix reads a file's prefix:
// each interior level's 8-byte prefix, then its nodes (cut short, empty,
// transforms in the group, the count the table gives), then the
// references of the level above into it. Faults are Error (Format)
// "<name>: level L: fault" ("leaf level L" for the last).
class CompactStructure {
 public:
  CompactStructure() = default;
  CompactStructure(int depth, std::string name) : depth_(depth), name_(std::move(name)) {}
  // Interior level `level`'s prefix; level 0's sets the group, which every level must repeat.
  void checkPrefix(int level, std::span<const uint8_t> bytes);
  // Level `level` (its prefix checked), `items` its node or leaf count by
  // the table; `above` is level level-1, checked before (empty for the root).
  void checkLevel(int level, std::span<const uint8_t> bytes, uint64_t items,
                  std::span<const uint8_t> above);
  int group() const { return group_; }

 private:
  [[noreturn]] void fail(int level, const std::string& fault) const;
  void checkReferences(int level, std::span<const uint8_t> bytes, std::span<const uint8_t> above,
                       uint64_t leaves) const;
  int depth_ = 0;
  std::string name_;
  int group_ = 0, layout_ = 0;
  // Bit i set when byte i of the last interior level checked starts a node.
  std::vector<uint64_t> starts_;
};

// Validates every byte: the structure (CompactStructure), then
// canonicalCompact. Throws Error (Format) "<name>: level L: fault".
SymDag parseCompact(int depth, const std::vector<std::span<const uint8_t>>& levels,
                    const std::vector<uint64_t>& nodes, const std::string& name);
// The canonical check alone, for levels whose structure CompactStructure
// passed (SvdagPrefix::checkWhole): the SymDag canonical under its group,
// and the bytes exactly those encodeCompact gives for it.
SymDag canonicalCompact(int depth, const std::vector<std::span<const uint8_t>>& levels,
                        const std::string& name);

// A standalone buffer (for `svodag stats`): u8 depth, 7 zero bytes, u64
// length and u64 node count per level, then the levels.
std::vector<uint8_t> compactBuffer(const CompactLevels& levels);
SymDag parseCompactBuffer(std::span<const uint8_t> bytes, const std::string& name);

// Whether voxel (x, y, z) is set, read from the levels in place, without
// decoding them: the walk a tracer makes, composing the transforms along the
// path (docs/format.md, section 15). Assumes levels parseCompact accepted.
bool compactVoxelAt(const std::vector<std::span<const uint8_t>>& levels, int depth, uint32_t x,
                    uint32_t y, uint32_t z);

// The plain DAG of a valid reduced DAG (a version-2 file's, parseSvdag):
// Error (Usage) when it would take more than half of the memory.
std::shared_ptr<const Dag> expandReducedDag(const SymDag& dag, const std::string& name);

// Writes `dag` (canonical, not empty) as a version-2 .svdag of compact levels
// under `group`, atomically; the metadata as writeSvdag takes it. Returns the
// header checksum.
// `layout`: the writer's, or 0 for the bytes of files written before layout 1 (tests).
uint64_t writeCompactSvdag(const std::string& path, const DagView& dag, SymmetryGroup group,
                           const WorldTransform& transform, const std::string& metadataJson,
                           WriteOptions write = {}, int layout = compact::kLayout);

// `svodag stats` rows: "compact_reflections" / "compact DAG, 8 reflections",
// "compact_full" / "compact DAG, 48 transforms".
std::string compactEncodingKey(SymmetryGroup group);
std::string compactEncodingName(SymmetryGroup group);

}  // namespace svodag
