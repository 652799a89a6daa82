#include "core/symmetry.h"

#include <algorithm>
#include <cstring>
#include <array>
#include <bit>
#include <numeric>

#include "core/error.h"

namespace svodag {

namespace {

constexpr int kGroupMax = 48;
constexpr int kPermutations[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2},
                                     {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};

// Coordinates (each < n) under t.
std::array<int, 3> transformCoords(int t, std::array<int, 3> c, int n) {
  const int* perm = kPermutations[t / 8];
  std::array<int, 3> out{};
  for (int i = 0; i < 3; ++i) {
    out[i] = c[perm[i]];
    if (t >> i & 1) out[i] = n - 1 - out[i];
  }
  return out;
}

// Swaps bit k and bit k + d of x for every bit k set in m.
constexpr uint64_t deltaSwap(uint64_t x, uint64_t m, int d) {
  const uint64_t t = (x ^ (x >> d)) & m;
  return x ^ t ^ (t << d);
}

// A brick's bits moved as whole words (docs/format.md section 2: bit index
// x0 | y0<<1 | z0<<2 | x1<<3 | y1<<4 | z1<<5): a mirror flips two index
// bits, an axis swap exchanges two pairs of them, each a delta swap.
struct IndexBitMove {
  uint64_t mask = 0;
  int delta = 0;
};
// Flip index bit i: positions with bit i clear, moved by 1 << i.
constexpr IndexBitMove flipOf(int i) {
  IndexBitMove m{0, 1 << i};
  for (int k = 0; k < 64; ++k)
    if (!(k >> i & 1)) m.mask |= uint64_t{1} << k;
  return m;
}
// Exchange index bits i < j: positions with bit i set and bit j clear.
constexpr IndexBitMove exchangeOf(int i, int j) {
  IndexBitMove m{0, (1 << j) - (1 << i)};
  for (int k = 0; k < 64; ++k)
    if ((k >> i & 1) && !(k >> j & 1)) m.mask |= uint64_t{1} << k;
  return m;
}
constexpr IndexBitMove kFlip[6] = {flipOf(0), flipOf(1), flipOf(2),
                                   flipOf(3), flipOf(4), flipOf(5)};
constexpr int kAxisPairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
constexpr IndexBitMove kExchange[3][2] = {{exchangeOf(0, 1), exchangeOf(3, 4)},
                                          {exchangeOf(0, 2), exchangeOf(3, 5)},
                                          {exchangeOf(1, 2), exchangeOf(4, 5)}};

uint64_t mirrorAxis(uint64_t mask, int axis) {
  mask = deltaSwap(mask, kFlip[axis].mask, kFlip[axis].delta);
  return deltaSwap(mask, kFlip[axis + 3].mask, kFlip[axis + 3].delta);
}
uint64_t swapAxes(uint64_t mask, int pair) {
  for (const IndexBitMove& m : kExchange[pair]) mask = deltaSwap(mask, m.mask, m.delta);
  return mask;
}

struct Tables {
  uint8_t octant[kGroupMax][8];
  uint8_t brickBit[kGroupMax][64];
  // Per axis permutation, the axis swaps (kAxisPairs, -1: none) that make it.
  int8_t permutationSwaps[6][2];
  uint8_t compose[kGroupMax][kGroupMax];
  uint8_t inverse[kGroupMax];
  uint8_t mask[kGroupMax][256];  // a child mask under t
  uint8_t slot[256][8];          // octant o's child slot in a node of child mask m
  // A node of child mask m under t: the slot of the child that lands in
  // each of the image's child positions, 3 bits a position (by mask, then
  // transform: a node reads one mask's row).
  uint32_t sourceSlots[256][kGroupMax];

