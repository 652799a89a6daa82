#include "formats/compact_walk.h"

#include <algorithm>
#include <bit>
#include <cstring>

#include "core/symmetry.h"

namespace svodag {

namespace {

// The levels lie in a mapped file, validated but rewritten in place since (`cp` over it,
// `rsync --inplace`): a fault of the new bytes is passed over and every index below is
// bounded, so the walk stays within the levels and ends; the owner's throwIfChanged() then
// voids its result (exit 5, where it was exit 70 or a write past the counts).
void changedSinceValidation(uint64_t, const char*) {}

uint64_t leafAt(std::span<const uint8_t> leaves, uint64_t index) {
  uint64_t mask = 0;
  if (index < leaves.size() / 8) std::memcpy(&mask, leaves.data() + 8 * index, 8);
  return mask;
}

// A transform of a changed file may lie past the 48 the tables hold.
size_t inTables(uint64_t transform) { return transform < 48 ? size_t(transform) : 0; }

// The stored octant each real octant comes from under each transform, and composition.
struct Tables {
  std::array<std::array<uint8_t, 8>, 48> octantFrom{};
  std::array<std::array<uint8_t, 48>, 48> compose{};
  Tables() {
    for (int t = 0; t < 48; ++t) {
      for (int o = 0; o < 8; ++o)
        octantFrom[t][o] = uint8_t(transformOctant(inverseTransform(t), o));
      for (int u = 0; u < 48; ++u) compose[t][u] = uint8_t(composeTransforms(t, u));
    }
  }
};

}  // namespace

TreeCounts countCompactTree(int depth, const std::vector<std::span<const uint8_t>>& levels) {
  // A transform moves a subtree's nodes, never adds any: the plain tree's
  // counts are the paths to each stored node, as countTree counts them.
  const int tbits = transformBits(SymmetryGroup(levels[0][3]));
  TreeCounts counts;
  std::vector<uint64_t> paths{1};  // per node of the level, in stored order
  for (int l = 0; l + 2 < depth; ++l) {
    const bool childIsLeaf = l + 3 == depth;
    std::vector<uint64_t> startsBelow;  // the level below's node offsets, ascending
    if (!childIsLeaf)
      walkCompactNodes(
          levels[size_t(l) + 1], changedSinceValidation,
          [&](uint64_t at) { startsBelow.push_back(at); }, [](uint64_t, uint64_t) {});
    std::vector<uint64_t> below(childIsLeaf ? levels.back().size() / 8 : startsBelow.size(), 0);
    int64_t node = -1;  // the index of the node walked, in stored order
    uint64_t levelNodes = 0;
    const auto pathsOf = [&](int64_t n) { return size_t(n) < paths.size() ? paths[size_t(n)] : 0; };
    walkCompactNodes(
        levels[size_t(l)], changedSinceValidation, [&](uint64_t) { levelNodes += pathsOf(++node); },
        [&](uint64_t, uint64_t value) {
          const uint64_t position = value >> tbits;
          const uint64_t child =
              childIsLeaf
                  ? position
                  : uint64_t(std::lower_bound(startsBelow.begin(), startsBelow.end(), position) -
                             startsBelow.begin());
          if (child < below.size()) below[child] += pathsOf(node);
        },
        levels[size_t(l) + 1], childIsLeaf);
    counts.svoNodesPerLevel.push_back(levelNodes);
    paths = std::move(below);
  }
  uint64_t leafNodes = 0;
  for (size_t i = 0; i < paths.size(); ++i) {
    leafNodes += paths[i];
    counts.voxels += paths[i] * uint64_t(std::popcount(leafAt(levels.back(), i)));
  }
  counts.svoNodesPerLevel.push_back(leafNodes);
  return counts;
}

std::vector<CompactLevelCounts> countCompactLevels(
    const std::vector<std::span<const uint8_t>>& levels) {
  std::vector<CompactLevelCounts> out(levels.size());
  for (size_t l = 0; l < levels.size(); ++l) {
    CompactLevelCounts& counts = out[l];
    counts.bytes = levels[l].size();
    if (l + 1 == levels.size()) {
      counts.leaves = true;
      counts.nodes = levels[l].size() / 8;
      continue;
    }
    const CompactLevelView view(levels[l]);
    counts.layout = levels[l][compact::kLayoutByte];
    for (int code = 1; code < 4; ++code) counts.widths[size_t(code)] = view.width(code);
    walkCompactNodes(
        levels[l], changedSinceValidation, [&](uint64_t) { ++counts.nodes; },
        [&](uint64_t, uint64_t, int, int code) { ++counts.references[size_t(code)]; });
  }
  return out;
}

VoxelSet decodeCompactDag(int depth, const std::vector<std::span<const uint8_t>>& levels,
                          uint64_t maxNodes) {
  static const Tables tables;
  VoxelSet set;
  set.depth = depth;
  const std::vector<CompactLevelView> views = compactLevelViews(levels);
  const int tbits = transformBits(SymmetryGroup(views[0].group()));
  const uint64_t transformMask = (uint64_t{1} << tbits) - 1;
  const std::span<const uint8_t> leaves = levels.back();
  // Real octants in order, so the bricks come out in Morton order (canonical).
  uint64_t nodesLeft = maxNodes;  // bytes changed since validation may hold every path
  auto visit = [&](auto& self, size_t l, uint64_t at, int t, uint64_t key) -> void {
    if (nodesLeft == 0) return;
    --nodesLeft;
    const CompactLevelView& view = views[l];
    const uint32_t header = view.header(at);
    for (int o = 0; o < 8; ++o) {
      const int stored = tables.octantFrom[size_t(t)][size_t(o)];
      if ((header >> (2 * stored) & 3) == 0) continue;
      const uint64_t value = view.reference(at, header, stored);
      const int child = tables.compose[size_t(t)][inTables(value & transformMask)];
      if (l + 1 == views.size()) {
        if (nodesLeft == 0) return;
        --nodesLeft;
        set.bricks.push_back(
            {key << 3 | uint64_t(o), transformBrick(child, leafAt(leaves, value >> tbits))});
      } else
        self(self, l + 1, value >> tbits, child, key << 3 | uint64_t(o));
    }
  };
  visit(visit, 0, 0, int(inTables(uint64_t(views[0].rootTransform()))), 0);
  return set;
}

}  // namespace svodag
