#pragma once
// The DAG reduced under a group of cube symmetries (Villanueva et al. 2016
// for the reflections; docs/compact.md): subtrees equal up to a reflection
// or axis permutation are stored once, and each child reference carries the
// transform that maps the stored node onto the child.
//
// A cube transform t (0 <= t < 48) is an axis permutation followed by
// reflections: t = 8*permutation + reflections, coordinate i of the result is
// coordinate perm[i] of the input, mirrored (n-1-c) when bit i of
// `reflections` is set. Transforms 0..7 are the reflections alone, so the
// reflection group is a prefix of the full one.
//
// Canonical form, level by level from the leaves up: every stored node is the
// least of its class (leaves by mask; interior nodes by child mask, then
// (child, transform) pairs in octant order as child << 8 | transform), each
// level sorted strictly ascending, every node below the root referenced, and
// every transform the least of those that give the same subtree (a node that
// is its own mirror image can be reached by several). So the reduced DAG, and
// every byte encoded from it, depends only on the voxel set and the group.
#include <array>
#include <bit>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/dag.h"

namespace svodag {

enum class SymmetryGroup : uint8_t {
  Reflections = 8,  // the 8 mirror images (SSVDAG)
  Full = 48,        // the 48 axis permutations with reflections
};
inline int groupSize(SymmetryGroup group) { return int(group); }

// The children of a child mask, from a table: std::popcount is a library
// call on the x86-64 baseline (no POPCNT), and the reduction asks per node.
inline constexpr std::array<uint8_t, 256> kChildCounts = [] {
  std::array<uint8_t, 256> counts{};
  for (int m = 0; m < 256; ++m) counts[m] = uint8_t(std::popcount(unsigned(m)));
  return counts;
}();
inline int childCount(uint8_t mask) { return kChildCounts[mask]; }

// Bits a reference needs for a transform of the group: 3 or 6.
int transformBits(SymmetryGroup group);

// The octant (x | y<<1 | z<<2) that octant `octant` moves to under t.
int transformOctant(int t, int octant);
// The 4x4x4 brick (Morton bit order, docs/format.md section 2) under t, and
// the bit that bit `bit` of a brick moves to.
uint64_t transformBrick(int t, uint64_t mask);
int transformBrickBit(int t, int bit);
// compose(a, b) applies b first, then a.
int composeTransforms(int a, int b);
int inverseTransform(int t);

struct SymChild {
  uint32_t node = 0;      // index in the level below
  uint8_t transform = 0;  // the child is transform(node)
  friend bool operator==(const SymChild&, const SymChild&) = default;
};

struct SymLevel {
  std::vector<uint8_t> masks;  // child mask of each node
  std::vector<uint64_t>
      firstChild;  // nodes + 1 entries: node i's children are [firstChild[i], firstChild[i+1])
  std::vector<SymChild> children;  // in octant order within a node
  uint64_t nodeCount() const { return masks.size(); }
  friend bool operator==(const SymLevel&, const SymLevel&) = default;
};

struct SymDag {
  int depth = kMinDepth;
  SymmetryGroup group = SymmetryGroup::Reflections;
  uint8_t rootTransform = 0;       // the voxels are rootTransform(root node)
  std::vector<SymLevel> interior;  // depth-2 levels, root first
  std::vector<uint64_t> leaves;    // canonical brick masks, ascending
  int levelCount() const { return int(interior.size()) + 1; }
  friend bool operator==(const SymDag&, const SymDag&) = default;
};

// The canonical reduction of a canonical plain DAG (not empty) under `group`.
SymDag symmetricDagOf(const DagView& dag, SymmetryGroup group);

// One node's place in its class, the step symmetricDagOf takes for every
// plain node (and the out-of-core build, pipeline/compact_stage.h, level by
// level): the least image (the stored node), the least transform that maps
// it back onto the node, and the least image's stabilizer (a bit per transform).
struct LeafClass {
  uint64_t representative = 0;
  uint8_t transform = 0;
  uint64_t stabilizer = 0;
};
LeafClass classOfLeaf(SymmetryGroup group, uint64_t mask);
// An interior node as compared: child mask, then child << 8 | transform per
// child in octant order, zero-padded (equal masks imply equal lengths).
using SymNodeKey = std::array<uint64_t, 9>;
struct NodeClass {
  SymNodeKey representative{};
  uint8_t transform = 0;
  uint64_t stabilizer = 0;
};
// The least transform of each coset t * S for the stabilizers S met so far,
// kept for the next nodes (a level's classes have few distinct
// stabilizers, and each child of a symmetric class is normalised under
// every candidate transform). One per thread: it is written as it is read.
class CosetLeast {
 public:
  // least(S)[t]: the least transform of t * S.
  const uint8_t* least(uint64_t stabilizer);

 private:
  struct Entry {
    uint64_t stabilizer = 0;  // 0: none (a stabilizer holds the identity)
    uint8_t least[48];
  };
  std::array<Entry, 64> entries_{};
};
// `kids`: the node's children as classes of the level below (canonical
// index, transform), in octant order, and their classes' stabilizers.
// `cosets`: a cache for the children's stabilizers; none: computed each time.
NodeClass classOfNode(SymmetryGroup group, uint8_t mask, const SymChild* kids,
                      const uint64_t* kidStabilizers, CosetLeast* cosets = nullptr);

// The canonical plain DAG of the same voxels. Assumes a valid SymDag (one
// that findSymmetricMinimalityFault accepts). A few bytes of reduced DAG can
// stand for 48 times as many plain nodes: past `maxNodes` plain nodes it
// throws Error (Usage) naming `what` and the `bound` that set maxNodes.
Dag plainDagOf(const SymDag& dag, uint64_t maxNodes = UINT64_MAX, const std::string& what = "DAG",
               const std::string& bound = "the memory");

// The first fault of a SymDag that is not canonical under its group, and
// the node it is at when it is at one (a file's reader names that node's byte).
struct SymmetryFault {
  std::string what;   // empty: none; at a node, the words after its name ("is not the least ...")
  int level = -1;     // the node's level; -1: at no node (the structure, the root transform)
  bool leaf = false;  // the level is the leaves'
  uint64_t node = 0;  // its index in the level's canonical order
  // Where the node is not after the one before it (node - 1) in the sorted level.
  bool unsorted = false;

  explicit operator bool() const { return !what.empty(); }
  // The whole fault, e.g. "level 3: node 5 is not the least of its class ...",
  // "leaf level: leaf 9 is empty"; empty: none.
  std::string text() const;
};
SymmetryFault symmetricMinimalityFault(const SymDag& dag);

// Empty when `dag` is structurally valid and canonical under its group;
// otherwise symmetricMinimalityFault's text.
std::string findSymmetricMinimalityFault(const SymDag& dag);

}  // namespace svodag
