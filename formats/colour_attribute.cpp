#include "formats/colour_attribute.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "core/error.h"
#include "core/little_endian.h"
#include "formats/compact_walk.h"

namespace svodag {

using namespace colourfile;

namespace {

// Bits, least significant first in each byte (the compact levels' order),
// gathered in a word and stored 4 bytes at a time into `out` (grown ahead
// in large steps, trimmed to the bytes written by drain and finish).
class BitWriter {
 public:
  explicit BitWriter(std::vector<uint8_t>& out) : out_(out), size_(out.size()) {}
  // Hands every byte stored so far to `sink` (up to 3 whole bytes may stay
  // in the word: they come with the next piece).
  void drain(const std::function<void(std::span<const uint8_t>)>& sink) {
    sink(std::span<const uint8_t>(out_.data(), size_));
    size_ = 0;
  }
  void put(uint64_t value, int width) {
    if (width > 32) {
      putNarrow(value & 0xffffffffu, 32);
      putNarrow(value >> 32, width - 32);
    } else {
      putNarrow(value, width);
    }
  }
  // At most 32 bits.
  [[gnu::always_inline]] void putNarrow(uint64_t value, int width) {
    pending_ |= (value & ((uint64_t{1} << width) - 1)) << used_;
    used_ += width;
    if (used_ >= 32) {
      if (out_.size() < size_ + 4) out_.resize(std::max<size_t>(2 * out_.size(), size_ + 4096));
      const uint32_t word = uint32_t(pending_);
      std::memcpy(out_.data() + size_, &word, 4);
      size_ += 4;
      pending_ >>= 32;
      used_ -= 32;
    }
  }
  // `count` values of one width (at most 32 bits), valueOf(i) for each: the
  // coder's hot path, with the word held in registers meanwhile.
  template <class ValueOf>
  [[gnu::always_inline]] void putEach(size_t count, int width, ValueOf&& valueOf) {
    const size_t most = size_ + (count * size_t(width) + 31) / 32 * 4 + 4;
    if (out_.size() < most) out_.resize(std::max<size_t>(2 * out_.size(), most + 4096));
    uint8_t* to = out_.data() + size_;
    uint64_t pending = pending_;
    int used = used_;
    const uint64_t mask = (uint64_t{1} << width) - 1;
    for (size_t i = 0; i < count; ++i) {
      pending |= (uint64_t(valueOf(i)) & mask) << used;
      used += width;
      if (used >= 32) {
        const uint32_t word = uint32_t(pending);
        std::memcpy(to, &word, 4);
        to += 4;
        pending >>= 32;
        used -= 32;
      }
    }
    size_ = size_t(to - out_.data());
    pending_ = pending;
    used_ = used;
  }
  // The bytes still in the word, the last one's unused bits zero; `out`
  // holds exactly the bytes not yet drained.
  void finish() {
    out_.resize(size_);
    for (; used_ > 0; used_ -= 8, pending_ >>= 8) out_.push_back(uint8_t(pending_));
    size_ = out_.size();
    pending_ = 0;
    used_ = 0;
  }

 private:
  std::vector<uint8_t>& out_;
  size_t size_;           // the bytes of `out_` stored
  uint64_t pending_ = 0;  // bits not yet stored
  int used_ = 0;          // how many (under 32 between calls)
};

// `width` (<= 64) bits from bit `bit` of `bytes`. Bits past the end read as
// zero: the lookups read the mapping in place, which a file rewritten after
// validation changes under them (the owner's throwIfChanged voids the result).
uint64_t readBits(std::span<const uint8_t> bytes, uint64_t bit, int width) {
  const uint64_t bits = uint64_t(bytes.size()) * 8;
  if (uint64_t(width) > bits || bit > bits - uint64_t(width)) return 0;
  if (width <= 56 && (bit >> 3) + 8 <= bytes.size()) {
    uint64_t word;
    std::memcpy(&word, bytes.data() + (bit >> 3), 8);
    return word >> (bit & 7) & ((uint64_t{1} << width) - 1);
  }
  uint64_t value = 0;
  int got = 0;
  while (got < width) {
    const int used = int(bit & 7);
    const int take = std::min(width - got, 8 - used);
    value |= uint64_t(bytes[bit >> 3] >> used & ((1u << take) - 1)) << got;
    got += take;
    bit += uint64_t(take);
  }
  return value;
}

uint64_t readU64(std::span<const uint8_t> bytes, uint64_t at) {
  return loadLittle(bytes.data() + at, 8);
}
uint32_t readU32(std::span<const uint8_t> bytes, uint64_t at) {
  return uint32_t(loadLittle(bytes.data() + at, 4));
}

int stepOf(int maxError) { return 2 * maxError + 1; }

// std::popcount inline: without -mpopcnt (the x86-64 baseline) it is a
// call into libgcc, a tenth of the count sections' time.
inline int bitCount(uint64_t x) {
  x -= x >> 1 & 0x5555555555555555ULL;
  x = (x & 0x3333333333333333ULL) + (x >> 2 & 0x3333333333333333ULL);
  x = (x + (x >> 4)) & 0x0f0f0f0f0f0f0f0fULL;
  return int(x * 0x0101010101010101ULL >> 56);
}

// The non-empty octants (bytes) of a brick mask.
uint64_t occupiedOctants(uint64_t mask) {
  mask |= mask >> 4;
  mask |= mask >> 2;
  mask |= mask >> 1;
  return uint64_t(bitCount(mask & 0x0101010101010101ULL));
}

// The rank inside a brick (the instance's mask) of the cell of octant
// `octant` (down = 1) or of its voxel `voxel` (down = 2), after `index` cells
// before the brick; nullopt when it is empty.
std::optional<uint64_t> rankInBrick(uint64_t mask, int down, int octant, int voxel,
                                    uint64_t index) {
  if ((mask >> (8 * octant) & 0xff) == 0) return std::nullopt;
  if (down == 1) {
    for (int o = 0; o < octant; ++o) index += (mask >> (8 * o) & 0xff) != 0;
    return index;
  }
  const int bit = 8 * octant + voxel;
  if (!(mask >> bit & 1)) return std::nullopt;
  return index + uint64_t(std::popcount(mask & ((uint64_t{1} << bit) - 1)));
}

// One block's coding: per channel the least value and the width of the
// quantised residuals (v - base) / step.
struct BlockCode {
  std::array<uint8_t, 3> base{};
  std::array<int, 3> width{};
};

// A block's least and greatest value per channel.
struct BlockRange {
  std::array<uint8_t, 3> lo{255, 255, 255};
  std::array<uint8_t, 3> hi{0, 0, 0};
  void add(const BlockRange& o) {
    for (size_t c = 0; c < 3; ++c) {
      lo[c] = std::min(lo[c], o.lo[c]);
      hi[c] = std::max(hi[c], o.hi[c]);
    }
  }
};

BlockRange rangeOf(std::span<const Srgb8> values) {
  BlockRange r;
  size_t at = 0;
#if defined(__SSE2__)
  // 16 values (48 bytes) at a time: loads at bytes 0, 15, 30 and 33 (the
  // last shifted down from 32) put 5 whole triples in lanes 0..14 each, so
  // lane j holds channel j % 3; then the triples fold into lanes 0..2.
  static_assert(sizeof(Srgb8) == 3);
  if (values.size() >= 16) {
    const auto* bytes = reinterpret_cast<const uint8_t*>(values.data());
    __m128i lo = _mm_set1_epi8(char(0xff)), hi = _mm_setzero_si128();
    for (; at + 16 <= values.size(); at += 16) {
      const uint8_t* p = bytes + 3 * at;
      const __m128i a = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p));
      const __m128i b = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p + 15));
      const __m128i c = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p + 30));
      const __m128i d =
          _mm_srli_si128(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p + 32)), 1);
      lo = _mm_min_epu8(lo, _mm_min_epu8(_mm_min_epu8(a, b), _mm_min_epu8(c, d)));
      hi = _mm_max_epu8(hi, _mm_max_epu8(_mm_max_epu8(a, b), _mm_max_epu8(c, d)));
    }
    // Lanes 0..2 over lanes 0..14 (lane 15 never reaches them): j, j+3,
    // then j+6 and j+9 with them, then j+12.
    const __m128i lo3 = _mm_min_epu8(lo, _mm_srli_si128(lo, 3));
    lo = _mm_min_epu8(_mm_min_epu8(lo3, _mm_srli_si128(lo3, 6)), _mm_srli_si128(lo, 12));
    const __m128i hi3 = _mm_max_epu8(hi, _mm_srli_si128(hi, 3));
    hi = _mm_max_epu8(_mm_max_epu8(hi3, _mm_srli_si128(hi3, 6)), _mm_srli_si128(hi, 12));
    alignas(16) uint8_t l[16], h[16];
    _mm_store_si128(reinterpret_cast<__m128i*>(l), lo);
    _mm_store_si128(reinterpret_cast<__m128i*>(h), hi);
    for (size_t c = 0; c < 3; ++c) r.lo[c] = l[c], r.hi[c] = h[c];
  }
