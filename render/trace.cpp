#include "render/trace.h"

#include <algorithm>
#include <bit>
#include <new>
#include <type_traits>
#include <thread>
#include <utility>
#include <vector>

#include <sys/mman.h>

#include "core/cpu_features.h"
#include "core/error.h"
#include "core/parallel.h"
#include "formats/colour_attribute.h"
#include "formats/encoding_layout.h"
#include "formats/mesh/surface_colour.h"
#include "formats/svdag.h"
#include "render/compact_trace.h"
#include "render/compact_tree.h"
#include "render/slab.h"
#include "render/traverse.h"
#include "render/traverse_wide.h"

namespace svodag {

namespace {

using detail::nonZeroBytes;
using encoding::load;

// Set bits of an 8-bit mask below `octant`, by table: the portable build
// has no POPCNT instruction, and a library call per child costs more.
constexpr std::array<uint8_t, 256> kBitCount = [] {
  std::array<uint8_t, 256> table{};
  for (int i = 0; i < 256; ++i) table[size_t(i)] = uint8_t(std::popcount(unsigned(i)));
  return table;
}();
uint32_t below(uint32_t mask, int octant) { return kBitCount[mask & ((1u << octant) - 1)]; }

// The two levels under every encoding's interior: a brick's 2x2x2 groups
// (the node is the 64-bit mask itself) and a group's voxels (the byte).
struct BrickLevels {
  static uint32_t mask(int level, int depth, uint64_t node) {
    return level == depth - 2 ? nonZeroBytes(node) : uint32_t(node);
  }
  static uint64_t child(uint64_t node, int octant) { return node >> (8 * octant) & 0xff; }
};

// An array of words in anonymous memory asked for in 2 MB pages (where the
// kernel grants transparent huge pages): the traversal's reads jump across
// up to gigabytes, and with 4 kB pages nearly every read at the fine levels
// would also miss the TLB. Zero-filled, fixed size (the owner knows it).
class HugePageWords {
 public:
  HugePageWords() = default;
  explicit HugePageWords(size_t count) {
    if (count == 0) return;
    constexpr size_t kHuge = size_t{2} << 20;
    mappedBytes_ = (count * sizeof(uint64_t) + kHuge - 1) / kHuge * kHuge + kHuge;  // room to align
    mapped_ =
        ::mmap(nullptr, mappedBytes_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (mapped_ == MAP_FAILED) throw std::bad_alloc();
    const uintptr_t aligned = (reinterpret_cast<uintptr_t>(mapped_) + kHuge - 1) / kHuge * kHuge;
    words_ = reinterpret_cast<uint64_t*>(aligned);
    ::madvise(words_, mappedBytes_ - kHuge,
              MADV_HUGEPAGE);  // a hint: without it the pages are small
  }
  HugePageWords(HugePageWords&& other) noexcept { *this = std::move(other); }
  HugePageWords& operator=(HugePageWords&& other) noexcept {
    std::swap(mapped_, other.mapped_), std::swap(mappedBytes_, other.mappedBytes_);
    std::swap(words_, other.words_);
    return *this;
  }
  ~HugePageWords() {
    if (mapped_) ::munmap(mapped_, mappedBytes_);
  }
  uint64_t& operator[](size_t i) { return words_[i]; }
  const uint64_t* data() const { return words_; }
  const uint64_t& operator[](size_t i) const { return words_[i]; }

 private:
  void* mapped_ = nullptr;
  size_t mappedBytes_ = 0;
  uint64_t* words_ = nullptr;
};

// The .svdag levels in place: a reference is a word offset in an interior
// level, then the leaf's mask. The file is mapped shared: one rewritten
// under the trace may hold references validation never saw, so each word
// read is kept within its level (out of bounds reads word 0 instead: a
// wrong picture that the caller's throwIfChanged() voids, never a fault).
class DagTree {
 public:
  using Ref = uint64_t;
  explicit DagTree(const DagView& dag)
      : depth_(dag.depth), empty_(dag.interior.empty() || dag.interior[0].empty()) {
    for (size_t l = 0; l < dag.interior.size(); ++l)
      levels_[l] = dag.interior[l].data(), words_[l] = dag.interior[l].size();
    leaves_ = dag.leaves.data();
    leafCount_ = dag.leaves.size();
  }
  int depth() const { return depth_; }
  bool empty() const { return empty_; }
  Ref root() const { return 0; }
  uint32_t mask(int level, Ref node) const {
    return level < depth_ - 2 ? childMaskOf(levels_[size_t(level)][node])
                              : BrickLevels::mask(level, depth_, node);
  }
  Ref child(int level, Ref node, uint32_t mask, int octant) const {
    if (level >= depth_ - 2) return BrickLevels::child(node, octant);
    const uint64_t at = node + 1 + below(mask, octant);
    const uint32_t ref = levels_[size_t(level)][at < words_[size_t(level)] ? at : 0];
    if (level + 1 < depth_ - 2) return ref < words_[size_t(level) + 1] ? ref : 0;
    return leaves_[ref < leafCount_ ? ref : 0];
  }

