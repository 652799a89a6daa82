#include "core/dag.h"

#include <algorithm>
#include <bit>

#include "core/error.h"
#include "core/machine_memory.h"

namespace svodag {

DagView Dag::view() const {
  DagView v;
  v.depth = depth;
  for (const auto& level : interior) v.interior.emplace_back(level);
  v.leaves = leaves;
  return v;
}

uint64_t interiorNodeCount(std::span<const uint32_t> words) {
  uint64_t count = 0;
  for (size_t at = 0; at < words.size(); at += 1 + std::popcount(childMaskOf(words[at]))) ++count;
  return count;
}

std::vector<uint64_t> dagNodesPerLevel(const DagView& dag) {
  std::vector<uint64_t> counts;
  for (auto words : dag.interior) counts.push_back(interiorNodeCount(words));
  counts.push_back(dag.leaves.size());
  return counts;
}

TreeCounts countTree(const DagView& dag) {
  TreeCounts counts;
  if (dag.interior.empty() || dag.interior[0].empty()) {
    counts.svoNodesPerLevel.assign(dag.levelCount(), 0);
    return counts;
  }
  // paths[ref]: paths from the root to the node at reference `ref` of the level.
  std::vector<uint64_t> paths{1};
  for (int l = 0; l + 1 < dag.levelCount(); ++l) {
    auto words = dag.interior[l];
    const bool childIsLeaf = l + 2 == dag.levelCount();
    std::vector<uint64_t> childPaths(childIsLeaf ? dag.leaves.size() : dag.interior[l + 1].size(),
                                     0);
    uint64_t levelNodes = 0;
    for (size_t at = 0; at < words.size();) {
      const int children = std::popcount(childMaskOf(words[at]));
      levelNodes += paths[at];
      for (int c = 0; c < children; ++c) childPaths[words[at + 1 + c]] += paths[at];
      at += 1 + children;
    }
    counts.svoNodesPerLevel.push_back(levelNodes);
    paths = std::move(childPaths);
  }
  uint64_t leafNodes = 0;
  for (size_t i = 0; i < dag.leaves.size(); ++i) {
    leafNodes += paths[i];
    counts.voxels += paths[i] * std::popcount(dag.leaves[i]);
  }
  counts.svoNodesPerLevel.push_back(leafNodes);
  return counts;
}

namespace {

void decodeNode(const DagView& dag, int level, uint64_t ref, uint64_t key,
                std::vector<Brick>& out) {
  if (level == dag.levelCount() - 1) {
    out.push_back({key, dag.leaves[ref]});
    return;
  }
  auto words = dag.interior[level];
  const uint32_t mask = childMaskOf(words[ref]);
  int slot = 0;
  for (int octant = 0; octant < 8; ++octant)
    if (mask >> octant & 1)
      decodeNode(dag, level + 1, words[ref + 1 + slot++], key << 3 | octant, out);
}

}  // namespace

VoxelSet decodeDag(const DagView& dag) {
  VoxelSet set;
  set.depth = dag.depth;
  if (!dag.interior.empty() && !dag.interior[0].empty()) decodeNode(dag, 0, 0, 0, set.bricks);
  return set;
}

Svo svoOfDag(const DagView& dag) {
  Svo svo;
  svo.depth = dag.depth;
  svo.interior.resize(dag.interior.size());
  if (dag.interior.empty() || dag.interior[0].empty()) return svo;
  // The references of one level's nodes, in the tree's order (breadth
  // first, children in octant order, as buildSvo numbers them); the last
  // interior level's children go straight to the leaves.
  std::vector<uint32_t> level{0}, next;
  for (size_t l = 0; l < dag.interior.size(); ++l) {
    const std::span<const uint32_t> words = dag.interior[l];
    const bool last = l + 1 == dag.interior.size();
    std::vector<SvoNode>& nodes = svo.interior[l];
    nodes.reserve(level.size());
    // The next level's size first: every vector is allocated once, at its
    // size (at 65536³ the leaves alone take gigabytes; a vector that grows
    // holds its old buffer beside the new one).
    uint64_t children = 0;
    for (const uint32_t ref : level) children += uint64_t(std::popcount(childMaskOf(words[ref])));
    next.clear();
    if (last)
      svo.leaves.reserve(size_t(children));
    else
      next.reserve(size_t(children));
    for (const uint32_t ref : level) {
      const uint32_t mask = childMaskOf(words[ref]);
      const uint64_t first = last ? svo.leaves.size() : next.size();
      if (first > UINT32_MAX)
        throw Error(ErrorKind::Usage,
                    "octree level " + std::to_string(l + 1) + " exceeds 2^32 nodes");
      nodes.push_back({uint32_t(first), uint8_t(mask)});
      for (int i = 0, count = std::popcount(mask); i < count; ++i) {
        if (last)
          svo.leaves.push_back(dag.leaves[words[ref + 1 + size_t(i)]]);
        else
          next.push_back(words[ref + 1 + size_t(i)]);
      }
    }
    level.swap(next);
    next = std::vector<uint32_t>();  // the level before: let go before the next is allocated
  }
  return svo;
}

void checkDecodableInMemory(const DagView& dag, const std::string& what, double bytesPerBrick) {
  const double bricks = double(countTree(dag).svoNodesPerLevel.back());
  const MachineMemory memory = machineMemory();
  const double needed = bricks * bytesPerBrick;
  if (needed > 0.5 * double(memory.bytes))
    throw Error(ErrorKind::Usage, what + ": its " + std::to_string(uint64_t(bricks)) +
                                      " bricks would need " +
                                      std::to_string(uint64_t(needed / (1 << 30))) +
                                      " GiB to decode, more than half of " + memory.source + ", " +
                                      std::to_string(memory.bytes >> 30) + " GiB");
}

std::string findMinimalityFault(const DagView& dag) {
  const int levels = dag.levelCount();
  std::vector<std::vector<bool>> referenced(levels);
  for (int l = 1; l < levels - 1; ++l) referenced[l].assign(dag.interior[l].size(), false);
  referenced[levels - 1].assign(dag.leaves.size(), false);

  for (int l = 0; l + 1 < levels; ++l) {
    auto words = dag.interior[l];
    if (l == 0 && interiorNodeCount(words) != 1)
      return "level 0: the root level must hold exactly one node";
    std::span<const uint32_t> previous;
    uint64_t index = 0;
    for (size_t at = 0; at < words.size(); ++index) {
      const size_t length = 1 + std::popcount(childMaskOf(words[at]));
      std::span<const uint32_t> node = words.subspan(at, length);
      if (childMaskOf(node[0]) == 0)
        return "level " + std::to_string(l) + ": node " + std::to_string(index) + " is empty";
      if (index > 0 &&
          !std::lexicographical_compare(previous.begin(), previous.end(), node.begin(), node.end()))
        return "level " + std::to_string(l) + ": node " + std::to_string(index) +
               " is not after node " + std::to_string(index - 1) +
               " (levels must be sorted and hold no two equal nodes)";
      for (size_t c = 1; c < length; ++c) referenced[l + 1][node[c]] = true;
      previous = node;
      at += length;
    }
  }
  for (size_t i = 0; i < dag.leaves.size(); ++i) {
    if (dag.leaves[i] == 0) return "leaf level: leaf " + std::to_string(i) + " is empty";
    if (i > 0 && dag.leaves[i - 1] >= dag.leaves[i])
      return "leaf level: leaf " + std::to_string(i) + " is not after leaf " +
             std::to_string(i - 1) + " (levels must be sorted and hold no two equal nodes)";
  }
  for (int l = 1; l < levels; ++l) {
    const bool leafLevel = l == levels - 1;
    uint64_t index = 0;
    if (leafLevel) {
      for (size_t i = 0; i < dag.leaves.size(); ++i)
        if (!referenced[l][i])
          return "leaf level: leaf " + std::to_string(i) + " is never referenced";
    } else {
      auto words = dag.interior[l];
      for (size_t at = 0; at < words.size();
           at += 1 + std::popcount(childMaskOf(words[at])), ++index)
        if (!referenced[l][at])
          return "level " + std::to_string(l) + ": node " + std::to_string(index) +
                 " is never referenced";
    }
  }
  return {};
}

}  // namespace svodag