#endif
  for (; at < values.size(); ++at)
    for (size_t c = 0; c < 3; ++c) {
      r.lo[c] = std::min(r.lo[c], values[at][c]);
      r.hi[c] = std::max(r.hi[c], values[at][c]);
    }
  return r;
}

// A block's coding for one step, from tables over a channel's range
// hi - lo: the residuals' width, how far below lo the grid starts (before
// the clamp at 0), and a residual's quantised value (no division per value).
struct BlockCoder {
  explicit BlockCoder(int step) {
    for (int range = 0; range < 256; ++range) {
      const int levels = range / step + 1;
      width[size_t(range)] = uint8_t(std::bit_width(unsigned(levels - 1)));
      // The grid of steps centred on [lo, hi] (bounded error): the values sit
      // mid-step, not all at its bottom, so a flat block decodes to its middle.
      below[size_t(range)] = uint8_t((levels * step - 1 - range) / 2);
      quantised[size_t(range)] = uint8_t(range / step);
    }
  }
  BlockCode code(const BlockRange& range) const {
    BlockCode code;
    for (size_t c = 0; c < 3; ++c) {
      const uint8_t lo = range.lo[c], d = uint8_t(range.hi[c] - lo);
      code.base[c] = uint8_t(lo - std::min(lo, below[d]));
      code.width[c] = width[d];
    }
    return code;
  }
  std::array<uint8_t, 256> width{}, below{}, quantised{};
};

uint64_t blockBits(const BlockCode& code, uint64_t values) {
  return kBlockHeaderBits + values * uint64_t(code.width[0] + code.width[1] + code.width[2]);
}

uint8_t decodeChannel(int base, uint64_t q, int maxError) {
  return uint8_t(std::min<uint64_t>(
      255, uint64_t(base) + q * uint64_t(stepOf(maxError)) + uint64_t(maxError)));
}

// Fills `buffer` from the source until it is full or the source ends.
size_t fill(const ColourValueSource& source, std::span<Srgb8> buffer) {
  size_t got = 0;
  while (got < buffer.size()) {
    const size_t n = source.next(buffer.subspan(got));
    if (n == 0) break;
    got += n;
  }
  return got;
}

constexpr size_t kChunk = size_t{1} << 16;  // values read at a time: a multiple of every block

[[noreturn]] void fail(const std::string& name, const std::string& where,
                       const std::string& fault) {
  throw Error(ErrorKind::Format, name + ": " + where + ": " + fault);
}

uint64_t groupsOf(uint64_t values, int blockLog2) {
  const uint64_t blocks = (values + (uint64_t{1} << blockLog2) - 1) >> blockLog2;
  return (blocks + kBlocksPerGroup - 1) / kBlocksPerGroup;
}

}  // namespace

CellCounts countCells(const DagView& dag) {
  CellCounts out;
  out.depth = dag.depth;
  const int depth = dag.depth;
  const int brickLevel = depth - 2;
  out.perLevel.resize(size_t(brickLevel));
  // below[k - (l+1)]: per node of level l+1 (indexed by reference), the cells of level k.
  // Bricks: levels depth-2 (1), depth-1 (octants), depth (voxels).
  std::vector<std::vector<uint64_t>> below(3);
  for (uint64_t mask : dag.leaves) {
    below[0].push_back(1);
    below[1].push_back(occupiedOctants(mask));
    below[2].push_back(uint64_t(std::popcount(mask)));
  }
  for (int l = brickLevel - 1; l >= 0; --l) {
    const auto words = dag.interior[size_t(l)];
    const int n = depth - l + 1;  // levels l .. depth
    std::vector<std::vector<uint64_t>> here(static_cast<size_t>(n),
                                            std::vector<uint64_t>(words.size(), 0));
    std::vector<uint64_t>& stored = out.perLevel[size_t(l)];
    for (size_t at = 0; at < words.size();) {
      const uint32_t mask = childMaskOf(words[at]);
      const int children = std::popcount(mask);
      std::vector<uint64_t> sums(size_t(n), 0);
      sums[0] = 1;
      for (int c = 0; c < children; ++c) {
        const uint32_t ref = words[at + 1 + size_t(c)];
        for (int k = 1; k < n; ++k) sums[size_t(k)] += below[size_t(k - 1)][ref];
      }
      // Indexed by word offset for the level above; stored per node.
      for (int k = 0; k < n; ++k) here[size_t(k)][at] = sums[size_t(k)];
      if (l > 0)
        for (int k = 2; k < n; ++k) stored.push_back(sums[size_t(k)]);
      at += 1 + size_t(children);
    }
    if (l == 0)
      for (int k = 0; k < n; ++k)
        out.totals.push_back(here[size_t(k)].empty() ? 0 : here[size_t(k)][0]);
    below = std::move(here);
  }
  return out;
}

