#include "core/octree_index.h"

#include <bit>

namespace svodag {

uint64_t OctreeNodeCounts::total() const {
  if (!interior.empty()) return interior[0].empty() ? 0 : interior[0][0];
  return 0;
}

uint64_t brickNodeCount(uint64_t mask) {
  uint64_t count = 1 + uint64_t(std::popcount(mask));
  for (int octant = 0; octant < 8; ++octant) count += (mask >> (8 * octant) & 0xff) != 0;
  return count;
}

OctreeNodeCounts countOctreeNodes(const DagView& dag) {
  OctreeNodeCounts counts;
  counts.leaves.reserve(dag.leaves.size());
  for (uint64_t mask : dag.leaves) counts.leaves.push_back(brickNodeCount(mask));
  counts.interior.resize(dag.interior.size());
  for (int l = int(dag.interior.size()) - 1; l >= 0; --l) {
    const auto words = dag.interior[size_t(l)];
    const std::vector<uint64_t>& below =
        size_t(l) + 1 == dag.interior.size() ? counts.leaves : counts.interior[size_t(l) + 1];
    std::vector<uint64_t>& here = counts.interior[size_t(l)];
    here.assign(words.size(), 0);
    for (size_t at = 0; at < words.size();) {
      const int children = std::popcount(childMaskOf(words[at]));
      uint64_t sum = 1;
      for (int c = 0; c < children; ++c) sum += below[words[at + 1 + size_t(c)]];
      here[at] = sum;
      at += 1 + size_t(children);
    }
  }
  return counts;
}

int64_t octreeNodeIndex(const DagView& dag, const OctreeNodeCounts& counts, int level,
                        VoxelCoord cell) {
  if (level < 0 || level > dag.depth || counts.total() == 0) return -1;
  // The octant taken at step s (from level s to s + 1) is bit (level - 1 - s) of each coordinate.
  auto octantAt = [&](int step) {
    const int bit = level - 1 - step;
    return int((cell.x >> bit & 1) | (cell.y >> bit & 1) << 1 | (cell.z >> bit & 1) << 2);
  };
  uint64_t index = 0, ref = 0;
  const int brickLevel = dag.depth - 2;
  for (int l = 0; l < std::min(level, brickLevel); ++l) {
    const auto words = dag.interior[size_t(l)];
    const std::vector<uint64_t>& below =
        size_t(l) + 1 == dag.interior.size() ? counts.leaves : counts.interior[size_t(l) + 1];
    const uint32_t mask = childMaskOf(words[ref]);
    const int octant = octantAt(l);
    if (!(mask >> octant & 1)) return -1;
    index += 1;
    const int slot = std::popcount(mask & ((1u << octant) - 1));
    for (int c = 0; c < slot; ++c) index += below[words[ref + 1 + size_t(c)]];
    ref = words[ref + 1 + size_t(slot)];
  }
  if (level <= brickLevel) return int64_t(index);
  // Inside the brick: its octants (8 bits each), then the voxels of one.
  const uint64_t mask = dag.leaves[ref];
  const int octant = octantAt(brickLevel);
  const uint64_t byte = mask >> (8 * octant) & 0xff;
  if (byte == 0) return -1;
  index += 1;
  for (int o = 0; o < octant; ++o)
    if (const uint64_t b = mask >> (8 * o) & 0xff; b != 0) index += 1 + uint64_t(std::popcount(b));
  if (level == brickLevel + 1) return int64_t(index);
  const int voxel = octantAt(brickLevel + 1);
  if (!(byte >> voxel & 1)) return -1;
  return int64_t(index + 1 + uint64_t(std::popcount(byte & ((1u << voxel) - 1))));
}

}  // namespace svodag
