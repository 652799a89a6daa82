#include "core/reduce.h"

#include <xxhash.h>

#include <algorithm>
#include <bit>
#include <numeric>

#include "core/error.h"

namespace svodag {

uint64_t defaultNodeHash(std::span<const uint32_t> node) {
  return XXH3_64bits(node.data(), node.size_bytes());
}

namespace {

// Distinct nodes of one level, each stored once in a flat word buffer.
// Open addressing over node ids; a probe compares full content.
class NodeTable {
 public:
  NodeTable(size_t expectedNodes, NodeHash hash) : hash_(hash) {
    size_t capacity = 16;
    while (capacity < expectedNodes * 2) capacity *= 2;
    slots_.assign(capacity, kEmpty);
  }

  // The id of the node with this content, adding it when it is new.
  uint32_t intern(std::span<const uint32_t> node) {
    const size_t mask = slots_.size() - 1;
    for (size_t slot = hash_(node) & mask;; slot = (slot + 1) & mask) {
      const uint32_t id = slots_[slot];
      if (id == kEmpty) {
        if (starts_.size() >= UINT32_MAX - 1) throw Error(ErrorKind::Usage, "a DAG level exceeds 2^32 nodes");
        slots_[slot] = static_cast<uint32_t>(starts_.size());
        starts_.push_back(words_.size());
        words_.insert(words_.end(), node.begin(), node.end());
        return slots_[slot];
      }
      if (std::ranges::equal(content(id), node)) return id;
    }
  }

  size_t size() const { return starts_.size(); }

  std::span<const uint32_t> content(uint32_t id) const {
    const size_t end = id + 1 < starts_.size() ? starts_[id + 1] : words_.size();
    return std::span<const uint32_t>(words_).subspan(starts_[id], end - starts_[id]);
  }

 private:
  static constexpr uint32_t kEmpty = UINT32_MAX;
  NodeHash hash_;
  std::vector<uint32_t> slots_;
  std::vector<size_t> starts_;
  std::vector<uint32_t> words_;
};

// The canonical order of `count` distinct nodes under `less`: order[r] is the
// node of rank r, and rank[order[r]] == r.
template <class Less>
void sortDistinct(size_t count, Less less, std::vector<uint32_t>& order, std::vector<uint32_t>& rank) {
  order.resize(count);
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), less);
  rank.resize(count);
  for (uint32_t r = 0; r < count; ++r) rank[order[r]] = r;
}

}  // namespace

Dag reduceToDag(const Svo& svo, NodeHash hash) {
  Dag dag;
  dag.depth = svo.depth;
  dag.interior.resize(svo.interior.size());
  if (svo.interior.empty() || svo.interior[0].empty()) return dag;

  // Leaves: a brick mask is its whole content; the canonical order is by mask.
  std::vector<uint32_t> childRank;  // canonical index of every SVO node of the level below
  std::vector<uint32_t> order, rank;
  {
    NodeTable table(svo.leaves.size(), hash);
    std::vector<uint32_t> ids(svo.leaves.size());
    for (size_t i = 0; i < svo.leaves.size(); ++i) {
      const uint32_t halves[2] = {static_cast<uint32_t>(svo.leaves[i]), static_cast<uint32_t>(svo.leaves[i] >> 32)};
      ids[i] = table.intern(halves);
    }
    std::vector<uint64_t> distinct(table.size());
    for (uint32_t id = 0; id < table.size(); ++id) distinct[id] = uint64_t{table.content(id)[1]} << 32 | table.content(id)[0];
    sortDistinct(distinct.size(), [&](uint32_t a, uint32_t b) { return distinct[a] < distinct[b]; }, order, rank);
    dag.leaves.resize(distinct.size());
    for (uint32_t r = 0; r < order.size(); ++r) dag.leaves[r] = distinct[order[r]];
    childRank.resize(svo.leaves.size());
    for (size_t i = 0; i < svo.leaves.size(); ++i) childRank[i] = rank[ids[i]];
  }

  // childOffset[r]: the reference to canonical node r of the level below
  // (its index for leaves, its word offset for interior levels).
  std::vector<uint32_t> childOffset(dag.leaves.size());
  std::iota(childOffset.begin(), childOffset.end(), 0u);

  for (int l = static_cast<int>(svo.interior.size()) - 1; l >= 0; --l) {
    const std::vector<SvoNode>& level = svo.interior[l];
    NodeTable table(level.size(), hash);
    std::vector<uint32_t> ids(level.size());
    uint32_t node[9];
    for (size_t i = 0; i < level.size(); ++i) {
      const int children = std::popcount(level[i].childMask);
      node[0] = level[i].childMask;
      for (int c = 0; c < children; ++c) node[1 + c] = childRank[level[i].firstChild + c];
      ids[i] = table.intern(std::span<const uint32_t>(node, 1 + children));
    }
    // Sorting by child rank equals sorting by child reference: the child
    // level is already in canonical order and its offsets grow with rank.
    sortDistinct(table.size(), [&](uint32_t a, uint32_t b) {
      auto ca = table.content(a), cb = table.content(b);
      return std::lexicographical_compare(ca.begin(), ca.end(), cb.begin(), cb.end());
    }, order, rank);
    std::vector<uint32_t>& words = dag.interior[l];
    std::vector<uint32_t> offset(order.size());
    for (uint32_t r = 0; r < order.size(); ++r) {
      auto c = table.content(order[r]);
      if (words.size() > UINT32_MAX - 9) throw Error(ErrorKind::Usage, "DAG level " + std::to_string(l) + " exceeds 2^32 words");
      offset[r] = static_cast<uint32_t>(words.size());
      words.push_back(c[0]);
      for (size_t k = 1; k < c.size(); ++k) words.push_back(childOffset[c[k]]);
    }
    childRank.resize(level.size());
    for (size_t i = 0; i < level.size(); ++i) childRank[i] = rank[ids[i]];
    childOffset = std::move(offset);
  }
  return dag;
}

}  // namespace svodag
