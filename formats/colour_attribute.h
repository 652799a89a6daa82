#pragma once
// The colour attribute of a .svdag file (docs/format.md, section 16): one
// 8-bit sRGB colour per octree cell of every level, per level in the
// level's Morton order, reached from the DAG through per-node counts of the
// cells of each deeper level. Block-coded so that one value decodes in O(1)
// from its block: lossless, or each channel within a bound E.
#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/dag.h"
#include "core/morton.h"
#include "formats/compact.h"
#include "formats/mesh/surface_colour.h"

namespace svodag {

namespace colourfile {
inline constexpr uint32_t kDirectory = 6;  // section kinds (docs/format.md, section 13)
inline constexpr uint32_t kCounts = 7;
inline constexpr uint32_t kData = 8;
inline constexpr uint32_t kTypeRgb8 = 1;
inline constexpr uint32_t kLossless = 1;
inline constexpr uint32_t kBoundedError = 2;
inline constexpr int kMaxError = 255;           // from 128 up one step spans every code
inline constexpr int kMinBlockLog2 = 4;         // 16 values
inline constexpr int kMaxBlockLog2 = 7;         // 128 values
inline constexpr uint64_t kBlocksPerGroup = 8;  // one u64 bit offset per group of blocks
inline constexpr int kBlockHeaderBits = 36;     // 3 x 8-bit base, 3 x 4-bit width

struct DirectoryEntry {
  char name[32];
  uint32_t type;
  uint32_t encoding;
  uint32_t maxError;
  uint8_t reserved[20];
};
static_assert(sizeof(DirectoryEntry) == 64);
}  // namespace colourfile

// Per DAG level l (1 .. depth-3, plain stored order): per node, the number
// of cells of level k below it, for k = l+2 .. depth (section 16); level l+1's
// count is the popcount of the node's mask and is not kept. `totals[k]`: the
// cells of level k in the whole octree.
struct CellCounts {
  int depth = 0;
  std::vector<std::vector<uint64_t>> perLevel;  // [l][node * (depth-l-1) + (k-l-2)]; empty for l=0
  std::vector<uint64_t> totals;                 // k = 0 .. depth
  int countedLevels(int l) const { return depth - l - 1; }
};
// Bottom-up over a structurally valid plain DAG.
CellCounts countCells(const DagView& dag);
// The same over compact levels (docs/format.md, sections 14 and 16; root
// first, leaves last, structurally valid): per node of each level in stored
// order. A count is invariant under the cube transforms, so a node's counts
// are those of every instance of it.
CellCounts countCompactCells(int depth, const std::vector<std::span<const uint8_t>>& levels);

// The bytes of the count section (kind 7) of DAG level l.
std::vector<uint8_t> encodeCounts(const CellCounts& counts, int level);
// The writer's: every count section of a plain DAG made bottom-up in its
// final widths (encodeCounts of countCells, byte for byte), each level
// reading the one below it from its section, with no u64 per count held.
// `doneWithLevel(l)` is called once DAG level l (0 = the root .. depth-2 =
// the bricks) is no longer read, so its caller may release it.
struct CountSections {
  std::vector<std::vector<uint8_t>> sections;  // [l], empty for l = 0
  std::vector<uint64_t> totals;                // k = 0 .. depth
};
CountSections encodeCountSections(const DagView& dag,
                                  const std::function<void(int)>& doneWithLevel);
// The same over compact levels (root first, leaves last, structurally
// valid): encodeCounts of countCompactCells, byte for byte.
CountSections encodeCompactCountSections(int depth,
                                         const std::vector<std::span<const uint8_t>>& levels,
                                         const std::function<void(int)>& doneWithLevel);

// The colour data section (kind 8) of one octree level: the values pulled
// from `next` (which fills its span and returns how many it gave, 0 at the
// end; called again after the end to read the values a second time, as
// `rewind` says) coded in blocks. `maxError` 0: lossless; else bounded.
struct ColourValueSource {
  uint64_t count = 0;
  std::function<void()> rewind;
  std::function<size_t(std::span<Srgb8>)> next;
};
// The section goes to `sink` in pieces (never held whole); returns its length.
uint64_t encodeColourLevel(const ColourValueSource& values, int maxError,
                           const std::function<void(std::span<const uint8_t>)>& sink);
// In memory.
std::vector<uint8_t> encodeColourLevel(std::span<const Srgb8> values, int maxError);

// The colour attribute of a parsed file: lookups for the tracer, Python and
// the server. Holds views into the file's bytes (and its DAG view): it lives
// as long as the SvdagFile / SvdagContents it came from.
class ColourAttribute {
 public:
  // Validates every byte of the attribute's sections (throws Error(Format)
  // "<name>: colour level L: <fault>" and the like) of a validated DAG: the
  // plain `dag`, or when `compactLevels` is not empty the compact levels
  // (validated; `dag` then needs only its depth), whose counts are per stored
  // node and whose ranks go through the references' transforms (section 16).
  // Used by parseSvdag.
  static ColourAttribute parse(const DagView& dag,
                               const std::vector<std::span<const uint8_t>>& compactLevels,
                               std::span<const uint8_t> directoryEntry,
                               const std::vector<std::span<const uint8_t>>& countSections,
                               const std::vector<std::span<const uint8_t>>& dataSections,
                               const std::vector<uint64_t>& dataItemCounts,
                               const std::string& name);

