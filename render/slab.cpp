#include "render/slab.h"

#include <algorithm>
#include <bit>
#include <thread>

namespace svodag::detail {

namespace {

// The slabs' builder: the levels below the one being done are finished.
class SlabBuilder {
 public:
  SlabBuilder(const DagView& dag, std::vector<std::vector<uint32_t>>& slabs,
              std::vector<std::vector<float>>& voxels)
      : dag_(dag), depth_(dag.depth), slabs_(slabs), voxels_(voxels) {}

  // The slab and the voxel count of the node at word `word` of interior level `level`.
  void build(int level, uint32_t word) {
    const std::span<const uint32_t> words = dag_.interior[size_t(level)];
    const uint32_t mask = childMaskOf(words[word]);
    if (level + 1 == depth_ - 2) {  // its children are bricks
      std::array<uint64_t, 8> bricks{};
      double count = 0;
      for (int i = 0, octant = 0; octant < 8; ++octant)
        if (mask >> octant & 1)
          count += double(std::popcount(
              bricks[size_t(octant)] =
                  dag_.leaves[childWithin(words, word, uint64_t(i++), dag_.leaves.size())]));
      slabs_[size_t(level)][word] = slabOfBricks(bricks);
      voxels_[size_t(level)][word] = float(count);
      return;
    }
    std::array<uint32_t, 8> children{};
    std::array<double, 8> weight{};
    double count = 0;
    for (int i = 0, octant = 0; octant < 8; ++octant)
      if (mask >> octant & 1) {
        const uint32_t ref = childWithin(words, word, uint64_t(i++), dag_.sizeBelow(size_t(level)));
        children[size_t(octant)] = slabs_[size_t(level) + 1][ref];
        count += weight[size_t(octant)] = double(voxels_[size_t(level) + 1][ref]);
      }
    voxels_[size_t(level)][word] = float(count);
    // The children's normal, then the bounds of the node's voxels along it.
    const int code = sharedNormalCode(mask, children, weight);
    if (code < 0) {
      slabs_[size_t(level)][word] = kNoSlab;
      return;
    }
    const std::array<double, 3> n = slabNormal(uint32_t(code)), minusN = {-n[0], -n[1], -n[2]};
    const double hi = largest(level, word, n), lo = -largest(level, word, minusN);
    slabs_[size_t(level)][word] = encodeSlab(uint32_t(code), lo, hi);
  }

 private:
  // A part of the node being bounded: a descendant (an interior node, or a
  // brick) at `offset` in the node's units, `scale` of its width.
  struct Part {
    int level;
    uint32_t ref;
    std::array<double, 3> offset;
    double scale;
    double upper,
        lower;  // bounds on n.x over its voxels (lower: some voxel's n.x is at least this)
  };