CellCounts countCompactCells(int depth, const std::vector<std::span<const uint8_t>>& levels) {
  CellCounts out;
  out.depth = depth;
  const int brickLevel = depth - 2;
  out.perLevel.resize(size_t(brickLevel));
  const int tbits = transformBits(SymmetryGroup(levels[0][3]));
  // below[k - (l+1)]: per node of level l+1 in stored order, the cells of level k.
  std::vector<std::vector<uint64_t>> below(3);
  const std::span<const uint8_t> leaves = levels[size_t(brickLevel)];
  for (size_t at = 0; at + 8 <= leaves.size(); at += 8) {
    const uint64_t mask = readU64(leaves, at);
    below[0].push_back(1);
    below[1].push_back(occupiedOctants(mask));
    below[2].push_back(uint64_t(std::popcount(mask)));
  }
  // Of the level below, when interior: bit b set when its byte b starts a
  // node, and per 64 bytes the starts before (a reference's offset to its index).
  std::vector<uint64_t> starts, startsBefore;
  const auto fault = [](uint64_t at, const char* why) {
    throw Error(ErrorKind::Internal,
                "compact colour counts: node at byte " + std::to_string(at) + why);
  };
  for (int l = brickLevel - 1; l >= 0; --l) {
    const std::span<const uint8_t> level = levels[size_t(l)];
    const bool childIsLeaf = l + 1 == brickLevel;
    // Bytes rewritten in place since their check (the mapping shows the new ones) may name a
    // child or node past the arrays: skipped, and the open's check of the mapping says why.
    const auto childIndex = [&](uint64_t position) {
      if (childIsLeaf) return position;
      if ((position >> 6) >= starts.size()) return ~uint64_t{0};
      return startsBefore[position >> 6] +
             uint64_t(
                 std::popcount(starts[position >> 6] & ((uint64_t{1} << (position & 63)) - 1)));
    };
    std::vector<uint64_t> here0, levelStarts((level.size() - compact::kLevelPrefixBytes + 63) / 64);
    walkCompactNodes(
        level, fault,
        [&](uint64_t at) {
          levelStarts[at >> 6] |= uint64_t{1} << (at & 63);
          here0.push_back(1);
        },
        [](uint64_t, uint64_t) {});
    const int n = depth - l + 1;  // levels l .. depth
    std::vector<std::vector<uint64_t>> here(static_cast<size_t>(n),
                                            std::vector<uint64_t>(here0.size(), 0));
    here[0] = std::move(here0);
    uint64_t node = ~uint64_t{0};
    walkCompactNodes(
        level, fault, [&](uint64_t) { ++node; },
        [&](uint64_t, uint64_t value) {
          const uint64_t child = childIndex(value >> tbits);
          if (node >= here[0].size() || child >= below[0].size()) return;
          for (int k = 1; k < n; ++k) here[size_t(k)][node] += below[size_t(k - 1)][child];
        },
        levels[size_t(l) + 1], childIsLeaf);
    if (l > 0)
      for (uint64_t i = 0; i < here[0].size(); ++i)
        for (int k = 2; k < n; ++k) out.perLevel[size_t(l)].push_back(here[size_t(k)][i]);
    if (l == 0)
      for (int k = 0; k < n; ++k) out.totals.push_back(here[size_t(k)][0]);
    below = std::move(here);
    starts = std::move(levelStarts);
    startsBefore.assign(starts.size() + 1, 0);
    for (size_t w = 0; w < starts.size(); ++w)
      startsBefore[w + 1] = startsBefore[w] + uint64_t(std::popcount(starts[w]));
  }
  return out;
}

std::vector<uint8_t> encodeCounts(const CellCounts& counts, int level) {
  const int n = counts.countedLevels(level);
  const std::vector<uint64_t>& values = counts.perLevel[size_t(level)];
  std::vector<uint8_t> widths(size_t(n), 1);
  for (size_t i = 0; i < values.size(); ++i)
    widths[i % size_t(n)] =
        std::max<uint8_t>(widths[i % size_t(n)], uint8_t(std::bit_width(values[i])));
  std::vector<uint8_t> out(8 + (size_t(n) + 7) / 8 * 8, 0);
  const uint32_t first = uint32_t(level + 2), levels = uint32_t(n);
  std::memcpy(out.data(), &first, 4);
  std::memcpy(out.data() + 4, &levels, 4);
  std::copy(widths.begin(), widths.end(), out.begin() + 8);
  BitWriter bits(out);
  for (size_t i = 0; i < values.size(); ++i) bits.put(values[i], widths[i % size_t(n)]);
  bits.finish();
  return out;
}