  Tables() {
    for (int t = 0; t < kGroupMax; ++t) {
      for (int o = 0; o < 8; ++o) {
        auto c = transformCoords(t, {o & 1, o >> 1 & 1, o >> 2 & 1}, 2);
        octant[t][o] = uint8_t(c[0] | c[1] << 1 | c[2] << 2);
      }
      for (int b = 0; b < 64; ++b) {
        const std::array<int, 3> in = {(b & 1) | (b >> 3 & 1) << 1,
                                       (b >> 1 & 1) | (b >> 4 & 1) << 1,
                                       (b >> 2 & 1) | (b >> 5 & 1) << 1};
        auto c = transformCoords(t, in, 4);
        brickBit[t][b] = uint8_t((c[0] & 1) | (c[1] & 1) << 1 | (c[2] & 1) << 2 | (c[0] >> 1) << 3 |
                                 (c[1] >> 1) << 4 | (c[2] >> 1) << 5);
      }
    }
    // The swaps of each permutation, found against the bit tables (the
    // moves are linear in the bits: the 64 single bits decide).
    for (int p = 0; p < 6; ++p) {
      bool found = false;
      for (int a = -1; a < 3 && !found; ++a)
        for (int b = -1; b < 3 && !found; ++b) {
          bool same = true;
          for (int bit = 0; bit < 64 && same; ++bit) {
            uint64_t m = uint64_t{1} << bit;
            if (a >= 0) m = swapAxes(m, a);
            if (b >= 0) m = swapAxes(m, b);
            same = m == uint64_t{1} << brickBit[8 * p][bit];
          }
          if (same) permutationSwaps[p][0] = int8_t(a), permutationSwaps[p][1] = int8_t(b);
          found = same;
        }
      if (!found) throw Error(ErrorKind::Internal, "symmetry: no axis swaps give a permutation");
    }
    for (int m = 0; m < 256; ++m)
      for (int o = 0; o < 8; ++o)
        slot[m][o] = uint8_t(std::popcount(unsigned(m) & ((1u << o) - 1)));
    for (int t = 0; t < kGroupMax; ++t)
      for (int m = 0; m < 256; ++m) {
        mask[t][m] = 0;
        for (int o = 0; o < 8; ++o)
          if (m >> o & 1) mask[t][m] |= uint8_t(1u << octant[t][o]);
      }
    // The group acts faithfully on the cube's 8 corners, so the octant
    // tables identify a transform.
    for (int a = 0; a < kGroupMax; ++a)
      for (int b = 0; b < kGroupMax; ++b)
        for (int t = 0; t < kGroupMax; ++t) {
          bool same = true;
          for (int o = 0; o < 8 && same; ++o) same = octant[t][o] == octant[a][octant[b][o]];
          if (same) compose[a][b] = uint8_t(t);
        }
    for (int t = 0; t < kGroupMax; ++t)
      for (int u = 0; u < kGroupMax; ++u)
        if (compose[t][u] == 0) inverse[t] = uint8_t(u);
    for (int m = 0; m < 256; ++m)
      for (int t = 0; t < kGroupMax; ++t) {
        uint32_t slots = 0;
        int k = 0;
        for (int q = 0; q < 8; ++q)
          if (mask[t][m] >> q & 1) slots |= uint32_t(slot[m][octant[inverse[t]][q]]) << (3 * k++);
        sourceSlots[m][t] = slots;
      }
  }
};

const Tables& tables() {
  static const Tables instance;
  return instance;
}

// The least transform of the coset t * stabilizer: the one a reference
// stores when the node is its own image under the stabilizer's members.
uint8_t normalizedTransform(int t, uint64_t stabilizer) {
  if (stabilizer == 1) return uint8_t(t);
  const Tables& tab = tables();
  int best = kGroupMax;
  for (uint64_t s = stabilizer; s; s &= s - 1)
    best = std::min<int>(best, tab.compose[t][std::countr_zero(s)]);
  return uint8_t(best);
}

using NodeKey = SymNodeKey;

NodeKey keyOf(uint8_t mask, const SymChild* kids) {
  NodeKey key{};
  key[0] = mask;
  for (int i = 0, n = std::popcount(mask); i < n; ++i)
    key[1 + i] = uint64_t(kids[i].node) << 8 | kids[i].transform;
  return key;
}

// The node t(node), its references normalized by their stabilizers:
// stabilizerOf(slot) for the child in slot `slot`.
template <class StabilizerOf>
NodeKey transformedKey(int t, uint8_t mask, const SymChild* kids, StabilizerOf stabilizerOf) {
  const Tables& tab = tables();
  std::array<uint64_t, 8> at{};
  uint32_t newMask = 0;
  int slot = 0;
  for (int o = 0; o < 8; ++o) {
    if (!(mask >> o & 1)) continue;
    const int q = tab.octant[t][o];
    newMask |= 1u << q;
    const SymChild& kid = kids[slot];
    at[q] = uint64_t(kid.node) << 8 |
            normalizedTransform(tab.compose[t][kid.transform], stabilizerOf(slot));
    ++slot;
  }
  NodeKey key{};
  key[0] = newMask;
  int n = 1;
  for (int q = 0; q < 8; ++q)
    if (newMask >> q & 1) key[n++] = at[q];
  return key;
}

// Where a node falls in its class: the least image (the representative),
// the least transform that maps the representative back onto the node, and
// the representative's stabilizer.
template <class Key>
struct ClassOf {
  Key representative{};
  uint8_t transform = 0;
  uint64_t stabilizer = 0;
};

// `candidates`: the transforms that may give the least image.
// From `least`, the transforms that give the representative: the least
// transform back onto the node, and the representative's stabilizer.
template <class Key>
void setTransformAndStabilizer(uint64_t least, ClassOf<Key>& out) {
  const Tables& tab = tables();
  const int g0 = std::countr_zero(least);
  int transform = kGroupMax;
  for (uint64_t a = least; a; a &= a - 1) {
    const int g = std::countr_zero(a);
    transform = std::min<int>(transform, tab.inverse[g]);
    out.stabilizer |= uint64_t{1} << tab.compose[g][tab.inverse[g0]];
  }
  out.transform = uint8_t(transform);
}

template <class Key, class Image>
ClassOf<Key> classOf(uint64_t candidates, Image image) {
  ClassOf<Key> out;
  uint64_t least = 0;  // transforms giving the representative
  for (uint64_t c = candidates; c; c &= c - 1) {
    const int g = std::countr_zero(c);
    const Key k = image(g);
    if (least == 0 || k < out.representative) {
      out.representative = k;
      least = uint64_t{1} << g;
    } else if (k == out.representative) {
      least |= uint64_t{1} << g;
    }
  }
  setTransformAndStabilizer(least, out);
  return out;
}

uint64_t allOf(int groupSize) {
  return groupSize == 64 ? ~uint64_t{0} : (uint64_t{1} << groupSize) - 1;
}

// The transforms under which `mask` becomes the least mask: the only ones
// that can give a node's least image (the mask is compared first).
uint64_t leastMaskTransformsOf(int groupSize, uint8_t mask) {
  const Tables& tab = tables();
  uint8_t least = 0xff;
  uint64_t out = 0;
  for (int g = 0; g < groupSize; ++g) {
    const uint8_t m = tab.mask[g][mask];
    if (m < least) least = m, out = 0;
    if (m == least) out |= uint64_t{1} << g;
  }
  return out;
}

// The same, from a table per group: every node of a reduction asks.
uint64_t leastMaskTransforms(int groupSize, uint8_t mask) {
  using Table = std::array<uint64_t, 256>;
  static const std::array<Table, 2> table = [] {
    std::array<Table, 2> out{};
    for (int m = 0; m < 256; ++m) {
      out[0][m] = leastMaskTransformsOf(int(SymmetryGroup::Reflections), uint8_t(m));
      out[1][m] = leastMaskTransformsOf(int(SymmetryGroup::Full), uint8_t(m));
    }
    return out;
  }();
  return table[groupSize == int(SymmetryGroup::Full)][mask];
}

// The same split by the child slot each transform puts first (in the
// image's first child position): only those that put a least child first
// can give the least image, so a node tries those alone.
using FirstSlotCandidates = std::array<std::array<uint64_t, 8>, 256>;
const FirstSlotCandidates& firstSlotCandidates(int groupSize) {
  static const std::array<FirstSlotCandidates, 2> table = [] {
    std::array<FirstSlotCandidates, 2> out{};
    for (int full = 0; full < 2; ++full)
      for (int m = 1; m < 256; ++m)
        for (uint64_t left = leastMaskTransforms(full ? 48 : 8, uint8_t(m)); left;
             left &= left - 1) {
          const int g = std::countr_zero(left);
          out[full][m][tables().sourceSlots[m][g] & 7] |= uint64_t{1} << g;
        }
    return out;
  }();
  return table[groupSize == int(SymmetryGroup::Full)];
}

// Indices 0..n-1 of `keys` grouped by equal key, groups ascending: the
// distinct keys, and each index's rank among them.
template <class Key>
std::vector<uint32_t> rankDistinct(const std::vector<Key>& keys, std::vector<Key>& distinct) {
  std::vector<uint32_t> order(keys.size());
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) { return keys[a] < keys[b]; });
  std::vector<uint32_t> rank(keys.size());
  distinct.clear();
  for (uint32_t i : order) {
    if (distinct.empty() || distinct.back() != keys[i]) distinct.push_back(keys[i]);
    rank[i] = uint32_t(distinct.size() - 1);
  }
  return rank;
}

