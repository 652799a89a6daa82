// The bytes SymVox (Villanueva, Marton and Gobbetti's SSVDAG builder) would
// write for the voxels of a .svdag reduced under the 8 reflections, and a
// per-level table of the file (docs/compact.md, "SymVox's size at 65536³, modelled").
//   ssvdag_model FILE.svdag
// FILE is read out of core: mapped, validated level by level by the prefix
// validator (structure and references; not the whole DAG's canonical check,
// which would hold the reduced DAG), then walked bottom up holding two
// levels' node tables. Prints one tab-separated row per level, then a line
// "total ..." (and, for a file of the 8 reflections, the modelled .ssvdag).
// refs_w3 counts code 3: a follows child on a layout-1 level (widths w1/w2/0),
// the third width on a level of layout 0 or 2. The model depends on the
// stored order alone, which a level's layout does not change. layout1_refs
// and layout2_refs: the bytes the level's references would take coded in
// layout 1 and in layout 2 over the levels below as stored (the two totals
// the writer's per-level choice compares; docs/format.md, section 14).
//
// SymVox's .ssvdag (src/symvox/encoded_ssvdag.cpp, EncodedSSVDAG::save):
// 36 bytes of box, side, level and node counts; u32 count and the interior
// levels' u16 words; u32 count and 8 bytes per 4x4x4 leaf; u32 count and
// one u32 offset per level but the last two. An interior node is a u16
// header (2 bits per child) and per child, in octant order 7..0, a 16-bit
// pointer (13 bits of word offset in the child level, or leaf index, and 3
// mirror bits) when the child's address is below 2^13, else 32 bits. Each
// level lists its nodes by how often the level above references them, most
// first: the stored order of the compact levels (ties aside: SymVox's sort
// is not stable, so equal counts may come in another order).
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cstdio>
#include <string>
#include <vector>

#include "core/error.h"
#include "formats/compact_walk.h"
#include "formats/file_mapping.h"
#include "formats/svdag_layout.h"
#include "formats/svdag_prefix.h"

namespace {

using svodag::Error;
using svodag::ErrorKind;

// SymVox's limits: a 16-bit pointer holds addresses below 2^13, a 32-bit one below 2^30.
constexpr uint64_t kShortAddresses = uint64_t{1} << 13;
constexpr uint64_t kLongAddresses = uint64_t{1} << 30;

// Byte offset -> node index in an interior level: a bit per byte that starts a node, ranked.
class NodeStarts {
 public:
  explicit NodeStarts(uint64_t bytes) : bits_(bytes / 64 + 1), rank_(bytes / 64 + 1) {}
  void add(uint64_t at) { bits_[at / 64] |= uint64_t{1} << (at % 64); }
  void rankAll() {
    uint64_t seen = 0;
    for (size_t w = 0; w < bits_.size(); ++w)
      rank_[w] = seen, seen += uint64_t(std::popcount(bits_[w]));
  }
  uint64_t indexOf(uint64_t at) const {
    return rank_[at / 64] +
           uint64_t(std::popcount(bits_[at / 64] & ((uint64_t{1} << (at % 64)) - 1)));
  }