  // An upper bound on n.x over the voxels of the node (x in its units),
  // within kTolerance of the largest: a depth-first search of its
  // descendants, the most promising first, that drops a part whose bound
  // is no more than kTolerance above a value some voxel is known to reach,
  // takes a part's bound as it is once it is that close to the part's own
  // lower bound (or the search has opened kBudget parts), and reads the
  // voxels of the bricks it reaches.
  double largest(int level, uint32_t word, const std::array<double, 3>& n) {
    constexpr double kTolerance = 0.5 / 63;
    constexpr int kBudget = 2;
    const double cornerLift = std::max(n[0], 0.0) + std::max(n[1], 0.0) +
                              std::max(n[2], 0.0);  // a voxel's farthest corner
    double reached = -std::numeric_limits<double>::infinity(), accepted = reached;
    int opened = 0;
    stack_.clear();
    auto pushChildren = [&](int l, uint32_t w, const std::array<double, 3>& offset, double scale) {
      const std::span<const uint32_t> words = dag_.interior[size_t(l)];
      const uint32_t mask = childMaskOf(words[w]);
      const size_t first = stack_.size();
      const double half = scale * 0.5;
      for (int i = 0, octant = 0; octant < 8; ++octant) {
        if (!(mask >> octant & 1)) continue;
        Part part{l + 1,  childWithin(words, w, uint64_t(i++), dag_.sizeBelow(size_t(l))),
                  offset, half,
                  0,      0};
        for (int a = 0; a < 3; ++a) part.offset[size_t(a)] += half * double(octant >> a & 1);
        const double at = n[0] * part.offset[0] + n[1] * part.offset[1] + n[2] * part.offset[2];
        if (part.level == depth_ - 2) {  // a brick: its box
          part.upper = at + half * cornerLift;
          part.lower = -std::numeric_limits<double>::infinity();
        } else {
          const Slab slab = decodeSlab(slabs_[size_t(part.level)][part.ref]);
          double least;
          part.upper = at + half * largestInSlab(n, slab, &least);
          part.lower = at + half * least;
        }
        stack_.push_back(part);
      }
      // The most promising on top (an insertion sort: at most eight).
      for (size_t i = first + 1; i < stack_.size(); ++i)
        for (size_t k = i; k > first && stack_[k - 1].upper > stack_[k].upper; --k)
          std::swap(stack_[k - 1], stack_[k]);
    };
    pushChildren(level, word, {0, 0, 0}, 1.0);
    while (!stack_.empty()) {
      const Part part = stack_.back();
      stack_.pop_back();
      if (part.upper <= reached + kTolerance) continue;
      if (part.level == depth_ - 2) {
        const double unit = part.scale * 0.25;  // a voxel's width
        for (uint64_t bits = dag_.leaves[part.ref]; bits != 0; bits &= bits - 1) {
          const auto& [x, y, z] = kBrickVoxel[size_t(std::countr_zero(bits))];
          reached = std::max(reached, n[0] * part.offset[0] + n[1] * part.offset[1] +
                                          n[2] * part.offset[2] +
                                          unit * (n[0] * x + n[1] * y + n[2] * z + cornerLift));
        }
        continue;
      }
      reached = std::max(reached, part.lower);
      if (part.upper - part.lower <= kTolerance || opened >= kBudget) {
        accepted = std::max(accepted, part.upper);
        continue;
      }
      ++opened;
      pushChildren(part.level, part.ref, part.offset, part.scale);
    }
    // Some voxel reaches `reached`; what was dropped lies below reached + kTolerance.
    return std::max(accepted, reached + kTolerance);
  }

  const DagView& dag_;
  int depth_;
  std::vector<std::vector<uint32_t>>& slabs_;
  std::vector<std::vector<float>>& voxels_;
  std::vector<Part> stack_;
};

}  // namespace

std::vector<std::vector<uint32_t>> nodeSlabs(const DagView& dag, int threads) {
  std::vector<std::vector<uint32_t>> slabs(dag.interior.size());
  if (dag.interior.empty()) return slabs;
  std::vector<std::vector<float>> voxels(
      dag.interior.size());  // per node, for the children's normals
  for (size_t l = 1; l < dag.interior.size(); ++l) slabs[l].assign(dag.interior[l].size(), kNoSlab);
  threads = std::max(1, threads);
  for (int level = int(dag.interior.size()) - 1; level >= 1; --level) {
    const std::span<const uint32_t> words = dag.interior[size_t(level)];
    voxels[size_t(level)].assign(words.size(), 0);
    std::vector<uint32_t> nodes;  // the words of its nodes' headers
    for (size_t w = 0; w < words.size(); w += 1 + size_t(std::popcount(childMaskOf(words[w]))))
      nodes.push_back(uint32_t(w));
    auto work = [&](size_t part) {  // a run of nodes each
      SlabBuilder builder(dag, slabs, voxels);
      const size_t begin = nodes.size() * part / size_t(threads),
                   end = nodes.size() * (part + 1) / size_t(threads);
      for (size_t i = begin; i < end; ++i) builder.build(level, nodes[i]);
    };
    std::vector<std::thread> workers;
    for (int t = 1; t < threads; ++t) workers.emplace_back(work, size_t(t));
    work(0);
    for (auto& worker : workers) worker.join();
    if (size_t(level) + 1 < voxels.size()) voxels[size_t(level) + 1] = {};  // no longer needed
  }
  return slabs;
}

}  // namespace svodag::detail
