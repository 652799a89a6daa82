#pragma once
// The sparse voxel DAG in memory (Kämpe et al. 2013), level by level.
//
// A DAG of depth d has d-1 levels: interior levels 0 .. d-3 (root first) and
// the leaf level d-2, whose nodes are 4x4x4 bricks held as 64-bit masks.
// An interior node is a header word (child mask in the low 8 bits, the other
// bits zero) followed by one child reference per set bit, in octant order
// (octant = x | y<<1 | z<<2). A reference from level l points into level l+1:
// it is the word offset of the child node when level l+1 is interior, and the
// child's index when level l+1 is the leaf level. Levels refer only downward,
// so each can be stored, checksummed and merged on its own.
//
// The canonical (minimal) DAG: no node is empty, every node below the root is
// referenced, and each level is sorted strictly ascending (leaves by mask,
// interior nodes by their words compared lexicographically). Strict order
// implies that no level holds two equal nodes, and it makes the bytes depend
// only on the voxel set.
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/svo.h"
#include "core/voxel_set.h"

namespace svodag {

struct DagView {
  int depth = kMinDepth;
  std::vector<std::span<const uint32_t>> interior;  // depth-2 levels, root first
  std::span<const uint64_t> leaves;

  int levelCount() const { return static_cast<int>(interior.size()) + 1; }
  // What interior level `level`'s references index: the words of the level under it, or the
  // leaves under the last (the bound `childWithin` takes).
  uint64_t sizeBelow(size_t level) const {
    return level + 1 < interior.size() ? interior[level + 1].size() : leaves.size();
  }
};

struct Dag {
  int depth = kMinDepth;
  std::vector<std::vector<uint32_t>> interior;
  std::vector<uint64_t> leaves;

  DagView view() const;
  friend bool operator==(const Dag&, const Dag&) = default;
};

inline uint32_t childMaskOf(uint32_t headerWord) { return headerWord & 0xffu; }

// Child reference `i` of the node at `word` of an interior level, or 0 where the slot lies past
// the level or the reference at or past `below` (the words, or the leaves, of the level under
// it). For walks over a file mapped shared, which a rewrite in place since its validation may
// have filled with any value: 0 is always a node there, so the walk makes a wrong picture that
// the owner's change check voids, never a fault.
inline uint32_t childWithin(std::span<const uint32_t> level, uint64_t word, uint64_t i,
                            uint64_t below) {
  const uint64_t at = word + 1 + i;
  const uint32_t ref = at < level.size() ? level[at] : 0;
  return ref < below ? ref : 0;
}

// Number of nodes in an interior level (walks the words; assumes a valid level).
uint64_t interiorNodeCount(std::span<const uint32_t> words);

// Nodes per level, root first, leaves last.
std::vector<uint64_t> dagNodesPerLevel(const DagView& dag);

struct TreeCounts {
  std::vector<uint64_t> svoNodesPerLevel;  // nodes the same voxels take as a tree
  uint64_t voxels = 0;
};

// Counts paths from the root to every node, two levels at a time, so it needs
// memory for the two largest adjacent levels only. Assumes a valid DAG; the
// counts cannot overflow (at most 8^level paths reach a node of a level).
TreeCounts countTree(const DagView& dag);

// The voxels, in canonical brick form. Assumes a structurally valid DAG.
VoxelSet decodeDag(const DagView& dag);

// The same voxels as a tree: buildSvo(decodeDag(dag)), node for node,
// expanded level by level from the DAG without the voxels in between (at
// 65536³ a scan's bricks alone take 12 GB; the tree, half of it). Assumes a
// structurally valid DAG; throws Error (Usage) past 2^32 nodes in a level.
Svo svoOfDag(const DagView& dag);

// A small file can describe 2^57 bricks. Throws Error (Usage) naming `what`
// when decoding would need more than half of the machine's memory, at
// `bytesPerBrick` for the brick and whatever the caller builds from it.
void checkDecodableInMemory(const DagView& dag, const std::string& what, double bytesPerBrick);

// Empty when the DAG is canonical and minimal; otherwise the first fault,
// e.g. "level 5: node 17 is not after node 16 (levels must be sorted, unique)".
std::string findMinimalityFault(const DagView& dag);

}  // namespace svodag