void appendNode(SymLevel& level, const NodeKey& key) {
  if (level.firstChild.empty()) level.firstChild.push_back(0);
  level.masks.push_back(uint8_t(key[0]));
  for (int i = 0, n = std::popcount(key[0]); i < n; ++i)
    level.children.push_back({uint32_t(key[1 + i] >> 8), uint8_t(key[1 + i] & 0xff)});
  level.firstChild.push_back(level.children.size());
}

// A brick under permutation p (transform 8p).
uint64_t permuteBrick(int p, uint64_t mask) {
  for (int8_t swap : tables().permutationSwaps[p])
    if (swap >= 0) mask = swapAxes(mask, swap);
  return mask;
}

// The brick under every transform of the group, a few word moves each.
void brickImages(int groupSize, uint64_t mask, uint64_t* images) {
  for (int p = 0; p < groupSize / 8; ++p) {
    uint64_t* out = images + 8 * p;
    out[0] = permuteBrick(p, mask);
    out[1] = mirrorAxis(out[0], 0);
    out[2] = mirrorAxis(out[0], 1);
    out[3] = mirrorAxis(out[1], 1);
    for (int r = 0; r < 4; ++r) out[4 + r] = mirrorAxis(out[r], 2);
  }
}

uint64_t brickStabilizer(int groupSize, uint64_t mask) {
  uint64_t images[kGroupMax];
  brickImages(groupSize, mask, images);
  uint64_t stab = 0;
  for (int s = 0; s < groupSize; ++s)
    if (images[s] == mask) stab |= uint64_t{1} << s;
  return stab;
}

