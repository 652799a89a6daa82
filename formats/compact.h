#pragma once
// The compact encoding of a symmetry-reduced DAG (docs/format.md, part II;
// docs/compact.md): the levels of a SymDag as bytes a tracer can walk in
// place. Each level below the root lists its nodes by how often the level
// above references them, most first, so the most used nodes get the
// shortest references; a reference is 1 to 64 bits, one of three widths the
// level declares, and carries the child's transform.
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/symmetry.h"
#include "formats/svdag.h"

namespace svodag {

namespace compact {
inline constexpr uint64_t kLevelPrefixBytes = 8;  // widths, group, root transform, zeros
inline constexpr int kMaxReferenceBits = 64;
}  // namespace compact

// The levels as bytes, root first; the last is the leaf level.
struct CompactLevels {
  int depth = 0;
  std::vector<std::vector<uint8_t>> levels;
  std::vector<uint64_t> nodes;  // per level
  uint64_t bytes() const;
};

// Deterministic: the same SymDag gives the same bytes.
CompactLevels encodeCompact(const SymDag& dag);

// Validates every byte: structure, references in range and at node starts,
// the SymDag canonical under its group, and the bytes exactly those
// encodeCompact gives for it. Throws Error (Format) "<name>: level L: fault".
SymDag parseCompact(int depth, const std::vector<std::span<const uint8_t>>& levels,
                    const std::vector<uint64_t>& nodes, const std::string& name);

// A standalone buffer (for `svodag stats`): u8 depth, 7 zero bytes, u64
// length and u64 node count per level, then the levels.
std::vector<uint8_t> compactBuffer(const CompactLevels& levels);
SymDag parseCompactBuffer(std::span<const uint8_t> bytes, const std::string& name);

// Whether voxel (x, y, z) is set, read from the levels in place, without
// decoding them: the walk a tracer makes, composing the transforms along the
// path (docs/format.md, section 15). Assumes levels parseCompact accepted.
bool compactVoxelAt(const std::vector<std::span<const uint8_t>>& levels, int depth, uint32_t x,
                    uint32_t y, uint32_t z);

// The levels of a version-2 file (parseSvdag): parsed, validated and
// expanded to the plain DAG; `group` is set to the file's group size.
// Error (Usage) when the plain DAG would take more than half of the memory.
std::shared_ptr<const Dag> decodeCompactLevels(int depth,
                                               const std::vector<std::span<const uint8_t>>& levels,
                                               const std::vector<uint64_t>& nodes,
                                               const std::string& name, int& group);

// Writes `dag` (canonical, not empty) as a version-2 .svdag of compact levels
// under `group`, atomically; the metadata as writeSvdag takes it. Returns the
// header checksum.
uint64_t writeCompactSvdag(const std::string& path, const DagView& dag, SymmetryGroup group,
                           const WorldTransform& transform, const std::string& metadataJson,
                           WriteOptions write = {});

// `svodag stats` rows: "compact_reflections" / "compact DAG, 8 reflections",
// "compact_full" / "compact DAG, 48 transforms".
std::string compactEncodingKey(SymmetryGroup group);
std::string compactEncodingName(SymmetryGroup group);

}  // namespace svodag
