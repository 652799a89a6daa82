#pragma once
// A version-2 file's compact levels (formats/compact.h; docs/format.md,
// section 14) walked where they lie: the node walk the prefix validator
// checks them with, and what the commands that need every voxel but not the
// plain DAG take from them (export --vdb): the tree's counts and the voxels.
#include <array>
#include <bit>
#include <type_traits>
#include <cstdint>
#include <span>
#include <vector>

#include "core/dag.h"
#include "core/voxel_set.h"
#include "formats/compact.h"

namespace svodag {

// The nodes of a compact interior level (with its 8-byte prefix) in stored
// order: node(at) for each node's byte offset after the prefix, then
// reference(at, value) (or reference(at, value, octant, code)) for each of
// its references in octant order; a node cut short, empty or whose first
// child follows is fault(at, " is cut short" / " is empty" / ...), which
// throws, or returns for bytes changed since their validation (the walk goes
// on, each node at least 2 bytes on, every read within the level). `below`:
// the level below, for the positions of layout-1 follows children (without
// it they are 0).
template <class Fault, class Node, class Reference>
void walkCompactNodes(std::span<const uint8_t> level, Fault&& fault, Node&& node,
                      Reference&& reference, std::span<const uint8_t> below = {},
                      bool belowIsLeaves = false) {
  const CompactLevelView view(level, below, belowIsLeaves);
  const uint64_t end = view.size();
  for (uint64_t at = 0; at < end;) {
    if (end - at < 2) fault(at, " is cut short");
    const uint32_t header = view.header(at);
    if (header == 0) fault(at, " is empty");
    // A header of 0 (rewritten since its validation) has no first child: a
    // shift by its countr_zero, 32, is undefined.
    if (view.follows() && header != 0 && (header >> (std::countr_zero(header) & ~1) & 3) == 3)
      fault(at, ": its first child follows (code 3), but follows no sibling");
    node(at);
    uint64_t bit = 8 * at + 16;  // the bit after the header
    for (int o = 0; o < 8; ++o) {
      const int code = int(header >> (2 * o) & 3);
      if (code == 0) continue;
      if (8 * end - bit < uint64_t(view.width(code))) fault(at, " is cut short");
      if constexpr (std::is_invocable_v<Reference, uint64_t, uint64_t, int, int>)
        reference(at, view.reference(at, header, o), o, code);
      else
        reference(at, view.reference(at, header, o));
      bit += uint64_t(view.width(code));
    }
    at = (bit + 7) / 8;
  }
}

// `levels`: the level sections, root first, leaves last, validated
// (SvdagFile::open(path, false)). What countTree and decodeDag give for
// the plain DAG of the same voxels, without building it. Levels rewritten in
// place since their validation give a wrong result, never a read outside
// them; decodeCompactDag visits at most `maxNodes` nodes and bricks (the sum
// of countCompactTree's svoNodesPerLevel), where such bytes may hold every path.
TreeCounts countCompactTree(int depth, const std::vector<std::span<const uint8_t>>& levels);

// What one compact level holds, counted where it lies in one pass over its
// bytes (svodag info): its nodes, and of an interior level the widths its
// prefix declares and its references by code.
struct CompactLevelCounts {
  uint64_t bytes = 0;  // the section, an interior level's 8-byte prefix included
  uint64_t nodes = 0;  // interior nodes, or 4^3 leaf bricks
  bool leaves = false;
  int layout = 0;                        // an interior level's layout byte
  std::array<int, 4> widths{};           // bits stored for a reference of code 1..3
  std::array<uint64_t, 4> references{};  // of code 1..3 (under layout 1, 3: follows a sibling)
  uint64_t referenceCount() const { return references[1] + references[2] + references[3]; }
};
std::vector<CompactLevelCounts> countCompactLevels(
    const std::vector<std::span<const uint8_t>>& levels);
VoxelSet decodeCompactDag(int depth, const std::vector<std::span<const uint8_t>>& levels,
                          uint64_t maxNodes = UINT64_MAX);

}  // namespace svodag