// Stabilizers of every node, per level (interior levels root first, leaves
// last). Assumes a structurally valid DAG.
std::vector<std::vector<uint64_t>> stabilizers(const SymDag& dag) {
  const int G = groupSize(dag.group);
  std::vector<std::vector<uint64_t>> stabs(dag.levelCount());
  for (uint64_t m : dag.leaves) stabs.back().push_back(brickStabilizer(G, m));
  for (int l = int(dag.interior.size()) - 1; l >= 0; --l) {
    const SymLevel& level = dag.interior[l];
    for (uint64_t i = 0; i < level.nodeCount(); ++i) {
      const SymChild* kids = &level.children[level.firstChild[i]];
      const NodeKey own = keyOf(level.masks[i], kids);
      // The children's stabilizers read once, not once per transform (each a likely miss).
      std::array<uint64_t, 8> kidStabs{};
      for (int c = 0, n = std::popcount(level.masks[i]); c < n; ++c)
        kidStabs[size_t(c)] = stabs[l + 1][kids[c].node];
      uint64_t stab = 0;
      for (int s = 0; s < G; ++s)
        if (tables().mask[s][level.masks[i]] == level.masks[i] &&
            transformedKey(s, level.masks[i], kids,
                           [&](int slot) { return kidStabs[size_t(slot)]; }) == own)
          stab |= uint64_t{1} << s;
      stabs[l].push_back(stab);
    }
  }
  return stabs;
}