 private:
  int depth_;
  bool empty_;
  std::array<const uint32_t*, kMaxDepth> levels_{};
  std::array<uint64_t, kMaxDepth> words_{};  // each level's length
  const uint64_t* leaves_ = nullptr;
  uint64_t leafCount_ = 0;
};

// The DAG copied for tracing (DagLayout::Tracing): an interior node is a
// block of one u64 entry per child: the child's 8-bit child mask, then its
// block index (32 bits), then its slab (24 bits, render/slab.h), or, a
// level above the bricks, the brick itself. Entering a child is then one
// load (the .svdag needs the pointer, then the child's header, then the
// leaf), and the blocks are in depth-first order from the root, so a node's
// first child's block follows its own.
class TracingDagTree {
 public:
  using Ref = uint64_t;  // interior: slab << 40 | block << 8 | mask; brick levels: as BrickLevels
  static constexpr int kBlockShift = 8, kSlabShift = 40;
  static constexpr uint64_t kBlockBits = 0xffffffffu;
  explicit TracingDagTree(const DagView& dag)
      : depth_(dag.depth), empty_(dag.interior.empty() || dag.interior[0].empty()) {
    if (empty_) return;
    const std::vector<std::vector<uint32_t>> slabs = detail::nodeSlabs(dag, defaultThreadCount());
    // placed[l][w]: block + 1 of the node at word w of interior level l
    // (0: not placed yet). Each node is placed the first time it is
    // reached, then its children, depth first.
    std::vector<std::vector<uint32_t>> placed(dag.interior.size());
    for (size_t l = 1; l < dag.interior.size(); ++l) placed[l].assign(dag.interior[l].size(), 0);
    // One entry per child of every node: the words that are not headers.
    uint64_t children = 0;
    for (auto level : dag.interior) children += level.size() - interiorNodeCount(level);
    if (children >= (uint64_t{1} << 32))
      throw Error(ErrorKind::Internal, "the DAG is too large to copy for tracing");
    entries_ = HugePageWords(size_t(children));
    uint64_t used = 0;
    auto place = [&](auto& self, int level, uint32_t word) -> uint64_t {
      const size_t l = size_t(level);
      if (l > 0 && placed[l][word] != 0) return placed[l][word] - 1;
      // Every reference is kept within the level below (childWithin): the file is mapped
      // shared, and one rewritten since it was validated was read out of bounds here.
      const std::span<const uint32_t> words = dag.interior[l];
      const uint64_t below = dag.sizeBelow(l);
      const int count = std::popcount(childMaskOf(words[word]));
      const uint64_t block = used;
      if (used + uint64_t(count) > children)
        throw Error(ErrorKind::Internal, "the DAG's children outnumber its words");
      if (l > 0) placed[l][word] = uint32_t(block + 1);
      used += uint64_t(count);
      for (int i = 0; i < count; ++i) {
        const uint32_t ref = childWithin(words, word, uint64_t(i), below);
        entries_[block + size_t(i)] = level + 1 < depth_ - 2
                                          ? uint64_t(slabs[l + 1][ref]) << kSlabShift |
                                                self(self, level + 1, ref) << kBlockShift |
                                                childMaskOf(dag.interior[l + 1][ref])
                                          : dag.leaves[ref];
      }
      return block;
    };
    root_ = place(place, 0, 0) << kBlockShift | childMaskOf(dag.interior[0][0]);
    used_ = used;  // fewer than `children` only where some node is unreachable
  }
  int depth() const { return depth_; }
  bool empty() const { return empty_; }
  Ref root() const { return root_; }
  uint32_t mask(int level, Ref node) const {
    return level < depth_ - 2 ? uint32_t(node & 0xff) : BrickLevels::mask(level, depth_, node);
  }
  Ref child(int level, Ref node, uint32_t mask, int octant) const {
    if (level >= depth_ - 2) return BrickLevels::child(node, octant);
    const uint64_t entry = entries_[(node >> kBlockShift & kBlockBits) + below(mask, octant)];
    // The child's own block is what the walk reads next if it goes down
    // again: asked for now, its cache miss overlaps the arithmetic before.
    if (level + 1 < depth_ - 2) __builtin_prefetch(&entries_[entry >> kBlockShift & kBlockBits]);
    return entry;
  }
  // The slab of a child 8 or more voxels wide (render/slab.h).
  static uint32_t slab(Ref child) { return uint32_t(child >> kSlabShift); }
  uint64_t bytes() const { return used_ * sizeof(uint64_t); }
  const uint64_t* entries() const { return entries_.data(); }  // for detail::WideWalk

