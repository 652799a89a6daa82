#pragma once
// The byte layout of each of the seed's encodings (formats/encodings.h;
// docs/format.md, section 9 is the spec): the one definition of every
// field's offset and size. The encoders, the decoders and the tracers
// (render/trace.cpp) all read and write through it. Header-only and
// constexpr, so a tracer's reads compile to the same loads as before.
#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>

namespace svodag::encoding {

static_assert(std::endian::native == std::endian::little,
              "the encodings are read in place: little-endian hosts only");

// A field of type T at `at`: fields are packed, so the read is unaligned.
template <class T>
T load(const uint8_t* at) {
  T value;
  std::memcpy(&value, at, sizeof(T));
  return value;
}

// Every encoding's leaf: the brick's 64-bit mask.
using LeafMask = uint64_t;
inline constexpr uint64_t kLeafBytes = sizeof(LeafMask);

// Pointer-only SVO: u32 words; an interior node is one child word per
// octant (the child's word offset from the start of the buffer, 0 for none:
// the root is word 0), a leaf is its mask in two words.
struct PointerSvo {
  using Word = uint32_t;
  static constexpr uint64_t kWordBytes = sizeof(Word);
  static constexpr Word kNoChild = 0;
  static constexpr uint64_t kNodeWords = 8;
  static constexpr uint64_t kLeafWords = kLeafBytes / kWordBytes;
  // The byte of the word of `octant`'s child in the node at word `node`.
  static constexpr uint64_t childAt(uint64_t node, int octant) {
    return kWordBytes * (node + uint64_t(octant));
  }
  // The byte of the leaf at word `word`.
  static constexpr uint64_t leafAt(uint64_t word) { return kWordBytes * word; }
  static constexpr uint64_t bytes(uint64_t interiorNodes, uint64_t leaves) {
    return kNodeWords * kWordBytes * interiorNodes + kLeafBytes * leaves;
  }
};
static_assert(PointerSvo::kLeafWords == 2);
static_assert(PointerSvo::bytes(1, 0) == 32);

// Mask-pointer SVO: a header, then each interior node's child mask and the
// index of its first child, then the leaves. Node indices run over all
// levels in order, interior nodes first (0 .. N-1), then leaves (N ..).
struct MaskPointerSvo {
  struct [[gnu::packed]] Header {
    uint32_t interiorNodes;  // N
  };
  using Index = uint32_t;  // a node's index over all levels
  struct [[gnu::packed]] Node {
    uint8_t childMask;
    Index firstChild;  // the children follow it, in octant order
  };
  static constexpr uint64_t kMaskOffset = offsetof(Node, childMask);
  static constexpr uint64_t kFirstChildOffset = offsetof(Node, firstChild);
  // The byte of interior node `node`.
  static constexpr uint64_t nodeAt(uint64_t node) { return sizeof(Header) + sizeof(Node) * node; }
  // The byte of the leaf whose index over all levels is `node` (>= N).
  static constexpr uint64_t leafAt(uint64_t interiorNodes, uint64_t node) {
    return nodeAt(interiorNodes) + kLeafBytes * (node - interiorNodes);
  }
  static constexpr uint64_t bytes(uint64_t interiorNodes, uint64_t leaves) {
    return nodeAt(interiorNodes) + kLeafBytes * leaves;
  }
};
static_assert(sizeof(MaskPointerSvo::Header) == 4);
static_assert(sizeof(MaskPointerSvo::Node) == 5);
static_assert(MaskPointerSvo::kMaskOffset == 0 && MaskPointerSvo::kFirstChildOffset == 1);

// Breadth-first SVO: one child mask per interior node in level order, then
// the leaves in Morton order. No pointers: a node's children are found by
// counting the set bits of the masks before it.
struct BreadthFirstSvo {
  using Mask = uint8_t;
  static constexpr uint64_t maskAt(uint64_t node) { return sizeof(Mask) * node; }
  // The byte of leaf `leaf` (counted among the leaves).
  static constexpr uint64_t leafAt(uint64_t interiorNodes, uint64_t leaf) {
    return maskAt(interiorNodes) + kLeafBytes * leaf;
  }
  static constexpr uint64_t bytes(uint64_t interiorNodes, uint64_t leaves) {
    return leafAt(interiorNodes, leaves);
  }
};
static_assert(sizeof(BreadthFirstSvo::Mask) == 1);

// Mask-pointer DAG: the level count, each level's size in u32 words (the
// leaf level counts two a leaf), then the levels' words exactly as in a
// .svdag file (core/dag.h), root first.
struct MaskPointerDag {
  using Word = uint32_t;
  static constexpr uint64_t kWordBytes = sizeof(Word);
  static constexpr uint64_t kLevelCountAt = 0;
  static constexpr uint64_t kLeafWords = kLeafBytes / kWordBytes;
  // The byte of level `level`'s word count.
  static constexpr uint64_t levelWordsAt(uint64_t level) {
    return kLevelCountAt + kWordBytes * (1 + level);
  }
  // The byte where the first level starts, after the header.
  static constexpr uint64_t levelsAt(uint64_t levels) { return levelWordsAt(levels); }
};
static_assert(MaskPointerDag::kLeafWords == 2);
static_assert(MaskPointerDag::levelsAt(2) == 12);

}  // namespace svodag::encoding