std::string structureFault(const SymDag& dag) {
  const int G = groupSize(dag.group);
  if (dag.group != SymmetryGroup::Reflections && dag.group != SymmetryGroup::Full)
    return "unknown symmetry group of " + std::to_string(G) + " transforms";
  if (dag.depth < kMinDepth || dag.depth > kMaxDepth || int(dag.interior.size()) != dag.depth - 2)
    return "depth " + std::to_string(dag.depth) + " does not match " +
           std::to_string(dag.interior.size()) + " interior levels";
  if (dag.interior[0].nodeCount() != 1) return "level 0: the root level must hold exactly one node";
  if (dag.rootTransform >= G)
    return "root transform " + std::to_string(dag.rootTransform) + " is not in the group";
  for (int l = 0; l < int(dag.interior.size()); ++l) {
    const SymLevel& level = dag.interior[l];
    const uint64_t below =
        l + 1 < int(dag.interior.size()) ? dag.interior[l + 1].nodeCount() : dag.leaves.size();
    const std::string where = "level " + std::to_string(l) + ": ";
    if (level.firstChild.size() != level.nodeCount() + 1 || level.firstChild[0] != 0 ||
        level.firstChild.back() != level.children.size())
      return where + "child lists do not match the nodes";
    for (uint64_t i = 0; i < level.nodeCount(); ++i) {
      const auto node = [&] { return where + "node " + std::to_string(i); };  // when it fails
      if (level.masks[i] == 0) return node() + " is empty";
      if (level.firstChild[i + 1] < level.firstChild[i] ||
          level.firstChild[i + 1] - level.firstChild[i] != uint64_t(std::popcount(level.masks[i])))
        return node() + ": its child count does not match its mask";
      for (uint64_t c = level.firstChild[i]; c < level.firstChild[i + 1]; ++c) {
        if (level.children[c].node >= below)
          return node() + ": child " + std::to_string(level.children[c].node) + " is out of range";
        if (level.children[c].transform >= G)
          return node() + ": transform " + std::to_string(level.children[c].transform) +
                 " is not in the group";
      }
    }
  }
  return {};
}

}  // namespace

int transformBits(SymmetryGroup group) { return group == SymmetryGroup::Full ? 6 : 3; }

int transformOctant(int t, int octant) { return tables().octant[t][octant]; }

uint64_t transformBrick(int t, uint64_t mask) {
  mask = permuteBrick(t / 8, mask);
  for (int axis = 0; axis < 3; ++axis)
    if (t >> axis & 1) mask = mirrorAxis(mask, axis);
  return mask;
}

int transformBrickBit(int t, int bit) { return tables().brickBit[t][bit]; }

int composeTransforms(int a, int b) { return tables().compose[a][b]; }

int inverseTransform(int t) { return tables().inverse[t]; }

LeafClass classOfLeaf(SymmetryGroup group, uint64_t mask) {
  uint64_t images[kGroupMax];
  brickImages(groupSize(group), mask, images);
  const auto c = classOf<uint64_t>(allOf(groupSize(group)), [&](int g) { return images[g]; });
  return {c.representative, c.transform, c.stabilizer};
}

// classOf for an interior node, comparing each candidate's image with the
// least so far child by child and dropping it at the first greater child:
// every candidate gives the same (least) mask, so the children decide.
const uint8_t* CosetLeast::least(uint64_t stabilizer) {
  Entry& entry = entries_[(stabilizer * 0x9e3779b97f4a7c15u) >> 58];
  if (entry.stabilizer != stabilizer) {
    entry.stabilizer = stabilizer;
    for (int t = 0; t < kGroupMax; ++t) entry.least[t] = normalizedTransform(t, stabilizer);
  }
  return entry.least;
}