 private:
  int depth_;
  bool empty_;
  Ref root_ = 0;
  HugePageWords entries_;
  uint64_t used_ = 0;
};

// The SVO encodings are read through their layouts (formats/encoding_layout.h).
// Pointer-only SVO: a node holds no mask, so it is read from all eight
// child words.
class PointerSvoTree {
  using Layout = encoding::PointerSvo;

 public:
  using Ref = uint64_t;
  PointerSvoTree(std::span<const uint8_t> bytes, int depth)
      : bytes_(bytes.data()), depth_(depth), empty_(bytes.empty()) {}
  int depth() const { return depth_; }
  bool empty() const { return empty_; }
  Ref root() const { return 0; }
  uint32_t mask(int level, Ref node) const {
    if (level >= depth_ - 2) return BrickLevels::mask(level, depth_, node);
    uint32_t m = 0;
    for (int octant = 0; octant < 8; ++octant)
      m |= uint32_t(load<Layout::Word>(bytes_ + Layout::childAt(node, octant)) != Layout::kNoChild)
           << octant;
    return m;
  }
  Ref child(int level, Ref node, uint32_t, int octant) const {
    if (level >= depth_ - 2) return BrickLevels::child(node, octant);
    const uint64_t word = load<Layout::Word>(bytes_ + Layout::childAt(node, octant));
    return level + 1 < depth_ - 2 ? word : load<encoding::LeafMask>(bytes_ + Layout::leafAt(word));
  }

 private:
  const uint8_t* bytes_;
  int depth_;
  bool empty_;
};

// Mask-pointer SVO: a node's mask, and its first child's index over all
// levels (interior nodes first, then leaves).
class MaskPointerSvoTree {
  using Layout = encoding::MaskPointerSvo;

 public:
  using Ref = uint64_t;
  MaskPointerSvoTree(std::span<const uint8_t> bytes, int depth)
      : bytes_(bytes.data()), depth_(depth), empty_(bytes.empty()) {
    if (!empty_) {
      if (bytes.size() < sizeof(Layout::Header))
        throw Error(ErrorKind::Format, "mask-pointer SVO: shorter than its header");
      interiorCount_ = load<Layout::Header>(bytes_).interiorNodes;
    }
  }
  int depth() const { return depth_; }
  bool empty() const { return empty_; }
  Ref root() const { return 0; }
  uint32_t mask(int level, Ref node) const {
    return level < depth_ - 2 ? bytes_[Layout::nodeAt(node) + Layout::kMaskOffset]
                              : BrickLevels::mask(level, depth_, node);
  }
  Ref child(int level, Ref node, uint32_t mask, int octant) const {
    if (level >= depth_ - 2) return BrickLevels::child(node, octant);
    const uint64_t index =
        uint64_t(load<Layout::Index>(bytes_ + Layout::nodeAt(node) + Layout::kFirstChildOffset)) +
        below(mask, octant);
    return level + 1 < depth_ - 2
               ? index
               : load<encoding::LeafMask>(bytes_ + Layout::leafAt(interiorCount_, index));
  }

 private:
  const uint8_t* bytes_;
  int depth_;
  bool empty_;
  uint64_t interiorCount_ = 0;
};

// Breadth-first SVO: child masks only. The children of node i start at
// 1 + (set bits in the masks before i); the rank index holds that count at
// every 8th node, and one 8-byte popcount finishes it.
class BreadthFirstSvoTree {
  using Layout = encoding::BreadthFirstSvo;

