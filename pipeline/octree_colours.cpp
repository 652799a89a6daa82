#include "pipeline/octree_colours.h"

#include <array>
#include <bit>

#include "core/error.h"
#include "formats/mesh/surface_colour.h"

namespace svodag {

const uint8_t* linear16ToSrgb8Table() {
  // Every 16-bit value's code, made once: a pow per channel per cell was a
  // fifth of a coloured build's time.
  static const std::array<uint8_t, 65536> table = [] {
    std::array<uint8_t, 65536> t{};
    for (size_t i = 0; i < t.size(); ++i) t[i] = linearToSrgb8(float(double(i) / 65535.0));
    return t;
  }();
  return table.data();
}

uint8_t linear16ToSrgb8(uint16_t value) { return linear16ToSrgb8Table()[value]; }

VoxelLinearColours voxelColoursOf(const VoxelSet& set, const std::vector<ColourSum>& sums) {
  VoxelLinearColours out;
  const uint64_t count = set.voxelCount();
  out.rgb.assign(count, {0, 0, 0});
  out.known.assign(count, 0);
  size_t s = 0;
  uint64_t index = 0;
  for (const Brick& brick : set.bricks)
    for (uint64_t bits = brick.mask; bits; bits &= bits - 1, ++index) {
      const uint64_t key = brick.key << 6 | uint64_t(std::countr_zero(bits));
      while (s < sums.size() && sums[s].key < key) ++s;
      if (s < sums.size() && sums[s].key == key)
        out.rgb[index] = meanColour(sums[s]), out.known[index] = 1;
    }
  return out;
}

namespace {

struct Sum {
  uint64_t rgb[3] = {0, 0, 0};
  uint64_t known = 0;
  void add(const Sum& o) {
    for (int k = 0; k < 3; ++k) rgb[k] += o.rgb[k];
    known += o.known;
  }
};

// Two walks over the octree in pre-order: the first sums each node's known
// voxels (post-order), the second fills the unknown from above.
class Builder {
 public:
  Builder(const DagView& dag, const VoxelLinearColours& voxels, uint64_t total)
      : dag_(dag), voxels_(voxels), linear_(total), known_(total, 0) {}

  std::vector<Srgb8> build() {
    uint64_t node = 0, voxel = 0;
    sumNode(0, 0, node, voxel);
    if (voxel != voxels_.rgb.size())
      throw Error(ErrorKind::Internal, "octree colours: " + std::to_string(voxels_.rgb.size()) +
                                           " voxel colours for " + std::to_string(voxel) +
                                           " voxels");
    std::vector<Srgb8> out(linear_.size());
    // The root without any colour: white, the colour of a surface without one.
    node = 0;
    fillNode(0, 0, node, {65535, 65535, 65535}, out);
    return out;
  }

 private:
  void setNode(uint64_t index, const Sum& sum) {
    if (sum.known == 0) return;
    for (int k = 0; k < 3; ++k)
      linear_[index][size_t(k)] = uint16_t((sum.rgb[k] + sum.known / 2) / sum.known);
    known_[index] = 1;
  }

  Sum voxelSum(uint64_t& voxel, uint64_t& node) {
    Sum s;
    if (voxels_.known[voxel]) {
      for (int k = 0; k < 3; ++k) s.rgb[k] = voxels_.rgb[voxel][size_t(k)];
      s.known = 1;
    }
    setNode(node++, s);
    ++voxel;
    return s;
  }

  Sum sumNode(int level, uint64_t ref, uint64_t& node, uint64_t& voxel) {
    const uint64_t index = node++;
    Sum total;
    if (level == dag_.levelCount() - 1) {
      const uint64_t mask = dag_.leaves[ref];
      for (int octant = 0; octant < 8; ++octant) {
        const uint64_t byte = mask >> (8 * octant) & 0xff;
        if (!byte) continue;
        const uint64_t octantIndex = node++;
        Sum part;
        for (uint64_t bits = byte; bits; bits &= bits - 1) part.add(voxelSum(voxel, node));
        setNode(octantIndex, part);
        total.add(part);
      }
    } else {
      const auto words = dag_.interior[size_t(level)];
      const int children = std::popcount(childMaskOf(words[ref]));
      for (int c = 0; c < children; ++c)
        total.add(sumNode(level + 1, words[ref + 1 + size_t(c)], node, voxel));
    }
    setNode(index, total);
    return total;
  }

  void put(uint64_t index, std::array<uint16_t, 3>& colour, std::vector<Srgb8>& out) {
    if (known_[index]) colour = linear_[index];
    for (int k = 0; k < 3; ++k) out[index][size_t(k)] = linear16ToSrgb8(colour[size_t(k)]);
  }

  // The second walk hands each node's colour down to the unknown below it.
  void fillNode(int level, uint64_t ref, uint64_t& node, std::array<uint16_t, 3> colour,
                std::vector<Srgb8>& out) {
    put(node++, colour, out);
    if (level == dag_.levelCount() - 1) {
      const uint64_t mask = dag_.leaves[ref];
      for (int octant = 0; octant < 8; ++octant) {
        const uint64_t byte = mask >> (8 * octant) & 0xff;
        if (!byte) continue;
        std::array<uint16_t, 3> octantColour = colour;
        put(node++, octantColour, out);
        for (uint64_t bits = byte; bits; bits &= bits - 1) {
          std::array<uint16_t, 3> voxelColour = octantColour;
          put(node++, voxelColour, out);
        }
      }
      return;
    }
    const auto words = dag_.interior[size_t(level)];
    const int children = std::popcount(childMaskOf(words[ref]));
    for (int c = 0; c < children; ++c)
      fillNode(level + 1, words[ref + 1 + size_t(c)], node, colour, out);
  }

  const DagView& dag_;
  const VoxelLinearColours& voxels_;
  std::vector<std::array<uint16_t, 3>> linear_;
  std::vector<uint8_t> known_;
};

}  // namespace

std::vector<Srgb8> octreeColours(const DagView& dag, const OctreeNodeCounts& counts,
                                 const VoxelLinearColours& voxels) {
  if (counts.total() == 0) return {};
  return Builder(dag, voxels, counts.total()).build();
}

}  // namespace svodag