namespace {

// The count sections made bottom-up in their final widths, over either
// layout: `dag` walks a level's nodes in stored order (node(position),
// then child(position of the child on the level below) for each child) and
// says of a node on the level below how many children it has (interior) or
// what its mask is (the bricks); `positions(l)` bounds level l's positions.
template <class Dag>
CountSections countSectionsOf(int depth, const Dag& dag,
                              const std::function<void(int)>& doneWithLevel) {
  const int brickLevel = depth - 2;
  CountSections out;
  out.sections.resize(size_t(brickLevel));
  // Of the child level (interior): bit p set when position p starts a node,
  // and per 64 positions the starts before (a reference's node index).
  std::vector<uint64_t> starts, startsBefore;
  std::vector<uint8_t> childWidths;
  std::vector<uint64_t> childFieldBits;
  uint64_t childRecordBits = 0;
  std::vector<uint64_t> sums;
  for (int l = brickLevel - 1; l >= 0; --l) {
    const int n = depth - l - 1;  // stored fields: levels l+2 .. depth
    const bool childIsLeaf = l + 1 == brickLevel;
    const std::span<const uint8_t> childRecords =
        childIsLeaf ? std::span<const uint8_t>()
                    : std::span<const uint8_t>(out.sections[size_t(l) + 1])
                          .subspan(size_t(8 + (uint64_t(n - 1) + 7) / 8 * 8));
    // A child's cells of levels l+2 .. depth added to sums[0 .. n).
    const auto addChild = [&](uint64_t child) {
      if (childIsLeaf) {
        const uint64_t mask = dag.leafMask(child);
        sums[0] += occupiedOctants(mask);
        sums[1] += uint64_t(bitCount(mask));
        return;
      }
      sums[0] += dag.childrenOf(l + 1, child);
      const uint64_t before = starts[child >> 6] & ((uint64_t{1} << (child & 63)) - 1);
      const uint64_t node = startsBefore[child >> 6] + uint64_t(bitCount(before));
      for (int f = 0; f + 1 < n; ++f)
        sums[size_t(f) + 1] +=
            readBits(childRecords, node * childRecordBits + childFieldBits[size_t(f)],
                     childWidths[size_t(f)]);
    };
    // Every node's sums, to `done` in stored order.
    const auto eachNode = [&](auto&& done) {
      bool open = false;
      dag.walk(
          l,
          [&](uint64_t position) {
            if (open) done();
            open = true;
            sums.assign(size_t(n), 0);
            done.start(position);
          },
          addChild);
      if (open) done();
    };
    std::vector<uint8_t> widths(size_t(n), 1);
    std::vector<uint64_t> levelStarts(dag.positions(l) / 64 + 1, 0);
    if (l == 0) {
      struct Root {
        const std::vector<uint64_t>& sums;
        CountSections& out;
        uint64_t children = 0;
        void start(uint64_t) {}
        void operator()() {
          out.totals = {1, children};
          out.totals.insert(out.totals.end(), sums.begin(), sums.end());
        }
      } root{sums, out, dag.childrenOf(0, 0)};
      eachNode(root);
    } else {
      // Pass 1: the least width of each field; pass 2: the records.
      struct Widths {
        const std::vector<uint64_t>& sums;
        std::vector<uint8_t>& widths;
        std::vector<uint64_t>& starts;
        void start(uint64_t position) { starts[position >> 6] |= uint64_t{1} << (position & 63); }
        void operator()() {
          for (size_t f = 0; f < sums.size(); ++f)
            widths[f] = std::max<uint8_t>(widths[f], uint8_t(std::bit_width(sums[f])));
        }
      };
      eachNode(Widths{sums, widths, levelStarts});
      std::vector<uint8_t>& section = out.sections[size_t(l)];
      section.assign(8 + (size_t(n) + 7) / 8 * 8, 0);
      const uint32_t first = uint32_t(l + 2), levels = uint32_t(n);
      std::memcpy(section.data(), &first, 4);
      std::memcpy(section.data() + 4, &levels, 4);
      std::copy(widths.begin(), widths.end(), section.begin() + 8);
      BitWriter bits(section);
      struct Records {
        const std::vector<uint64_t>& sums;
        const std::vector<uint8_t>& widths;
        BitWriter& bits;
        void start(uint64_t) {}
        void operator()() {
          for (size_t f = 0; f < sums.size(); ++f) bits.put(sums[f], widths[f]);
        }
      };
      eachNode(Records{sums, widths, bits});
      bits.finish();
    }
    // This level is the next one's child level; the one below is done with.
    if (doneWithLevel) doneWithLevel(l + 1);
    starts = std::move(levelStarts);
    startsBefore.assign(starts.size() + 1, 0);
    for (size_t w = 0; w < starts.size(); ++w)
      startsBefore[w + 1] = startsBefore[w] + uint64_t(bitCount(starts[w]));
    childWidths = widths;
    childFieldBits.assign(size_t(n), 0);
    for (int f = 1; f < n; ++f)
      childFieldBits[size_t(f)] = childFieldBits[size_t(f) - 1] + widths[size_t(f) - 1];
    childRecordBits = childFieldBits.back() + widths.back();
  }
  if (doneWithLevel) doneWithLevel(0);
  return out;
}

// A plain DAG's levels: a position is a word offset (a brick's, its index).
struct PlainCountLevels {
  const DagView& dag;
  uint64_t positions(int l) const { return dag.interior[size_t(l)].size(); }
  uint64_t leafMask(uint64_t brick) const { return dag.leaves[brick]; }
  uint64_t childrenOf(int l, uint64_t at) const {
    return uint64_t(bitCount(childMaskOf(dag.interior[size_t(l)][at])));
  }
  template <class Node, class Child>
  void walk(int l, Node&& node, Child&& child) const {
    const auto words = dag.interior[size_t(l)];
    for (size_t at = 0; at < words.size();) {
      const int children = bitCount(childMaskOf(words[at]));
      node(at);
      for (int c = 0; c < children; ++c) child(uint64_t(words[at + 1 + size_t(c)]));
      at += 1 + size_t(children);
    }
  }
};

// Compact levels: a position is a byte offset after the level's prefix (a
// brick's, its index); a reference's transform bits are not the child's.
struct CompactCountLevels {
  const std::vector<std::span<const uint8_t>>& levels;
  int tbits;
  uint64_t positions(int l) const { return CompactLevelView(levels[size_t(l)]).size(); }
  uint64_t leafMask(uint64_t brick) const { return readU64(levels.back(), 8 * brick); }
  uint64_t childrenOf(int l, uint64_t at) const {
    const uint32_t header = CompactLevelView(levels[size_t(l)]).header(at);
    return uint64_t(bitCount((header | header >> 1) & 0x5555u));
  }
  template <class Node, class Child>
  void walk(int l, Node&& node, Child&& child) const {
    const auto fault = [](uint64_t at, const char* why) {
      throw Error(ErrorKind::Internal,
                  "compact colour counts: node at byte " + std::to_string(at) + why);
    };
    walkCompactNodes(
        levels[size_t(l)], fault, node, [&](uint64_t, uint64_t value) { child(value >> tbits); },
        levels[size_t(l) + 1], size_t(l) + 2 == levels.size());
  }
};

}  // namespace

CountSections encodeCountSections(const DagView& dag,
                                  const std::function<void(int)>& doneWithLevel) {
  return countSectionsOf(dag.depth, PlainCountLevels{dag}, doneWithLevel);
}

CountSections encodeCompactCountSections(int depth,
                                         const std::vector<std::span<const uint8_t>>& levels,
                                         const std::function<void(int)>& doneWithLevel) {
  return countSectionsOf(
      depth, CompactCountLevels{levels, transformBits(SymmetryGroup(levels[0][3]))}, doneWithLevel);
}

