#pragma once
// A version-2 file's compact levels (formats/compact.h; docs/format.md,
// section 14) walked where they lie: the node walk the prefix validator
// checks them with, and what the commands that need every voxel but not the
// plain DAG take from them (export --vdb): the tree's counts and the voxels.
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "core/dag.h"
#include "core/voxel_set.h"
#include "formats/compact.h"

namespace svodag {

// The nodes of a compact interior level (with its 8-byte prefix) in stored
// order: node(at) for each node's byte offset after the prefix, then
// reference(at, value) for each of its references in octant order; a node
// cut short or empty is fault(at, " is cut short" / " is empty"), which
// throws, or returns for bytes changed since their validation (the walk goes
// on, each node at least 2 bytes on, every read within the level).
template <class Fault, class Node, class Reference>
void walkCompactNodes(std::span<const uint8_t> level, Fault&& fault, Node&& node,
                      Reference&& reference) {
  const CompactLevelView view(level);
  const std::array<uint64_t, 4> width = {0, level[0], level[1], level[2]};
  const uint64_t end = view.size();
  for (uint64_t at = 0; at < end;) {
    if (end - at < 2) fault(at, " is cut short");
    const uint32_t header = view.header(at);
    if (header == 0) fault(at, " is empty");
    node(at);
    uint64_t bit = 8 * at + 16;  // the bit after the header
    for (int o = 0; o < 8; ++o) {
      const int code = int(header >> (2 * o) & 3);
      if (code == 0) continue;
      if (8 * end - bit < width[code]) fault(at, " is cut short");
      reference(at, view.reference(at, header, o));
      bit += width[code];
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
VoxelSet decodeCompactDag(int depth, const std::vector<std::span<const uint8_t>>& levels,
                          uint64_t maxNodes = UINT64_MAX);

}  // namespace svodag