NodeClass classOfNode(SymmetryGroup group, uint8_t mask, const SymChild* kids,
                      const uint64_t* kidStabilizers, CosetLeast* cosets) {
  const Tables& tab = tables();
  const int n = childCount(mask);
  // Most children's classes have no symmetry: their transforms need no normalising.
  bool symmetricKids = false;
  for (int s = 0; s < n; ++s) symmetricKids |= kidStabilizers[s] != 1;
  // Where they do, the least of each coset from a table per child (copied:
  // two children's stabilizers may share the cache's entry).
  uint8_t cosetTables[8][kGroupMax];
  const uint8_t* cosetLeast[8] = {};
  if (symmetricKids && cosets)
    for (int s = 0; s < n; ++s)
      if (kidStabilizers[s] != 1) {
        std::memcpy(cosetTables[s], cosets->least(kidStabilizers[s]), kGroupMax);
        cosetLeast[s] = cosetTables[s];
      }
  // The candidates that put a child of the least class first.
  const std::array<uint64_t, 8>& bySlot = firstSlotCandidates(groupSize(group))[mask];
  uint64_t candidates = 0;
  uint32_t firstNode = UINT32_MAX;
  int firstSlots = 0, firstSlot = 0;  // the slots that hold it
  for (int s = 0; s < n; ++s) {
    if (bySlot[s] == 0) continue;
    if (kids[s].node < firstNode) firstNode = kids[s].node, candidates = 0, firstSlots = 0;
    if (kids[s].node == firstNode) candidates |= bySlot[s], ++firstSlots, firstSlot = s;
  }
  uint64_t best[8];    // the least image's children so far
  uint64_t least = 0;  // transforms giving the representative
  if (firstSlots == 1 && !symmetricKids) {
    // Every candidate puts that one child first, each under another
    // transform (compose is a group's table): the least first child names
    // the one least image, and only it is built.
    const int from = kids[firstSlot].transform;
    int leastFirst = kGroupMax;
    for (uint64_t left = candidates; left; left &= left - 1) {
      const int g = std::countr_zero(left);
      if (tab.compose[g][from] < leastFirst)
        leastFirst = tab.compose[g][from], least = uint64_t{1} << g;
    }
    candidates = least;
    least = 0;
  }
  for (uint64_t left = candidates; left; left &= left - 1) {
    const int g = std::countr_zero(left);
    const uint8_t* compose = tab.compose[g];
    const uint32_t slots = tab.sourceSlots[mask][g];
    uint64_t image[8];
    int order = least == 0 ? -1 : 0;  // the image against the least: -1 less, 0 equal so far
    int k = 0;
    for (; k < n; ++k) {
      const int slot = int(slots >> (3 * k) & 7);
      const SymChild& kid = kids[slot];
      const int t = compose[kid.transform];
      image[k] = uint64_t(kid.node) << 8 |
                 (!symmetricKids     ? uint8_t(t)
                  : cosetLeast[slot] ? cosetLeast[slot][t]
                                     : normalizedTransform(t, kidStabilizers[slot]));
      if (order == 0 && image[k] != best[k]) {
        if (image[k] > best[k]) break;
        order = -1;
      }
    }
    if (k < n) continue;  // greater: left the loop early
    if (order == 0) {
      least |= uint64_t{1} << g;
      continue;
    }
    std::copy(image, image + n, best);
    least = uint64_t{1} << g;
  }
  ClassOf<NodeKey> c;
  c.representative[0] = tab.mask[std::countr_zero(least)][mask];
  std::copy(best, best + n, c.representative.begin() + 1);
  setTransformAndStabilizer(least, c);
  return {c.representative, c.transform, c.stabilizer};
}

SymDag symmetricDagOf(const DagView& dag, SymmetryGroup group) {
  SymDag out;
  out.depth = dag.depth;
  out.group = group;
  out.interior.resize(dag.interior.size());

  // below[ref]: the class and transform of the plain node at reference `ref`
  // of the level below (a leaf index, or an interior node's word offset).
  std::vector<SymChild> below(dag.leaves.size());
  std::vector<uint64_t> stabBelow;
  {
    std::vector<uint64_t> reps(dag.leaves.size());
    std::vector<uint8_t> transforms(dag.leaves.size());
    std::vector<uint64_t> stabs(dag.leaves.size());
    for (size_t i = 0; i < dag.leaves.size(); ++i) {
      const LeafClass c = classOfLeaf(group, dag.leaves[i]);
      reps[i] = c.representative;
      transforms[i] = c.transform;
      stabs[i] = c.stabilizer;
    }
    const std::vector<uint32_t> rank = rankDistinct(reps, out.leaves);
    stabBelow.assign(out.leaves.size(), 0);
    for (size_t i = 0; i < reps.size(); ++i) {
      below[i] = {rank[i], transforms[i]};
      stabBelow[rank[i]] = stabs[i];
    }
  }

  for (int l = int(dag.interior.size()) - 1; l >= 0; --l) {
    const std::span<const uint32_t> words = dag.interior[l];
    std::vector<NodeKey> reps;
    std::vector<uint8_t> transforms;
    std::vector<uint64_t> stabs, offsets;
    SymChild kids[8];
    for (size_t at = 0; at < words.size();) {
      const uint8_t mask = uint8_t(childMaskOf(words[at]));
      const int n = std::popcount(mask);
      for (int c = 0; c < n; ++c) kids[c] = below[words[at + 1 + c]];
      uint64_t kidStabilizers[8];
      for (int c = 0; c < n; ++c) kidStabilizers[c] = stabBelow[kids[c].node];
      const NodeClass cls = classOfNode(group, mask, kids, kidStabilizers);
      reps.push_back(cls.representative);
      transforms.push_back(cls.transform);
      stabs.push_back(cls.stabilizer);
      offsets.push_back(at);
      at += 1 + n;
    }
    std::vector<NodeKey> distinct;
    const std::vector<uint32_t> rank = rankDistinct(reps, distinct);
    for (const NodeKey& key : distinct) appendNode(out.interior[l], key);
    below.assign(words.size(), {});
    stabBelow.assign(distinct.size(), 0);
    for (size_t i = 0; i < reps.size(); ++i) {
      below[offsets[i]] = {rank[i], transforms[i]};
      stabBelow[rank[i]] = stabs[i];
    }
  }
  out.rootTransform = below.empty() ? 0 : below[0].transform;
  return out;
}