uint64_t encodeColourLevel(const ColourValueSource& values, int maxError,
                           const std::function<void(std::span<const uint8_t>)>& sink) {
  if (maxError < 0 || maxError > kMaxError)
    throw Error(ErrorKind::Usage, "colour error " + std::to_string(maxError) + " outside [0, " +
                                      std::to_string(kMaxError) + "]");
  const int step = stepOf(maxError);
  const BlockCoder coder(step);
  std::vector<Srgb8> buffer(kChunk);
  // Pass 1: the bits of each block size, and where its groups start; the
  // least section wins (ties: the smaller block).
  std::array<uint64_t, kMaxBlockLog2 + 1> bits{};
  std::array<std::vector<uint64_t>, kMaxBlockLog2 + 1> groupStarts;
  values.rewind();
  uint64_t seen = 0;
  // The smallest blocks' ranges, merged for the larger ones (a chunk is a
  // whole number of the largest blocks, so blocks never straddle chunks).
  std::vector<BlockRange> ranges;
  for (size_t n; (n = fill(values, buffer)) > 0; seen += n) {
    ranges.clear();
    const size_t small = size_t{1} << kMinBlockLog2;
    for (size_t at = 0; at < n; at += small)
      ranges.push_back(
          rangeOf(std::span<const Srgb8>(buffer).subspan(at, std::min(small, n - at))));
    for (int b = kMinBlockLog2; b <= kMaxBlockLog2; ++b) {
      if (b > kMinBlockLog2) {
        // ranges[i] becomes block i of size 2^b: the pair below it merged.
        const size_t halves = ranges.size();
        for (size_t i = 0; 2 * i < halves; ++i) {
          BlockRange r = ranges[2 * i];
          if (2 * i + 1 < halves) r.add(ranges[2 * i + 1]);
          ranges[i] = r;
        }
        ranges.resize((halves + 1) / 2);
      }
      const size_t size = size_t{1} << b;
      for (size_t i = 0, at = 0; at < n; ++i, at += size) {
        if (((seen + at) >> b) % kBlocksPerGroup == 0)
          groupStarts[size_t(b)].push_back(bits[size_t(b)]);
        bits[size_t(b)] += blockBits(coder.code(ranges[i]), std::min(size, n - at));
      }
    }
  }
  if (seen != values.count)
    throw Error(ErrorKind::Internal, "colour level of " + std::to_string(values.count) +
                                         " cells gave " + std::to_string(seen) + " values");
  int best = kMinBlockLog2;
  uint64_t bestBytes = UINT64_MAX;
  for (int b = kMinBlockLog2; b <= kMaxBlockLog2; ++b) {
    const uint64_t bytes = 8 * groupsOf(seen, b) + (bits[size_t(b)] + 7) / 8;
    if (bytes < bestBytes) best = b, bestBytes = bytes;
  }
  // Pass 2: the header, the group offsets, then the blocks, handed on in
  // pieces (a level is never held whole).
  const size_t blockValues = size_t{1} << best;
  const std::vector<uint64_t>& starts = groupStarts[size_t(best)];
  if (starts.size() != groupsOf(seen, best))
    throw Error(ErrorKind::Internal, "colour level: group count differs from its blocks");
  std::vector<uint8_t> out(8 + 8 * starts.size(), 0);
  out[0] = uint8_t(best);
  out[1] = uint8_t(maxError ? kBoundedError : kLossless);
  out[2] = uint8_t(maxError);
  if (!starts.empty()) std::memcpy(out.data() + 8, starts.data(), 8 * starts.size());
  uint64_t length = out.size();
  const auto count = [&](std::span<const uint8_t> piece) {
    length += piece.size();
    sink(piece);
  };
  sink(out);
  out.clear();
  BitWriter writer(out);
  uint64_t bitAt = 0, block = 0;
  values.rewind();
  for (size_t n; (n = fill(values, buffer)) > 0;) {
    for (size_t at = 0; at < n; at += blockValues, ++block) {
      if (block % kBlocksPerGroup == 0 && starts[block / kBlocksPerGroup] != bitAt)
        throw Error(ErrorKind::Internal, "colour level: the blocks changed between the passes");
      const auto cells = std::span<const Srgb8>(buffer).subspan(at, std::min(blockValues, n - at));
      const BlockCode code = coder.code(rangeOf(cells));
      // The header: three 8-bit bases, then three 4-bit widths.
      writer.put(uint64_t(code.base[0]) | uint64_t(code.base[1]) << 8 |
                     uint64_t(code.base[2]) << 16 | uint64_t(code.width[0]) << 24 |
                     uint64_t(code.width[1]) << 28 | uint64_t(code.width[2]) << 32,
                 kBlockHeaderBits);
      // A value's three residuals one after the other: at most 24 bits.
      const int w0 = code.width[0], w01 = w0 + code.width[1], all = w01 + code.width[2];
      if (step == 1) {
        writer.putEach(cells.size(), all, [&](size_t i) {
          const Srgb8& v = cells[i];
          return uint64_t(v[0] - code.base[0]) | uint64_t(v[1] - code.base[1]) << w0 |
                 uint64_t(v[2] - code.base[2]) << w01;
        });
      } else {
        writer.putEach(cells.size(), all, [&](size_t i) {
          const Srgb8& v = cells[i];
          return uint64_t(coder.quantised[uint8_t(v[0] - code.base[0])]) |
                 uint64_t(coder.quantised[uint8_t(v[1] - code.base[1])]) << w0 |
                 uint64_t(coder.quantised[uint8_t(v[2] - code.base[2])]) << w01;
        });
      }
      bitAt += blockBits(code, cells.size());
    }
    writer.drain(count);
  }
  writer.finish();
  count(out);  // the last byte, its unused bits zero
  if (length != bestBytes + 8)
    throw Error(ErrorKind::Internal, "colour level: the blocks changed between the passes");
  return length;
}

std::vector<uint8_t> encodeColourLevel(std::span<const Srgb8> values, int maxError) {
  size_t at = 0;
  ColourValueSource source;
  source.count = values.size();
  source.rewind = [&] { at = 0; };
  source.next = [&](std::span<Srgb8> out) {
    const size_t n = std::min(out.size(), values.size() - at);
    std::copy_n(values.begin() + ptrdiff_t(at), n, out.begin());
    at += n;
    return n;
  };
  std::vector<uint8_t> out;
  encodeColourLevel(source, maxError, [&](std::span<const uint8_t> piece) {
    out.insert(out.end(), piece.begin(), piece.end());
  });
  return out;
}