 private:
  std::vector<uint64_t> bits_;
  std::vector<uint64_t> rank_;
};

// A size-blind order for nodes of equal reference count (splitmix64's finaliser).
uint64_t mix(uint64_t x) {
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9u;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebu;
  return x ^ (x >> 31);
}

// How many of a level's nodes the level above references 1, 2, 3-4, 5-16, 17-256, 257+ times.
std::array<uint64_t, 6> countBuckets(const std::vector<uint32_t>& counts) {
  std::array<uint64_t, 6> buckets{};
  for (uint32_t c : counts)
    buckets[c <= 1 ? 0 : c == 2 ? 1 : c <= 4 ? 2 : c <= 16 ? 3 : c <= 256 ? 4 : 5]++;
  return buckets;
}

struct LevelRow {
  uint64_t nodes = 0, bytes = 0;
  std::array<int, 3> widths{};                // a compact interior level's
  std::array<uint64_t, 4> references{};       // its references per code
  std::array<uint64_t, 2> symvox{};           // SymVox's bytes, ties as stored / shuffled
  uint64_t short16 = 0, long32 = 0;           // its pointers, ties shuffled
  uint64_t toOnce = 0, impliedBits = 0;       // references to nodes referenced once; see pass 2
  std::array<uint64_t, 2> layoutBits{};       // its references' bits in layouts 1 and 2
  std::array<uint64_t, 6> referenceCounts{};  // a compact level's; the root: none
};

// The bits of references needing 1..64 bits under `widths` (each the least that holds it).
uint64_t bitsUnder(const std::array<uint64_t, 65>& needing, const std::array<uint8_t, 3>& widths) {
  uint64_t bits = 0;
  for (int b = 1; b <= 64; ++b)
    for (uint8_t w : widths)
      if (w >= b) {
        bits += needing[size_t(b)] * w;
        break;
      }
  return bits;
}

// SymVox's addresses of a level's nodes, by stored index: the nodes by reference count, most
// first (the compact stored order), ties as stored (shuffle false) or shuffled, as SymVox's
// unstable sort leaves them; `units`: each node's words (a leaf: 1, its index).
std::vector<uint64_t> symvoxAddresses(const std::vector<uint32_t>& counts,
                                      const std::vector<uint8_t>& units, bool shuffle,
                                      const std::string& where) {
  std::vector<uint64_t> order(counts.size());
  for (uint64_t i = 0; i < order.size(); ++i) order[i] = i;
  for (uint64_t run = 0; run < order.size();) {
    uint64_t end = run;
    while (end < order.size() && counts[end] == counts[run]) ++end;
    if (end < order.size() && counts[end] > counts[run])
      throw Error(ErrorKind::Format, where + ": not in the order of its reference counts");
    if (shuffle)
      std::sort(order.begin() + int64_t(run), order.begin() + int64_t(end),
                [](uint64_t a, uint64_t b) { return mix(a) < mix(b); });
    run = end;
  }
  std::vector<uint64_t> address(counts.size());
  uint64_t at = 0;
  for (uint64_t i : order) address[i] = at, at += units[i];
  return address;
}

}  // namespace

