#pragma once
// Where an octree node's attribute sits (docs/colour.md): every node of the
// octree the DAG stands for - interior nodes, the 4x4x4 bricks, their 2x2x2
// octants and the voxels - numbered in depth-first pre-order (a node, then
// its children in octant order). A DAG node is shared by many octree places
// with different attributes, so the attributes are kept in that order
// outside the DAG, and each DAG node carries only the number of octree nodes
// below it (itself included), which is the same wherever it is used (Dado et
// al. 2016, Dolonius et al. 2017). A walk from the root adds, at each step
// down, one plus the counts of the children before the one it takes.
#include <cstdint>
#include <vector>

#include "core/dag.h"
#include "core/morton.h"

namespace svodag {

struct OctreeNodeCounts {
  // interior[l][offset]: the count of the node at word `offset` of level l
  // (0 at the words that are child references).
  std::vector<std::vector<uint64_t>> interior;
  std::vector<uint64_t> leaves;  // per brick
  uint64_t total() const;        // the root's: the octree's node count (0 when empty)
};

// The octree nodes of a brick (itself, its non-empty 2x2x2 octants, its voxels).
uint64_t brickNodeCount(uint64_t mask);

// Bottom-up over the levels; assumes a structurally valid DAG.
OctreeNodeCounts countOctreeNodes(const DagView& dag);

// The pre-order index of the octree node at `level` (0 = root, dag.depth =
// voxels) whose cell on that level is `cell` (coordinates in [0, 2^level)),
// found by one walk from the root; -1 when the octree has no node there.
int64_t octreeNodeIndex(const DagView& dag, const OctreeNodeCounts& counts, int level,
                        VoxelCoord cell);

}  // namespace svodag