 public:
  using Ref = uint64_t;
  BreadthFirstSvoTree(std::span<const uint8_t> bytes, int depth)
      : bytes_(bytes.data()), depth_(depth), empty_(bytes.empty()) {
    if (empty_) return;
    // The interior's size, level by level from the root.
    uint64_t levelStart = 0, levelCount = 1;
    for (int l = 0; l < depth - 2; ++l) {
      if (levelStart + levelCount > bytes.size())
        throw Error(ErrorKind::Format, "breadth-first SVO: masks run past the end");
      uint64_t next = 0;
      for (uint64_t i = levelStart; i < levelStart + levelCount; ++i)
        next += uint64_t(std::popcount(bytes_[Layout::maskAt(i)]));
      levelStart += levelCount;
      levelCount = next;
    }
    interiorCount_ = levelStart;
    if (bytes.size() != Layout::bytes(interiorCount_, levelCount))
      throw Error(ErrorKind::Format, "breadth-first SVO: the masks call for " +
                                         std::to_string(levelCount) + " leaves");
    rank_.resize(interiorCount_ / 8 + 1);
    uint64_t before = 0;
    for (uint64_t i = 0; i < interiorCount_; ++i) {
      if (i % 8 == 0) rank_[i / 8] = before;
      before += uint64_t(std::popcount(bytes_[Layout::maskAt(i)]));
    }
  }
  int depth() const { return depth_; }
  bool empty() const { return empty_; }
  Ref root() const { return 0; }
  uint32_t mask(int level, Ref node) const {
    return level < depth_ - 2 ? bytes_[Layout::maskAt(node)]
                              : BrickLevels::mask(level, depth_, node);
  }
  Ref child(int level, Ref node, uint32_t mask, int octant) const {
    if (level >= depth_ - 2) return BrickLevels::child(node, octant);
    // The 8 masks from node & ~7, one byte each, lie inside the buffer: the leaves follow.
    static_assert(sizeof(Layout::Mask) == 1);
    const uint64_t lowBytes = (node & 7) == 0 ? 0 : ~uint64_t{0} >> (64 - 8 * (node & 7));
    const uint64_t index =
        1 + rank_[node / 8] +
        uint64_t(std::popcount(load<uint64_t>(bytes_ + Layout::maskAt(node & ~uint64_t{7})) &
                               lowBytes)) +
        below(mask, octant);
    return level + 1 < depth_ - 2
               ? index
               : load<encoding::LeafMask>(bytes_ +
                                          Layout::leafAt(interiorCount_, index - interiorCount_));
  }
  uint64_t indexBytes() const { return rank_.size() * sizeof(uint64_t); }

