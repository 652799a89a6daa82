#pragma once
// The four encodings the seed paper compares, each a real byte encoder with a
// decoder that gives back exactly the voxels it encoded. Leaves are 4x4x4
// bricks (64-bit masks) in all four, so the sizes compare the interior
// structure. All integers are little-endian. docs/format.md describes them.
//
//   pointer-only SVO    interior node = 8 child pointers (u32 word offsets
//                       into the buffer, 0 = no child); leaf = u64 mask
//   mask-pointer SVO    u32 interior-node count, then per interior node an
//                       8-bit child mask and the u32 index of its first child
//                       (5 bytes, children contiguous); nodes are numbered over
//                       all levels in order, interior nodes first, then leaves;
//                       then the u64 leaf masks
//   breadth-first SVO   child masks only: u8 per interior node in
//                       breadth-first order, then u64 leaf masks
//   mask-pointer DAG    u32 level count, u32 word count per level (the leaf
//                       level counts 2 words per leaf), then the levels' words
//                       exactly as in a .svdag file
//
// The decoders are for round trips of these comparison encodings: they reject
// truncated or out-of-range data but are not validators like the .svdag reader.
// Each layout's offsets and sizes are defined once, in formats/encoding_layout.h.
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/dag.h"
#include "core/svo.h"

namespace svodag {

enum class Encoding { PointerSvo, MaskPointerSvo, BreadthFirstSvo, MaskPointerDag };

inline constexpr Encoding kAllEncodings[] = {Encoding::PointerSvo, Encoding::MaskPointerSvo, Encoding::BreadthFirstSvo,
                                             Encoding::MaskPointerDag};

std::string encodingName(Encoding e);  // "pointer SVO", ...
std::string encodingKey(Encoding e);   // "pointer_svo", ... (JSON keys)

// The bytes each SVO encoding takes for a tree of `interiorNodes` and
// `leaves` (what the encoders below reserve, and what a caller can check
// against memory before it builds the tree).
uint64_t svoEncodingBytes(Encoding e, uint64_t interiorNodes, uint64_t leaves);

std::vector<uint8_t> encodePointerSvo(const Svo& svo);
std::vector<uint8_t> encodeMaskPointerSvo(const Svo& svo);
std::vector<uint8_t> encodeBreadthFirstSvo(const Svo& svo);
std::vector<uint8_t> encodeMaskPointerDag(const DagView& dag);

// Each decoder validates what it reads and throws svodag::Error (Format) on
// bytes that do not decode; `depth` is the grid the bytes were encoded for.
VoxelSet decodePointerSvo(std::span<const uint8_t> bytes, int depth);
VoxelSet decodeMaskPointerSvo(std::span<const uint8_t> bytes, int depth);
VoxelSet decodeBreadthFirstSvo(std::span<const uint8_t> bytes, int depth);
VoxelSet decodeMaskPointerDag(std::span<const uint8_t> bytes, int depth);

VoxelSet decode(Encoding e, std::span<const uint8_t> bytes, int depth);

// Where each level of a mask-pointer DAG encoding lies: the byte it starts
// at and its size in u32 words, root first, the leaf level last; none for no
// bytes. Throws Error (Format) unless the level count matches `depth`, the
// sizes add up to the buffer exactly and the leaf level is whole leaves.
struct MaskPointerDagLevel {
  uint64_t at = 0;
  uint64_t words = 0;
};
std::vector<MaskPointerDagLevel> maskPointerDagLevels(std::span<const uint8_t> bytes, int depth);

// The levels of a mask-pointer DAG encoding in place, as a DagView over
// `bytes` (which must outlive it); the leaves, when they do not lie 8-byte
// aligned in memory, copied into `alignedLeaves`. Checks as above only.
DagView viewMaskPointerDag(std::span<const uint8_t> bytes, int depth, std::vector<uint64_t>& alignedLeaves);

}  // namespace svodag