ColourAttribute ColourAttribute::parse(const DagView& dag,
                                       const std::vector<std::span<const uint8_t>>& compactLevels,
                                       std::span<const uint8_t> directoryEntry,
                                       const std::vector<std::span<const uint8_t>>& countSections,
                                       const std::vector<std::span<const uint8_t>>& dataSections,
                                       const std::vector<uint64_t>& dataItemCounts,
                                       const std::string& name) {
  ColourAttribute a;
  a.dag_ = dag;
  const int depth = dag.depth;
  DirectoryEntry entry;
  std::memcpy(&entry, directoryEntry.data(), sizeof entry);
  a.encoding_ = entry.encoding;
  a.maxError_ = int(entry.maxError);
  a.bytes_ = 8 + directoryEntry.size();  // the directory section: its count words and the entry
  const CellCounts counts =
      compactLevels.empty() ? countCells(dag) : countCompactCells(depth, compactLevels);
  a.totals_ = counts.totals;

  // Counts: header, widths (the least that hold each level's largest), values, zero bits.
  a.counts_.resize(size_t(depth - 2));
  a.countWidths_.resize(size_t(depth - 2));
  a.countRecordBits_.resize(size_t(depth - 2), 0);
  a.countFieldBits_.resize(size_t(depth - 2));
  for (int l = 1; l <= depth - 3; ++l) {
    const std::string where = "colour counts of level " + std::to_string(l);
    const std::span<const uint8_t> s = countSections[size_t(l)];
    const int n = counts.countedLevels(l);
    const uint64_t headerBytes = 8 + (uint64_t(n) + 7) / 8 * 8;
    if (s.size() < headerBytes)
      fail(name, where,
           "section of " + std::to_string(s.size()) + " bytes is shorter than its " +
               std::to_string(headerBytes) + "-byte header");
    if (readU32(s, 0) != uint32_t(l + 2) || readU32(s, 4) != uint32_t(n))
      fail(name, where,
           "header names levels " + std::to_string(readU32(s, 0)) + " (" +
               std::to_string(readU32(s, 4)) + " of them) where " + std::to_string(l + 2) + " (" +
               std::to_string(n) + ") are expected");
    const std::vector<uint64_t>& values = counts.perLevel[size_t(l)];
    std::vector<uint8_t> widths(size_t(n), 1);
    for (size_t i = 0; i < values.size(); ++i)
      widths[i % size_t(n)] =
          std::max<uint8_t>(widths[i % size_t(n)], uint8_t(std::bit_width(values[i])));
    for (int k = 0; k < n; ++k)
      if (s[8 + size_t(k)] != widths[size_t(k)])
        fail(name, where,
             "width of level " + std::to_string(l + 2 + k) + " is " +
                 std::to_string(s[8 + size_t(k)]) + " bits where the largest count needs " +
                 std::to_string(widths[size_t(k)]));
    for (uint64_t at = 8 + uint64_t(n); at < headerBytes; ++at)
      if (s[at] != 0) fail(name, where, "header byte " + std::to_string(at) + " is not zero");
    uint64_t record = 0;
    for (uint8_t w : widths) record += w;
    const uint64_t nodes = values.size() / uint64_t(n);
    const uint64_t length = headerBytes + (nodes * record + 7) / 8;
    if (s.size() != length)
      fail(name, where,
           "section of " + std::to_string(s.size()) + " bytes where " + std::to_string(nodes) +
               " nodes of " + std::to_string(record) + " bits need " + std::to_string(length));
    const auto stream = s.subspan(headerBytes);
    uint64_t bit = 0;
    for (uint64_t i = 0; i < values.size(); ++i) {
      const int w = widths[i % uint64_t(n)];
      const uint64_t got = readBits(stream, bit, w);
      if (got != values[i])
        fail(name, where,
             "node " + std::to_string(i / uint64_t(n)) + ": count of level " +
                 std::to_string(l + 2 + int(i % uint64_t(n))) + " cells is " + std::to_string(got) +
                 ", the levels hold " + std::to_string(values[i]));
      bit += uint64_t(w);
    }
    if (bit % 8 && readBits(stream, bit, int(8 - bit % 8)) != 0)
      fail(name, where, "padding bits after the last count are not zero");
    a.counts_[size_t(l)] = stream;
    a.countWidths_[size_t(l)] = widths;
    std::vector<uint64_t> fieldBits(widths.size(), 0);
    for (size_t f = 1; f < widths.size(); ++f) fieldBits[f] = fieldBits[f - 1] + widths[f - 1];
    a.countFieldBits_[size_t(l)] = fieldBits;
    a.countRecordBits_[size_t(l)] = record;
    a.bytes_ += s.size();
    a.countBytes_ += s.size();
  }

  // Node ranks of each interior level, from its node starts (bit w: word w,
  // or byte w of a compact level, starts a node).
  auto addStarts = [&a](std::vector<uint64_t> starts) {
    std::vector<uint64_t> before(starts.size() + 1, 0);
    for (size_t i = 0; i < starts.size(); ++i)
      before[i + 1] = before[i] + uint64_t(std::popcount(starts[i]));
    a.startsBefore_.push_back(std::move(before));
    a.starts_.push_back(std::move(starts));
  };
  if (compactLevels.empty()) {
    for (const auto words : dag.interior) {
      std::vector<uint64_t> starts((words.size() + 63) / 64, 0);
      for (size_t at = 0; at < words.size();
           at += 1 + size_t(std::popcount(childMaskOf(words[at]))))
        starts[at >> 6] |= uint64_t{1} << (at & 63);
      addStarts(std::move(starts));
    }
  } else {
    for (int l = 0; l + 1 < int(compactLevels.size()); ++l) {
      const auto level = compactLevels[size_t(l)];
      std::vector<uint64_t> starts((level.size() - compact::kLevelPrefixBytes + 63) / 64, 0);
      walkCompactNodes(
          level, [](uint64_t, const char*) {},
          [&](uint64_t at) { starts[at >> 6] |= uint64_t{1} << (at & 63); },
          [](uint64_t, uint64_t) {});
      addStarts(std::move(starts));
      a.compact_.emplace_back(level, compactLevels[size_t(l) + 1],
                              l + 2 == int(compactLevels.size()));
    }
    a.compactLeaves_ = compactLevels.back();
    a.transformBits_ = transformBits(SymmetryGroup(compactLevels[0][3]));
  }

  // Data: one section per level k, every block checked to be the one the values give.
  const int step = stepOf(a.maxError_);
  for (int k = 0; k <= depth; ++k) {
    const std::string where = "colour level " + std::to_string(k);
    const std::span<const uint8_t> s = dataSections[size_t(k)];
    const uint64_t values = counts.totals[size_t(k)];
    if (dataItemCounts[size_t(k)] != values)
      fail(name, where,
           "holds " + std::to_string(dataItemCounts[size_t(k)]) + " values, the level has " +
               std::to_string(values) + " cells");
    if (s.size() < 8)
      fail(name, where, "section of " + std::to_string(s.size()) + " bytes has no header");
    const int blockLog2 = s[0];
    if (blockLog2 < kMinBlockLog2 || blockLog2 > kMaxBlockLog2)
      fail(name, where, "block of 2^" + std::to_string(blockLog2) + " values outside [2^4, 2^7]");
    if (s[1] != a.encoding_ || s[2] != a.maxError_)
      fail(name, where,
           "encoding " + std::to_string(s[1]) + " with error " + std::to_string(s[2]) +
               " where the directory says " + std::to_string(a.encoding_) + " with " +
               std::to_string(a.maxError_));
    for (int at = 3; at < 8; ++at)
      if (s[size_t(at)] != 0)
        fail(name, where, "header byte " + std::to_string(at) + " is not zero");
    const uint64_t blockValues = uint64_t{1} << blockLog2;
    const uint64_t blocks = (values + blockValues - 1) >> blockLog2;
    const uint64_t groups = groupsOf(values, blockLog2);
    // Before any block is read: the least bytes those blocks can take (a
    // small file cannot claim a huge level).
    if ((s.size() - 8) / 8 < groups || (s.size() - 8 - 8 * groups) * 8 / kBlockHeaderBits < blocks)
      fail(name, where,
           "section of " + std::to_string(s.size()) + " bytes is too short for " +
               std::to_string(blocks) + " blocks");
    const auto stream = s.subspan(8 + 8 * groups);
    const uint64_t streamBits = stream.size() * 8;
    uint64_t bit = 0;
    for (uint64_t b = 0; b < blocks; ++b) {
      const std::string blockName = "block " + std::to_string(b);
      if (b % kBlocksPerGroup == 0 && readU64(s, 8 + 8 * (b / kBlocksPerGroup)) != bit)
        fail(name, where,
             "group " + std::to_string(b / kBlocksPerGroup) + " starts at bit " +
                 std::to_string(readU64(s, 8 + 8 * (b / kBlocksPerGroup))) +
                 " where its blocks put it at " + std::to_string(bit));
      if (streamBits - bit < kBlockHeaderBits)
        fail(name, where, blockName + " runs past the end of the section");
      std::array<int, 3> base{}, width{};
      for (int c = 0; c < 3; ++c) base[size_t(c)] = int(readBits(stream, bit + 8 * uint64_t(c), 8));
      for (int c = 0; c < 3; ++c)
        width[size_t(c)] = int(readBits(stream, bit + 24 + 4 * uint64_t(c), 4));
      bit += kBlockHeaderBits;
      const uint64_t n = std::min(blockValues, values - b * blockValues);
      for (int c = 0; c < 3; ++c)
        if (width[size_t(c)] > int(std::bit_width(unsigned((255 - base[size_t(c)]) / step))))
          fail(name, where,
               blockName + ": channel " + std::to_string(c) + " width " +
                   std::to_string(width[size_t(c)]) + " is wider than base " +
                   std::to_string(base[size_t(c)]) + " leaves room for");
      const uint64_t record = uint64_t(width[0] + width[1] + width[2]);
      if (record > 0 && (streamBits - bit) / record < n)
        fail(name, where, blockName + " runs past the end of the section");
      // A channel of width 0 codes every value as q = 0 and holds no bits to
      // check: the cost follows the section's bits, not the cells it claims.
      std::array<uint64_t, 3> lo{}, hi{};
      for (int c = 0; c < 3; ++c) lo[size_t(c)] = width[size_t(c)] ? UINT64_MAX : 0;
      for (uint64_t i = 0; record > 0 && i < n; ++i)
        for (int c = 0; c < 3; ++c) {
          if (width[size_t(c)] == 0) continue;
          const uint64_t q = readBits(stream, bit, width[size_t(c)]);
          bit += uint64_t(width[size_t(c)]);
          lo[size_t(c)] = std::min(lo[size_t(c)], q);
          hi[size_t(c)] = std::max(hi[size_t(c)], q);
          if (uint64_t(base[size_t(c)]) + q * uint64_t(step) > 255)
            fail(name, where,
                 blockName + ": value " + std::to_string(i) + " channel " + std::to_string(c) +
                     " is out of range (" + std::to_string(base[size_t(c)]) + " + " +
                     std::to_string(q) + " x " + std::to_string(step) + " > 255)");
        }
      for (int c = 0; c < 3; ++c)
        if (lo[size_t(c)] != 0 || int(std::bit_width(hi[size_t(c)])) != width[size_t(c)])
          fail(name, where,
               blockName + ": channel " + std::to_string(c) +
                   " is not coded from its least value in the least width");
    }
    if ((bit + 7) / 8 != stream.size())
      fail(name, where,
           "section of " + std::to_string(s.size()) + " bytes where its blocks end at byte " +
               std::to_string(8 + 8 * groups + (bit + 7) / 8));
    if (bit % 8 && readBits(stream, bit, int(8 - bit % 8)) != 0)
      fail(name, where, "padding bits after the last block are not zero");
    a.data_.push_back({s, blockLog2, groups});
    a.bytes_ += s.size();
  }
  return a;
}