Dag plainDagOf(const SymDag& dag, uint64_t maxNodes, const std::string& what,
               const std::string& bound) {
  const Tables& tab = tables();
  const std::vector<std::vector<uint64_t>> stabs = stabilizers(dag);
  const int levels = dag.levelCount();
  // The (node << 8 | transform) pairs the voxels reach, per level: each is
  // one node of the plain DAG (distinct normalized pairs are distinct subtrees).
  std::vector<std::vector<uint64_t>> pairs(levels);
  pairs[0] = {dag.rootTransform};
  uint64_t total = 1;
  for (int l = 0; l + 1 < levels; ++l) {
    const SymLevel& level = dag.interior[l];
    std::vector<uint64_t>& next = pairs[l + 1];
    for (uint64_t p : pairs[l]) {
      const uint64_t node = p >> 8;
      const int t = int(p & 0xff);
      for (uint64_t c = level.firstChild[node]; c < level.firstChild[node + 1]; ++c) {
        const SymChild kid = level.children[c];
        next.push_back(uint64_t(kid.node) << 8 |
                       normalizedTransform(tab.compose[t][kid.transform], stabs[l + 1][kid.node]));
      }
    }
    std::sort(next.begin(), next.end());
    next.erase(std::unique(next.begin(), next.end()), next.end());
    total += next.size();
    if (total > maxNodes)
      throw Error(ErrorKind::Usage, what + ": its plain DAG would hold more than " +
                                        std::to_string(maxNodes) + " nodes, more than " + bound +
                                        " allows");
  }

  Dag out;
  out.depth = dag.depth;
  out.interior.resize(dag.interior.size());
  // plainRef[i]: the plain reference of pair i of the level below.
  std::vector<uint64_t> plainRef;
  {
    const std::vector<uint64_t>& leafPairs = pairs.back();
    std::vector<uint64_t> masks(leafPairs.size());
    for (size_t i = 0; i < leafPairs.size(); ++i)
      masks[i] = transformBrick(int(leafPairs[i] & 0xff), dag.leaves[leafPairs[i] >> 8]);
    std::vector<uint32_t> rank = rankDistinct(masks, out.leaves);
    plainRef.assign(rank.begin(), rank.end());
  }
  for (int l = levels - 2; l >= 0; --l) {
    const SymLevel& level = dag.interior[l];
    const std::vector<uint64_t>& childPairs = pairs[l + 1];
    std::vector<std::array<uint32_t, 9>> nodes;
    for (uint64_t p : pairs[l]) {
      const uint64_t node = p >> 8;
      const int t = int(p & 0xff);
      std::array<uint32_t, 8> at{};
      uint32_t mask = 0;
      uint64_t c = level.firstChild[node];
      for (int o = 0; o < 8; ++o) {
        if (!(level.masks[node] >> o & 1)) continue;
        const SymChild kid = level.children[c++];
        const uint64_t pair =
            uint64_t(kid.node) << 8 |
            normalizedTransform(tab.compose[t][kid.transform], stabs[l + 1][kid.node]);
        const size_t j = size_t(std::lower_bound(childPairs.begin(), childPairs.end(), pair) -
                                childPairs.begin());
        const int q = tab.octant[t][o];
        mask |= 1u << q;
        at[q] = uint32_t(plainRef[j]);
      }
      std::array<uint32_t, 9> words{};
      words[0] = mask;
      int n = 1;
      for (int q = 0; q < 8; ++q)
        if (mask >> q & 1) words[n++] = at[q];
      nodes.push_back(words);
    }
    std::vector<std::array<uint32_t, 9>> sorted;
    const std::vector<uint32_t> rank = rankDistinct(nodes, sorted);
    std::vector<uint64_t> offsets;
    std::vector<uint32_t>& words = out.interior[l];
    for (const auto& node : sorted) {
      offsets.push_back(words.size());
      words.insert(words.end(), node.begin(), node.begin() + 1 + std::popcount(node[0]));
    }
    plainRef.resize(rank.size());
    for (size_t i = 0; i < rank.size(); ++i) plainRef[i] = offsets[rank[i]];
  }
  return out;
}