  int depth() const { return dag_.depth; }
  uint32_t encoding() const { return encoding_; }  // colourfile::kLossless or kBoundedError
  int maxError() const { return maxError_; }       // 0 for lossless
  // Levels outside 0 .. depth and ranks past a level's cells are Error(Usage).
  uint64_t cellCount(int level) const {
    checkLevel(level);
    return totals_[size_t(level)];
  }
  // Every colour byte (the directory, counts and data sections), and of
  // them the count sections'.
  uint64_t bytes() const { return bytes_; }
  uint64_t countBytes() const { return countBytes_; }
  uint64_t levelBytes(int level) const { return levelSection(level).size(); }
  // The level's data section (kind 8), validated: what `svodag convert` copies.
  std::span<const uint8_t> levelSection(int level) const {
    checkLevel(level);
    return data_[size_t(level)].section;
  }

  // The Morton rank of the cell at `level` (0 .. depth) with coordinates in
  // [0, 2^level): O(level) steps from the root; nullopt when it is empty.
  std::optional<uint64_t> rank(int level, VoxelCoord cell) const;
  // The colour of the cell, or nullopt when it is empty.
  std::optional<Srgb8> colourAt(int level, VoxelCoord cell) const;
  // The rank from the path a walk took to the cell (the tracer's,
  // render/trace.cpp), not from the root again: the sum over the path's
  // nodes of cellsBefore, then brickRank past the bricks' level. The node of
  // level l (< depth - 2) is at `position` (a word offset of the plain
  // levels; a compact level's byte offset, seen through `transform`, the
  // transforms composed along the path); the cells of `level` below its
  // children in the real octants before `octant`.
  uint64_t cellsBefore(int l, uint64_t position, int transform, int octant, int level) const;
  // The rank of `cell` of `level` (> depth - 2) after `index` cells before
  // its brick, whose voxels are `brick` (the leaf's mask, moved into place);
  // nullopt when the cell is empty.
  std::optional<uint64_t> brickRank(uint64_t brick, int level, VoxelCoord cell,
                                    uint64_t index) const;
  // The octant of the cell of `level` within its ancestor of level l < level.
  static int cellOctant(VoxelCoord cell, int level, int l);
  // The value of rank `index` (< cellCount(level)) of `level`: O(1).
  Srgb8 value(int level, uint64_t index) const;
  // A whole level's colours in Morton order (cellCount(level) values).
  std::vector<Srgb8> levelColours(int level) const;

 private:
  struct Data {
    std::span<const uint8_t> section;
    int blockLog2 = 0;
    uint64_t groups = 0;
  };
  void checkLevel(int level) const;
  uint64_t nodeIndex(int level, uint64_t unit) const;
  uint64_t countBelow(int childLevel, uint32_t ref, int k) const;
  uint64_t storedCount(int childLevel, uint64_t unit, int k) const;
  std::optional<uint64_t> compactRank(int level, VoxelCoord cell) const;
  uint64_t compactBelow(int child, uint64_t position, int k) const;

  DagView dag_;
  // A compact file's levels (empty for a plain one): the interior levels
  // read in place, the leaf level's masks and the transform bits B.
  std::vector<CompactLevelView> compact_;
  std::span<const uint8_t> compactLeaves_;
  int transformBits_ = 0;
  uint32_t encoding_ = 0;
  int maxError_ = 0;
  uint64_t bytes_ = 0;
  uint64_t countBytes_ = 0;
  std::vector<uint64_t> totals_;
  // Per interior level: the node starts (words, or a compact level's bytes)
  // and, per 64 of them, the starts before.
  std::vector<std::vector<uint64_t>> starts_;
  std::vector<std::vector<uint64_t>> startsBefore_;
  std::vector<std::span<const uint8_t>> counts_;  // [l], empty for l = 0
  std::vector<std::vector<uint8_t>> countWidths_;
  std::vector<uint64_t> countRecordBits_;
  std::vector<std::vector<uint64_t>> countFieldBits_;  // [l][f]: bit of field f in a record
  std::vector<Data> data_;                             // k = 0 .. depth
};

// The in-memory pre-order colours (octreeColours, core/octree_index.h) as
// the writer takes them: per octree level 0 .. depth, in Morton order.
std::vector<std::vector<Srgb8>> colourLevelsOfPreorder(const DagView& dag,
                                                       std::span<const Srgb8> preorder);

// A lossy colour set against the lossless one, over every value of every
// level: the largest channel error and the PSNR (infinite when equal).
struct ColourError {
  int maxError = 0;
  double psnr = 0;
  uint64_t values = 0;
};
ColourError compareColours(const ColourAttribute& lossy, const ColourAttribute& reference);

}  // namespace svodag