 private:
  const uint8_t* bytes_;
  int depth_;
  bool empty_;
  uint64_t interiorCount_ = 0;
  std::vector<uint64_t> rank_;
};

// The cubes of level `stop` that hold voxels, merged into one box. A cube
// of level `stop` is known from its parent's mask: its Ref is not asked
// for, since at stop = depth it is a voxel, which has none (child() of a
// level depth-1 node reads a voxel group's byte as a reference).
template <class Tree>
void growBounds(const Tree& tree, int level, typename Tree::Ref node,
                const std::array<int64_t, 3>& corner, int stop, VoxelBox& box) {
  const int64_t size = int64_t{1} << (tree.depth() - level);
  if (level == stop) {  // the root, where stop is 0
    for (size_t a = 0; a < 3; ++a)
      box.lo[a] = std::min(box.lo[a], corner[a]), box.hi[a] = std::max(box.hi[a], corner[a] + size);
    return;
  }
  const uint32_t mask = tree.mask(level, node);
  for (int octant = 0; octant < 8; ++octant) {
    if (!(mask >> octant & 1)) continue;
    const std::array<int64_t, 3> c = {corner[0] + (octant & 1) * size / 2,
                                      corner[1] + (octant >> 1 & 1) * size / 2,
                                      corner[2] + (octant >> 2 & 1) * size / 2};
    if (level + 1 == stop) {
      for (size_t a = 0; a < 3; ++a)
        box.lo[a] = std::min(box.lo[a], c[a]), box.hi[a] = std::max(box.hi[a], c[a] + size / 2);
      continue;
    }
    growBounds(tree, level + 1, tree.child(level, node, mask, octant), c, stop, box);
  }
}

// Seven levels down: cubes of 1/128 of the grid's edge, found by visiting
// at most 8^7 nodes (a surface visits far fewer).
template <class Tree>
VoxelBox boundsOf(const Tree& tree) {
  if (tree.empty()) return {};
  const int64_t big = int64_t{1} << 40;
  VoxelBox box{{big, big, big}, {-big, -big, -big}};
  growBounds(tree, 0, tree.root(), {0, 0, 0}, std::min(tree.depth(), 7), box);
  return box;
}

// The least coordinate along `axis` of a set voxel (high: one past the
// greatest). Level by level it keeps the distinct nodes of the outermost
// slab that holds voxels: their children on the slab's outer half if any has
// one there, else on its inner half. No node is visited twice, so it costs
// at most the tree's nodes, and mostly the few along one face.
template <class Tree>
int64_t extremeAlong(const Tree& tree, int axis, bool high) {
  using Ref = typename Tree::Ref;
  constexpr uint32_t kLowerHalf[3] = {0x55, 0x33, 0x0f};  // octants with the axis's bit clear
  const uint32_t outer = high ? ~kLowerHalf[axis] & 0xff : kLowerHalf[axis];
  std::vector<Ref> nodes = {tree.root()}, next;
  int64_t at = 0;  // the slab's index along the axis, in cubes of this level's children
  for (int level = 0; level < tree.depth(); ++level) {
    bool outerHalf = false;
    for (const Ref node : nodes) outerHalf |= (tree.mask(level, node) & outer) != 0;
    const uint32_t half = outerHalf ? outer : ~outer & 0xff;
    at = 2 * at + (half == kLowerHalf[axis] ? 0 : 1);
    if (level + 1 == tree.depth()) break;  // the children are voxels
    next.clear();
    for (const Ref node : nodes) {
      const uint32_t mask = tree.mask(level, node);
      for (int octant = 0; octant < 8; ++octant)
        if ((mask & half) >> octant & 1) next.push_back(tree.child(level, node, mask, octant));
    }
    std::sort(next.begin(), next.end());
    next.erase(std::unique(next.begin(), next.end()), next.end());
    std::swap(nodes, next);
  }
  return high ? at + 1 : at;
}

template <class Tree>
VoxelBox occupiedBoxOf(const Tree& tree) {
  if (tree.empty()) return {};
  VoxelBox box;
  for (int a = 0; a < 3; ++a)
    box.lo[a] = extremeAlong(tree, a, false), box.hi[a] = extremeAlong(tree, a, true);
  return box;
}

VoxelBox wholeGrid(int depth) {
  const int64_t size = int64_t{1} << depth;
  return {{0, 0, 0}, {size, size, size}};
}

// The bricks of the node at `corner` (its level's cube) that meet the 8x8x8
// voxels from `lo`, into bricks[octant of the brick within them]: each node
// on the way is visited once, so the eight share their descent.
template <class Tree>
void bricksIn(const Tree& tree, int level, typename Tree::Ref node,
              const std::array<int64_t, 3>& corner, const std::array<int64_t, 3>& lo,
              std::array<uint64_t, 8>& bricks) {
  if (level == tree.depth() - 2) {  // the node is the brick's mask, or names it (tree.brick)
    uint64_t brick = node;
    if constexpr (requires { tree.brick(node); }) brick = tree.brick(node);
    bricks[size_t((corner[0] - lo[0]) / 4 + (corner[1] - lo[1]) / 4 * 2 +
                  (corner[2] - lo[2]) / 4 * 4)] = brick;
    return;
  }
  const int64_t half = int64_t{1} << (tree.depth() - level - 1);
  const uint32_t mask = tree.mask(level, node);
  for (int octant = 0; octant < 8; ++octant) {
    if (!(mask >> octant & 1)) continue;
    std::array<int64_t, 3> c;
    bool meets = true;
    for (size_t a = 0; a < 3; ++a) {
      c[a] = corner[a] + (octant >> a & 1) * half;
      meets = meets && c[a] < lo[a] + 8 && c[a] + half > lo[a];
    }
    if (meets) bricksIn(tree, level + 1, tree.child(level, node, mask, octant), c, lo, bricks);
  }
}

// Trees whose nodes are the file's own (the .svdag's levels in place, plain
// or compact): their walks' paths name the nodes the colour ranks count
// from. Each tree's node of an interior level as ColourAttribute::cellsBefore
// takes it (position and transform), and the brick a brick-level node is.
using CompactTracerTree = detail::CompactTreeOf<detail::BrickRefs::Stored>;
std::pair<uint64_t, int> colourNode(const DagTree&, uint64_t ref) { return {ref, 0}; }
std::pair<uint64_t, int> colourNode(const CompactTracerTree&, uint64_t ref) {
  return {ref >> CompactTracerTree::kTransformShift, int(ref & 63)};
}
uint64_t colourBrick(const DagTree&, uint64_t ref) { return ref; }  // the Ref is the brick
uint64_t colourBrick(const CompactTracerTree& tree, uint64_t ref) { return tree.brick(ref); }
template <class Tree>
constexpr bool kColourPaths =
    std::is_same_v<Tree, DagTree> || std::is_same_v<Tree, CompactTracerTree>;

// Each hit's cell rank from its walk's path (traverseMany's onHit), the same
// as ColourAttribute::rank from the root: the sum of cellsBefore over the
// path's nodes. Consecutive hits of a batch (neighbouring pixels) share the
// upper part of their paths, so the sums down to where their cells part
// are kept from the hit before, and only the levels below are counted.
template <class Tree>
class PathRanker {
 public:
  PathRanker(const Tree& tree, const ColourAttribute& colours) : tree_(tree), colours_(colours) {}
  template <class Stack>
  void operator()(const Stack& stack, RayHit& hit) const {
    if (hit.cubeSize < 1 || !std::has_single_bit(uint64_t(hit.cubeSize))) return;
    const int up = std::countr_zero(uint64_t(hit.cubeSize));  // levels above the voxels
    const int depth = tree_.depth(), level = depth - up, brickLevel = depth - 2;
    if (level < 0 || colours_.depth() != depth) return;
    const VoxelCoord cell{uint32_t(hit.voxel[0] >> up), uint32_t(hit.voxel[1] >> up),
                          uint32_t(hit.voxel[2] >> up)};
    const int levels = std::min(level, brickLevel);
    // before_[l] for l <= kept holds for this cell too: its octants at
    // levels 0 .. kept - 1 are the last cell's.
    int kept = 0;
    if (level == level_) {
      const uint32_t apart = (cell.x ^ last_.x) | (cell.y ^ last_.y) | (cell.z ^ last_.z);
      kept = std::min(valid_, apart == 0 ? levels : level - int(std::bit_width(apart)));
    }
    for (int l = std::max(kept, 0); l < levels; ++l) {
      const auto [position, transform] = colourNode(tree_, stack[size_t(depth - 1 - l)].ref);
      before_[size_t(l) + 1] =
          before_[size_t(l)] + colours_.cellsBefore(l, position, transform,
                                                    ColourAttribute::cellOctant(cell, level, l),
                                                    level);
    }
    level_ = level, last_ = cell, valid_ = levels;
    if (level <= brickLevel) {
      hit.rank = before_[size_t(level)];
      return;
    }
    if (const std::optional<uint64_t> r = colours_.brickRank(
            colourBrick(tree_, stack[1].ref), level, cell, before_[size_t(brickLevel)]))
      hit.rank = *r;
  }