uint64_t ColourAttribute::nodeIndex(int level, uint64_t unit) const {
  const auto& starts = starts_[size_t(level)];
  return startsBefore_[size_t(level)][unit >> 6] +
         uint64_t(std::popcount(starts[unit >> 6] & ((uint64_t{1} << (unit & 63)) - 1)));
}

// Count field k (>= childLevel + 2) of the node that starts at `unit` of level `childLevel`.
uint64_t ColourAttribute::storedCount(int childLevel, uint64_t unit, int k) const {
  const size_t field = size_t(k - childLevel - 2);
  const uint64_t bit = nodeIndex(childLevel, unit) * countRecordBits_[size_t(childLevel)] +
                       countFieldBits_[size_t(childLevel)][field];
  return readBits(counts_[size_t(childLevel)], bit, countWidths_[size_t(childLevel)][field]);
}

// The cells of level k below the node `ref` references in level `childLevel`.
uint64_t ColourAttribute::countBelow(int childLevel, uint32_t ref, int k) const {
  if (k == childLevel) return 1;
  const int brickLevel = dag_.depth - 2;
  // A reference rewritten in place past its level (as the tracer's walk, docs/robustness.md).
  if (ref >=
      (childLevel == brickLevel ? dag_.leaves.size() : dag_.interior[size_t(childLevel)].size()))
    return 0;
  if (childLevel == brickLevel) {
    const uint64_t mask = dag_.leaves[ref];
    return k == dag_.depth ? uint64_t(std::popcount(mask)) : occupiedOctants(mask);
  }
  if (k == childLevel + 1)
    return uint64_t(std::popcount(childMaskOf(dag_.interior[size_t(childLevel)][ref])));
  return storedCount(childLevel, ref, k);
}

std::optional<uint64_t> ColourAttribute::rank(int level, VoxelCoord cell) const {
  const int depth = dag_.depth;
  if (level < 0 || level > depth) return std::nullopt;
  const uint32_t size = uint32_t{1} << level;
  if (cell.x >= size || cell.y >= size || cell.z >= size) return std::nullopt;
  if (!compact_.empty()) return compactRank(level, cell);
  const int brickLevel = depth - 2;
  uint64_t index = 0;
  uint32_t ref = 0;
  for (int l = 0; l < std::min(level, brickLevel); ++l) {
    const auto words = dag_.interior[size_t(l)];
    if (ref >= words.size()) return std::nullopt;  // rewritten in place past its level
    const uint32_t mask = childMaskOf(words[ref]);
    const int octant = cellOctant(cell, level, l);
    if (!(mask >> octant & 1)) return std::nullopt;
    const int slot = std::popcount(mask & ((1u << octant) - 1));
    if (ref + 1 + size_t(slot) >= words.size()) return std::nullopt;
    index += cellsBefore(l, ref, 0, octant, level);
    ref = words[ref + 1 + size_t(slot)];
  }
  if (level <= brickLevel) return index;
  if (ref >= dag_.leaves.size()) return std::nullopt;
  return brickRank(dag_.leaves[ref], level, cell, index);
}

int ColourAttribute::cellOctant(VoxelCoord cell, int level, int l) {
  const int bit = level - 1 - l;
  return int((cell.x >> bit & 1) | (cell.y >> bit & 1) << 1 | (cell.z >> bit & 1) << 2);
}

std::optional<uint64_t> ColourAttribute::brickRank(uint64_t brick, int level, VoxelCoord cell,
                                                   uint64_t index) const {
  const int brickLevel = dag_.depth - 2;
  return rankInBrick(brick, level - brickLevel, cellOctant(cell, level, brickLevel),
                     level == dag_.depth ? cellOctant(cell, level, brickLevel + 1) : 0, index);
}

// The cells of level k below the child a compact reference names at level
// `child` (stored position `position`).
uint64_t ColourAttribute::compactBelow(int child, uint64_t position, int k) const {
  if (k == child) return 1;
  if (child == dag_.depth - 2) {
    if (position >= compactLeaves_.size() / 8) return 0;  // rewritten in place past its level
    const uint64_t mask = readU64(compactLeaves_, 8 * position);
    return k == dag_.depth ? uint64_t(std::popcount(mask)) : occupiedOctants(mask);
  }
  if (k == child + 1)
    return uint64_t(
        std::popcount(CompactLevelView::childMask(compact_[size_t(child)].header(position))));
  if (position >= compact_[size_t(child)].size()) return 0;
  return storedCount(child, position, k);
}

uint64_t ColourAttribute::cellsBefore(int l, uint64_t position, int transform, int octant,
                                      int level) const {
  uint64_t index = 0;
  if (compact_.empty()) {
    const auto words = dag_.interior[size_t(l)];
    if (position >= words.size()) return 0;  // rewritten in place past its level
    const uint32_t mask = childMaskOf(words[position]);
    const int slot = std::popcount(mask & ((1u << octant) - 1));
    for (int c = 0; c < slot && position + 1 + size_t(c) < words.size(); ++c)
      index += countBelow(l + 1, words[position + 1 + size_t(c)], level);
    return index;
  }
  // The instance's octant o is the stored node's octant transform^-1(o);
  // the siblings before the child taken are the instance's octants before
  // it, each counted at its stored octant.
  const CompactLevelView& view = compact_[size_t(l)];
  const uint32_t header = view.header(position);
  const uint32_t mask = CompactLevelView::childMask(header);
  const int inverse = inverseTransform(transform);
  for (int o = 0; o < octant; ++o)
    if (const int s = transformOctant(inverse, o); mask >> s & 1)
      index += compactBelow(l + 1, view.reference(position, header, s) >> transformBits_, level);
  return index;
}