int main(int argc, char** argv) try {
  if (argc != 2) throw Error(ErrorKind::Usage, "usage: ssvdag_model FILE.svdag");
  const std::string name = argv[1];
  const int fd = ::open(argv[1], O_RDONLY | O_CLOEXEC);
  struct stat st {};
  if (fd < 0 || ::fstat(fd, &st) != 0) throw Error(ErrorKind::Io, name + ": cannot open");
  const svodag::FileMapping mapping(fd, uint64_t(st.st_size), name);
  ::close(fd);
  const std::span<const uint8_t> bytes(mapping.data(), mapping.size());

  // The prefix validator, one level at a time (what a reader of a prefix runs).
  svodag::SvdagPrefix prefix(bytes.first(std::min<size_t>(bytes.size(), 80)), bytes.size(), name);
  const std::vector<std::span<const uint8_t>> sections = svodag::checkSections(prefix, bytes);
  const int depth = prefix.depth(), leafLevel = prefix.levelCount() - 1;
  std::vector<std::span<const uint8_t>> levels;
  for (int l = 0; l < prefix.levelCount(); ++l) {
    levels.push_back(sections[size_t(prefix.levelEntry(l))]);
    prefix.addLevels(std::span(levels).last(1));
  }
  mapping.throwIfChanged();
  const bool compact = prefix.compact();
  const int group = compact ? prefix.symmetryGroup() : 0;
  const int transformBits = group == 48 ? 6 : 3;

  std::vector<LevelRow> rows(size_t(leafLevel + 1));
  for (int l = 0; l <= leafLevel; ++l) {
    rows[size_t(l)].nodes = prefix.entry(prefix.levelEntry(l)).itemCount;
    rows[size_t(l)].bytes = levels[size_t(l)].size();
  }
  LevelRow& leaves = rows[size_t(leafLevel)];
  if (compact) {
    leaves.symvox = {8 * leaves.nodes, 8 * leaves.nodes};
    rows[0].referenceCounts[0] = 1;
  }

  // Bottom up. Of the level below, by stored index: each node's SymVox units per tie order,
  // and where each starts in the compact bytes (none: the leaves, named by index).
  std::array<std::vector<uint8_t>, 2> belowUnits;
  for (auto& units : belowUnits) units.assign(leaves.nodes, 1);
  std::vector<NodeStarts> belowStarts;
  bool symvoxFits = true;
  for (int l = leafLevel - 1; compact && l >= 0; --l) {
    LevelRow& row = rows[size_t(l)];
    const std::span<const uint8_t> level = levels[size_t(l)];
    const auto fault = [&](uint64_t at, const char* what) {
      throw Error(ErrorKind::Format,
                  name + ": level " + std::to_string(l) + ": node at " + std::to_string(at) + what);
    };
    const auto childOf = [&](uint64_t value) {
      const uint64_t position = value >> transformBits;
      return belowStarts.empty() ? position : belowStarts[0].indexOf(position);
    };
    // Pass 1: the references into the level below, counted by child and by code.
    std::vector<uint32_t> counts(belowUnits[0].size());
    NodeStarts starts(level.size());
    const svodag::CompactLevelView view(level);
    const std::array<int, 4> width = {0, view.width(1), view.width(2), view.width(3)};
    row.widths = {level[0], level[1], level[2]};
    // The references by the bits they need, and those of them that would not follow in layout 1.
    std::array<uint64_t, 65> all{}, notFollowing{};
    std::vector<uint64_t> places;  // the node's children's so far (compact::place)
    const svodag::CompactLevelView belowView =
        l + 1 == leafLevel ? svodag::CompactLevelView()
                           : svodag::CompactLevelView(levels[size_t(l) + 1]);
    const auto sizeOf = [&](uint64_t position) {
      if (l + 1 == leafLevel) return uint64_t{1};
      const uint32_t h = belowView.header(position);
      uint64_t bits = 16;
      for (int o = 0; o < 8; ++o) bits += uint64_t(belowView.width(int(h >> (2 * o) & 3)));
      return (bits + 7) / 8;
    };
    svodag::walkCompactNodes(
        level, fault,
        [&](uint64_t at) {
          starts.add(at);
          places.clear();
        },
        [&](uint64_t, uint64_t value, int, int code) {
          counts[childOf(value)]++;
          row.references[size_t(code)]++;
          const uint64_t position = value >> transformBits;
          places.push_back(svodag::compact::place(position, sizeOf(position)));
          const int bits = svodag::compactReferenceBits(value);
          ++all[size_t(bits)];
          if (!svodag::compactChildFollows(svodag::compact::kLayoutFollows, places.data(),
                                           int(places.size()) - 1))
            ++notFollowing[size_t(bits)];
        },
        levels[size_t(l) + 1], l + 1 == leafLevel);
    {
      const svodag::SymmetryGroup g = svodag::SymmetryGroup(group);
      uint64_t followers = 0;
      for (int b = 1; b <= 64; ++b) followers += all[size_t(b)] - notFollowing[size_t(b)];
      row.layoutBits[0] =
          bitsUnder(notFollowing, svodag::compactLevelCoding(all, notFollowing, g,
                                                             svodag::compact::kLayoutFollows)
                                      .widths) +
          followers * uint64_t(transformBits);
      row.layoutBits[1] =
          bitsUnder(all, svodag::compactLevelCoding(all, notFollowing, g,
                                                    svodag::compact::kLayoutWidthsInParentOrder)
                             .widths);
    }
    starts.rankAll();
    rows[size_t(l + 1)].referenceCounts = countBuckets(counts);
    const std::string where = name + ": level " + std::to_string(l + 1);
    const std::array<std::vector<uint64_t>, 2> address = {
        symvoxAddresses(counts, belowUnits[0], false, where),
        symvoxAddresses(counts, belowUnits[1], true, where)};
    // Pass 2: this level's nodes in SymVox's words: a header, 1 or 2 per child. And the
    // references to a child referenced once that follow another such in their node: what
    // storing such siblings one after the other would leave implied.
    std::array<std::vector<uint8_t>, 2> units;
    bool onceSeen = false;
    svodag::walkCompactNodes(
        level, fault,
        [&](uint64_t) {
          for (auto& u : units) u.push_back(1);
          onceSeen = false;
        },
        [&](uint64_t, uint64_t value, int, int code) {
          const uint64_t child = childOf(value);
          if (counts[child] == 1) {
            row.toOnce++;
            if (onceSeen) row.impliedBits += uint64_t(width[size_t(code)]);
            onceSeen = true;
          }
          for (int tie = 0; tie < 2; ++tie) {
            const uint64_t a = address[size_t(tie)][child];
            symvoxFits = symvoxFits && a < kLongAddresses;
            units[size_t(tie)].back() =
                uint8_t(units[size_t(tie)].back() + (a < kShortAddresses ? 1 : 2));
          }
          (address[1][child] < kShortAddresses ? row.short16 : row.long32)++;
        },
        levels[size_t(l) + 1], l + 1 == leafLevel);
    for (int tie = 0; tie < 2; ++tie) {
      uint64_t words = 0;
      for (uint8_t u : units[size_t(tie)]) words += u;
      row.symvox[size_t(tie)] = 2 * words;
    }
    belowStarts.clear();
    belowStarts.push_back(std::move(starts));
    belowUnits = std::move(units);
  }
  mapping.throwIfChanged();

  std::printf("# %s: depth %d, %s, voxels %llu\n", name.c_str(), depth,
              !compact     ? "plain"
              : group == 8 ? "compact, 8 reflections"
                           : "compact, 48 transforms",
              static_cast<unsigned long long>(prefix.header().voxelCount));
  std::printf(
      "level\tnodes\tbytes\twidths\trefs_w1\trefs_w2\trefs_w3\tsymvox_stored\tsymvox_shuffled\t"
      "ptr16\tptr32\trefs_to_once\timplied_bytes\tnodes_ref_1\tref_2\tref_3-4\tref_5-16\tref_17-"
      "256\tref_257+\tlayout1_refs\tlayout2_refs\n");
  const auto u = [](uint64_t v) { return static_cast<unsigned long long>(v); };
  uint64_t total = 0, implied = 0;
  std::array<uint64_t, 2> symvoxLevels{};
  for (int l = 0; l <= leafLevel; ++l) {
    const LevelRow& r = rows[size_t(l)];
    total += r.bytes;
    implied += r.impliedBits / 8;
    for (int tie = 0; tie < 2; ++tie) symvoxLevels[size_t(tie)] += r.symvox[size_t(tie)];
    const std::string widths = l == leafLevel || !compact ? "-"
                                                          : std::to_string(r.widths[0]) + "/" +
                                                                std::to_string(r.widths[1]) + "/" +
                                                                std::to_string(r.widths[2]);
    std::printf("%d\t%llu\t%llu\t%s\t%llu\t%llu\t%llu\t%llu\t%llu\t%llu\t%llu\t%llu\t%llu", l,
                u(r.nodes), u(r.bytes), widths.c_str(), u(r.references[1]), u(r.references[2]),
                u(r.references[3]), u(r.symvox[0]), u(r.symvox[1]), u(r.short16), u(r.long32),
                u(r.toOnce), u(r.impliedBits / 8));
    for (uint64_t b : r.referenceCounts) std::printf("\t%llu", u(b));
    std::printf("\t%llu\t%llu\n", u(r.layoutBits[0] / 8), u(r.layoutBits[1] / 8));
  }
  std::printf("total levels %llu file %llu implied %llu\n", u(total), u(bytes.size()), u(implied));
  // The SymVox model is of a file of the 8 reflections; of another, only the table is.
  if (group == 8) {
    // save(): box 24, side, levels and node count 12, three u32 counts, the level offsets.
    const uint64_t fixed = 36 + 12 + 4 * uint64_t(depth - 2);
    std::printf("symvox ssvdag %llu ties stored, %llu ties shuffled%s\n",
                u(fixed + symvoxLevels[0]), u(fixed + symvoxLevels[1]),
                symvoxFits ? "" : " (an address is past 2^30: SymVox would stop)");
  }
  return 0;
} catch (const Error& e) {
  std::fprintf(stderr, "ssvdag_model: %s\n", e.what());
  return 1;
}