 private:
  const Tree& tree_;
  const ColourAttribute& colours_;
  // The last hit's cell, its level, and the cells before its path's node
  // at each level l <= valid_ (before_[0] = 0).
  mutable std::array<uint64_t, kMaxDepth + 1> before_{};
  mutable VoxelCoord last_{};
  mutable int level_ = -1, valid_ = 0;
};

// `keep` holds whatever the tree points into that nobody else owns.
template <class Tree>
class TreeTracer final : public Tracer {
 public:
  TreeTracer(Tree tree, uint64_t bytes, std::shared_ptr<const void> keep = nullptr, int ways = 0)
      : keep_(std::move(keep)),
        tree_(std::move(tree)),
        bounds_(boundsOf(tree_)),
        occupied_(occupiedBoxOf(tree_)),
        bytes_(bytes),
        ways_(ways) {
    // Interleaving pays where the walk waits on memory: a structure far
    // larger than the last-level cache (tens of MB). In cache, one walk at
    // a time keeps its state in registers and is faster. The wide walk
    // (vector lanes) beats both on a beam's rays.
    constexpr uint64_t kFarPastTheCache = uint64_t{64} << 20;
    lanes_ = ways_ == 0 && hasAvx2();
    if (ways_ == 0) ways_ = bytes_ > kFarPastTheCache ? 4 : 1;
    if (ways_ < 1 || ways_ > 4)
      throw Error(ErrorKind::Usage,
                  "a tracer interleaves 1 to 4 rays, not " + std::to_string(ways_));
  }
  int depth() const override { return tree_.depth(); }
  RayHit trace(const std::array<double, 3>& origin, const std::array<double, 3>& direction,
               double tMax, double coneSlope, double tMin) const override {
    return detail::traverse(tree_, bounds_, origin, direction, tMax, coneSlope, tMin);
  }
  void traceMany(const RayBatch& rays, double tMax, double coneSlope, double tMin,
                 std::span<RayHit> hits) const override {
    if (hits.size() < rays.size())
      throw Error(ErrorKind::Internal, "traceMany: fewer hits than rays");
    if constexpr (kWide)
      if (lanes_ && coneSlope == 0 && rays.size() > detail::WideWalk<Tree>::kRaysInFlight)
        return detail::WideWalk<Tree>::run(tree_, bounds_, rays, tMax, tMin, hits.data());
    walkMany(rays, tMax, coneSlope, tMin, hits.data(), detail::NoHitHook{});
  }
  void traceManyRanked(const RayBatch& rays, double tMax, double coneSlope, double tMin,
                       std::span<RayHit> hits) const override {
    if constexpr (kColourPaths<Tree>)
      if (colours()) {
        if (hits.size() < rays.size())
          throw Error(ErrorKind::Internal, "traceMany: fewer hits than rays");
        return walkMany(rays, tMax, coneSlope, tMin, hits.data(),
                        PathRanker<Tree>(tree_, *colours()));
      }
    traceMany(rays, tMax, coneSlope, tMin, hits);
  }
  double beamStart(const std::array<double, 3>& origin,
                   const std::array<std::array<double, 3>, 4>& corners,
                   int64_t cellSize) const override {
    return detail::beamStart(tree_, bounds_, origin, corners, cellSize, lanes_);
  }
  std::optional<std::array<uint64_t, 8>> bricksAt(
      const std::array<int64_t, 3>& corner) const override {
    for (const int64_t c : corner)
      if (c % 4 != 0) throw Error(ErrorKind::Internal, "bricksAt: a corner off the bricks' grid");
    std::array<uint64_t, 8> bricks{};
    if (!tree_.empty()) bricksIn(tree_, 0, tree_.root(), {0, 0, 0}, corner, bricks);
    return bricks;
  }
  uint64_t bytes() const override { return bytes_; }
  const VoxelBox& bounds() const override { return bounds_; }
  const VoxelBox& occupied() const override { return occupied_; }