// The rank through compact references (docs/format.md, section 16): `world`
// maps the stored node onto the instance walked; a brick is the stored mask
// moved by `world`.
std::optional<uint64_t> ColourAttribute::compactRank(int level, VoxelCoord cell) const {
  const int brickLevel = dag_.depth - 2;
  const uint64_t transformMask = (uint64_t{1} << transformBits_) - 1;
  uint64_t index = 0, at = 0;
  int world = compact_[0].rootTransform();
  for (int l = 0; l < std::min(level, brickLevel); ++l) {
    const CompactLevelView& view = compact_[size_t(l)];
    const uint32_t header = view.header(at);
    const uint32_t mask = CompactLevelView::childMask(header);
    const int octant = cellOctant(cell, level, l),
              stored = transformOctant(inverseTransform(world), octant);
    if (!(mask >> stored & 1)) return std::nullopt;
    index += cellsBefore(l, at, world, octant, level);
    const uint64_t ref = view.reference(at, header, stored);
    // Past the group: only a file rewritten in place after validation gives it.
    if ((ref & transformMask) >= uint64_t(view.group())) return std::nullopt;
    world = composeTransforms(world, int(ref & transformMask));
    at = ref >> transformBits_;
  }
  if (level <= brickLevel) return index;
  if (at >= compactLeaves_.size() / 8) return std::nullopt;
  return brickRank(transformBrick(world, readU64(compactLeaves_, 8 * at)), level, cell, index);
}

std::optional<Srgb8> ColourAttribute::colourAt(int level, VoxelCoord cell) const {
  const std::optional<uint64_t> r = rank(level, cell);
  // Past the level's cells only when the file was rewritten in place after
  // validation (counts or references changed): no colour, never a fault.
  if (!r || *r >= totals_[size_t(level)]) return std::nullopt;
  return value(level, *r);
}

void ColourAttribute::checkLevel(int level) const {
  if (level < 0 || level > dag_.depth)
    throw Error(ErrorKind::Usage, "colour level " + std::to_string(level) + " outside [0, " +
                                      std::to_string(dag_.depth) + "]");
}

Srgb8 ColourAttribute::value(int level, uint64_t index) const {
  checkLevel(level);
  if (index >= totals_[size_t(level)])
    throw Error(ErrorKind::Usage, "colour level " + std::to_string(level) + " has " +
                                      std::to_string(totals_[size_t(level)]) + " cells, not " +
                                      std::to_string(index + 1));
  const Data& d = data_[size_t(level)];
  const auto stream = d.section.subspan(8 + 8 * d.groups);
  const uint64_t block = index >> d.blockLog2;
  uint64_t bit = readU64(d.section, 8 + 8 * (block / kBlocksPerGroup));
  const uint64_t blockValues = uint64_t{1} << d.blockLog2;
  // Blocks before it in its group are full (only the last block is short).
  for (uint64_t b = block / kBlocksPerGroup * kBlocksPerGroup; b < block; ++b) {
    const uint64_t widths = readBits(stream, bit + 24, 12);
    bit += kBlockHeaderBits + blockValues * ((widths & 15) + (widths >> 4 & 15) + (widths >> 8));
  }
  const uint64_t header = readBits(stream, bit, kBlockHeaderBits);
  const int width[3] = {int(header >> 24 & 15), int(header >> 28 & 15), int(header >> 32 & 15)};
  bit += kBlockHeaderBits + (index & (blockValues - 1)) * uint64_t(width[0] + width[1] + width[2]);
  Srgb8 out;
  for (int c = 0; c < 3; ++c) {
    const uint64_t q = readBits(stream, bit, width[c]);
    bit += uint64_t(width[c]);
    out[size_t(c)] = decodeChannel(int(header >> (8 * c) & 255), q, maxError_);
  }
  return out;
}

std::vector<Srgb8> ColourAttribute::levelColours(int level) const {
  checkLevel(level);
  const Data& d = data_[size_t(level)];
  const auto stream = d.section.subspan(8 + 8 * d.groups);
  const uint64_t n = totals_[size_t(level)];
  const uint64_t blockValues = uint64_t{1} << d.blockLog2;
  std::vector<Srgb8> out;
  out.reserve(n);
  uint64_t bit = 0;
  for (uint64_t first = 0; first < n; first += blockValues) {
    const uint64_t header = readBits(stream, bit, kBlockHeaderBits);
    bit += kBlockHeaderBits;
    const int width[3] = {int(header >> 24 & 15), int(header >> 28 & 15), int(header >> 32 & 15)};
    for (uint64_t i = first; i < std::min(n, first + blockValues); ++i) {
      Srgb8 v;
      for (int c = 0; c < 3; ++c) {
        v[size_t(c)] =
            decodeChannel(int(header >> (8 * c) & 255), readBits(stream, bit, width[c]), maxError_);
        bit += uint64_t(width[c]);
      }
      out.push_back(v);
    }
  }
  return out;
}

std::vector<std::vector<Srgb8>> colourLevelsOfPreorder(const DagView& dag,
                                                       std::span<const Srgb8> preorder) {
  std::vector<std::vector<Srgb8>> levels(size_t(dag.depth) + 1);
  size_t at = 0;
  auto take = [&](int level) {
    if (at >= preorder.size())
      throw Error(ErrorKind::Internal, "pre-order colours end before the octree's nodes");
    levels[size_t(level)].push_back(preorder[at++]);
  };
  const int brickLevel = dag.depth - 2;
  // Depth first in octant order: each level's cells come in Morton order.
  std::function<void(int, uint32_t)> walk = [&](int level, uint32_t ref) {
    take(level);
    if (level == brickLevel) {
      const uint64_t mask = dag.leaves[ref];
      for (int o = 0; o < 8; ++o) {
        const uint64_t byte = mask >> (8 * o) & 0xff;
        if (!byte) continue;
        take(level + 1);
        for (int v = 0; v < 8; ++v)
          if (byte >> v & 1) take(level + 2);
      }
      return;
    }
    const auto words = dag.interior[size_t(level)];
    const int children = std::popcount(childMaskOf(words[ref]));
    for (int c = 0; c < children; ++c) walk(level + 1, words[ref + 1 + size_t(c)]);
  };
  walk(0, 0);
  if (at != preorder.size())
    throw Error(ErrorKind::Internal, "pre-order colours outnumber the octree's nodes");
  return levels;
}

ColourError compareColours(const ColourAttribute& lossy, const ColourAttribute& reference) {
  ColourError e;
  double squared = 0;
  for (int k = 0; k <= reference.depth(); ++k) {
    const std::vector<Srgb8> a = lossy.levelColours(k), b = reference.levelColours(k);
    if (a.size() != b.size())
      throw Error(ErrorKind::Usage, "the two files' octrees differ at level " + std::to_string(k));
    for (size_t i = 0; i < a.size(); ++i)
      for (int c = 0; c < 3; ++c) {
        const int d = int(a[i][size_t(c)]) - int(b[i][size_t(c)]);
        e.maxError = std::max(e.maxError, std::abs(d));
        squared += double(d) * d;
      }
    e.values += a.size();
  }
  const double mse = squared / double(3 * e.values);
  e.psnr = mse == 0 ? INFINITY : 10 * std::log10(255.0 * 255.0 / mse);
  return e;
}

}  // namespace svodag