SymmetryFault symmetricMinimalityFault(const SymDag& dag) {
  if (std::string fault = structureFault(dag); !fault.empty()) return {.what = fault};
  const int G = groupSize(dag.group);
  const int levels = dag.levelCount();
  const auto at = [&](int l, uint64_t i, const std::string& what, bool unsorted = false) {
    return SymmetryFault{
        .what = what, .level = l, .leaf = l + 1 == levels, .node = i, .unsorted = unsorted};
  };
  for (size_t i = 0; i < dag.leaves.size(); ++i) {
    if (dag.leaves[i] == 0) return at(levels - 1, i, "is empty");
    if (i > 0 && dag.leaves[i - 1] >= dag.leaves[i])
      return at(levels - 1, i,
                "is not after leaf " + std::to_string(i - 1) +
                    " (levels must be sorted and hold no two equal nodes)",
                true);
    for (int g = 1; g < G; ++g)
      if (transformBrick(g, dag.leaves[i]) < dag.leaves[i])
        return at(levels - 1, i,
                  "is not the least of its class (transform " + std::to_string(g) +
                      " gives a smaller brick)");
  }
  const std::vector<std::vector<uint64_t>> stabs = stabilizers(dag);
  for (int l = levels - 2; l >= 0; --l) {
    const SymLevel& level = dag.interior[l];
    std::vector<bool> referenced(
        l + 2 == levels ? dag.leaves.size() : dag.interior[l + 1].nodeCount(), false);
    NodeKey previous{};
    for (uint64_t i = 0; i < level.nodeCount(); ++i) {
      const SymChild* kids = &level.children[level.firstChild[i]];
      std::array<uint64_t, 8> kidStabs{};  // read once, not once per transform below
      for (int c = 0, n = std::popcount(level.masks[i]); c < n; ++c) {
        referenced[kids[c].node] = true;
        kidStabs[size_t(c)] = stabs[l + 1][kids[c].node];
        if (normalizedTransform(kids[c].transform, kidStabs[size_t(c)]) != kids[c].transform)
          return at(l, i,
                    "has a child whose transform " + std::to_string(kids[c].transform) +
                        " is not the least that gives that child (the child is "
                        "symmetric)");
      }
      const NodeKey own = keyOf(level.masks[i], kids);
      for (int g = 1; g < G; ++g)
        if (tables().mask[g][level.masks[i]] <= level.masks[i] &&
            transformedKey(g, level.masks[i], kids,
                           [&](int slot) { return kidStabs[size_t(slot)]; }) < own)
          return at(l, i,
                    "is not the least of its class (transform " + std::to_string(g) +
                        " gives a smaller node)");
      if (i > 0 && !(previous < own))
        return at(l, i,
                  "is not after node " + std::to_string(i - 1) +
                      " (levels must be sorted and hold no two equal nodes)",
                  true);
      previous = own;
    }
    for (size_t i = 0; i < referenced.size(); ++i)
      if (!referenced[i]) return at(l + 1, i, "is never referenced");
  }
  if (normalizedTransform(dag.rootTransform, stabs[0][0]) != dag.rootTransform)
    return {.what = "root transform " + std::to_string(dag.rootTransform) +
                    " is not the least that gives the voxels"};
  return {};
}

std::string SymmetryFault::text() const {
  if (level < 0) return what;
  return (leaf ? "leaf level: leaf " : "level " + std::to_string(level) + ": node ") +
         std::to_string(node) + " " + what;
}

std::string findSymmetricMinimalityFault(const SymDag& dag) {
  return symmetricMinimalityFault(dag).text();
}

}  // namespace svodag