 private:
  // The tracing layout's exact rays go four at a time through the lanes of
  // AVX2 registers (detail::WideWalk), where the processor has them and no
  // interleave was asked for, in batches of more rays than its lanes hold:
  // with fewer, each lane walks one ray and then waits for the longest (a
  // pixel's 16 AO rays, short and of unequal length, go faster one at a
  // time).
  static constexpr bool kWide = std::is_same_v<Tree, TracingDagTree>;

  template <class OnHit>
  void walkMany(const RayBatch& rays, double tMax, double coneSlope, double tMin, RayHit* hits,
                const OnHit& onHit) const {
    switch (ways_) {
      case 1:
        return detail::traverseMany<Tree, 1>(tree_, bounds_, rays, tMax, coneSlope, tMin, hits,
                                             onHit);
      case 2:
        return detail::traverseMany<Tree, 2>(tree_, bounds_, rays, tMax, coneSlope, tMin, hits,
                                             onHit);
      case 3:
        return detail::traverseMany<Tree, 3>(tree_, bounds_, rays, tMax, coneSlope, tMin, hits,
                                             onHit);
      default:
        return detail::traverseMany<Tree, 4>(tree_, bounds_, rays, tMax, coneSlope, tMin, hits,
                                             onHit);
    }
  }

  std::shared_ptr<const void> keep_;
  Tree tree_;
  VoxelBox bounds_;
  VoxelBox occupied_;
  uint64_t bytes_;
  int ways_;  // rays traceMany walks at once
  // AVX2 where the processor has it and no interleave was asked for: beam
  // starts test a node's eight children in vector lanes (the same bound),
  // and the tracing layout's exact rays are walked in them (kWide).
  bool lanes_ = false;
};

// The view of a mask-pointer DAG encoding, and its leaves when they had to
// be copied to be aligned.
struct EncodedDag {
  std::vector<uint64_t> alignedLeaves;
  DagView view;
};

uint64_t dagBytes(const DagView& dag) {
  uint64_t bytes = dag.leaves.size_bytes();
  for (auto level : dag.interior) bytes += level.size_bytes();
  return bytes;
}

}  // namespace

RayHit traceRay(const DagView& dag, const std::array<double, 3>& origin,
                const std::array<double, 3>& direction, double tMax) {
  return detail::traverse(DagTree(dag), wholeGrid(dag.depth), origin, direction, tMax, 0);
}

std::unique_ptr<Tracer> makeDagTracer(const DagView& dag, DagLayout layout, int interleave) {
  if (layout == DagLayout::Tracing) {
    TracingDagTree tree(dag);
    const uint64_t bytes = tree.bytes();
    return std::make_unique<TreeTracer<TracingDagTree>>(std::move(tree), bytes, nullptr,
                                                        interleave);
  }
  return std::make_unique<TreeTracer<DagTree>>(DagTree(dag), dagBytes(dag), nullptr, interleave);
}

std::unique_ptr<Tracer> makeCompactTracer(int depth,
                                          const std::vector<std::span<const uint8_t>>& levels,
                                          int interleave) {
  uint64_t bytes = 0;
  for (auto level : levels) bytes += level.size();
  return std::make_unique<TreeTracer<CompactTracerTree>>(CompactTracerTree(depth, levels), bytes,
                                                         nullptr, interleave);
}

std::optional<std::array<float, 3>> Tracer::colourAt(const RayHit& hit) const {
  if (!colours_ || !hit.hit || hit.cubeSize < 1 || !std::has_single_bit(uint64_t(hit.cubeSize)))
    return std::nullopt;
  const int up = std::countr_zero(uint64_t(hit.cubeSize));  // levels above the voxels
  const int level = colours_->depth() - up;
  if (level < 0) return std::nullopt;
  std::optional<Srgb8> c;
  if (hit.rank != RayHit::kNoRank) {
    // From the walk's path (traceManyRanked); past the level's cells only
    // for a file rewritten under the trace, as colourAt's own check.
    if (hit.rank < colours_->cellCount(level)) c = colours_->value(level, hit.rank);
  } else {
    const VoxelCoord cell{uint32_t(hit.voxel[0] >> up), uint32_t(hit.voxel[1] >> up),
                          uint32_t(hit.voxel[2] >> up)};
    c = colours_->colourAt(level, cell);
  }
  if (!c) return std::nullopt;
  return std::array<float, 3>{srgb8ToLinear((*c)[0]), srgb8ToLinear((*c)[1]),
                              srgb8ToLinear((*c)[2])};
}

std::unique_ptr<Tracer> makeFileTracer(const SvdagContents& contents, DagLayout layout) {
  std::unique_ptr<Tracer> tracer;
  if (layout == DagLayout::InPlace && !contents.compactLevels.empty())
    tracer = makeCompactTracer(contents.dag.depth, contents.compactLevels);
  else if (contents.dag.interior.empty())
    throw Error(ErrorKind::Internal,
                "makeFileTracer: the compact levels were not expanded for the tracing layout");
  else
    tracer = makeDagTracer(contents.dag, layout);
  tracer->setColours(contents.colour);
  return tracer;
}

std::unique_ptr<Tracer> makeEncodedTracer(Encoding encoding, std::span<const uint8_t> bytes,
                                          int depth) {
  if (depth < kMinDepth || depth > kMaxDepth)
    throw Error(ErrorKind::Usage, "depth " + std::to_string(depth) + " is out of range");
  switch (encoding) {
    case Encoding::PointerSvo:
      return std::make_unique<TreeTracer<PointerSvoTree>>(PointerSvoTree(bytes, depth),
                                                          bytes.size());
    case Encoding::MaskPointerSvo:
      return std::make_unique<TreeTracer<MaskPointerSvoTree>>(MaskPointerSvoTree(bytes, depth),
                                                              bytes.size());
    case Encoding::BreadthFirstSvo: {
      BreadthFirstSvoTree tree(bytes, depth);
      const uint64_t total = bytes.size() + tree.indexBytes();
      return std::make_unique<TreeTracer<BreadthFirstSvoTree>>(std::move(tree), total);
    }
    case Encoding::MaskPointerDag: {
      auto encoded = std::make_shared<EncodedDag>();
      encoded->view = viewMaskPointerDag(bytes, depth, encoded->alignedLeaves);
      DagTree tree(encoded->view);
      return std::make_unique<TreeTracer<DagTree>>(tree, bytes.size(), std::move(encoded));
    }
  }
  throw Error(ErrorKind::Usage, "unknown encoding");
}

}  // namespace svodag
