#pragma once
// The compact levels of a version-2 .svdag as a Tree for the traversal
// (render/traverse.h), read where they lie (internal to render/).
//
// A stored node stands for its image under the transform its reference
// carries: the walk keeps that transform beside the node's byte offset
// (it rides on the traversal's stack in the Ref) and maps octants through
// it instead of mirroring the ray. The node's real child mask is its stored
// mask moved by the transform; its child in real octant o is the stored
// child in octant inverse(t)(o), under compose(t, that child's transform).
// A leaf brick is moved when it is entered (BrickRefs::Moved), or a group
// at a time as the walk enters its groups (BrickRefs::Stored, the tracer's).
#include <array>
#include <cstdint>
#include <span>
#include <type_traits>
#include <vector>

#include "core/dag.h"
#include "core/symmetry.h"
#include "formats/compact.h"
#include "render/traverse.h"

namespace svodag::detail {

// The 48 transforms' actions by table: a stored mask of octants moved, the
// stored octant a real one comes from, composition.
struct CompactTransformTables {
  std::array<std::array<uint8_t, 256>, 48> moveMask{};
  std::array<std::array<uint8_t, 8>, 48> octantTo{}, octantFrom{};
  std::array<std::array<uint8_t, 48>, 48> compose{};
  // A node header's low and high byte (4 octants' codes each) to the real
  // octants that hold a child: the child mask, moved, in one step.
  std::array<std::array<std::array<uint8_t, 256>, 2>, 48> moveHeaderByte{};
  static const CompactTransformTables& get();
  static CompactTransformTables build() {
    CompactTransformTables t;
    for (int g = 0; g < 48; ++g) {
      for (int o = 0; o < 8; ++o) {
        t.octantTo[g][o] = uint8_t(transformOctant(g, o));
        t.octantFrom[g][o] = uint8_t(transformOctant(inverseTransform(g), o));
      }
      for (int m = 0; m < 256; ++m)
        for (int o = 0; o < 8; ++o)
          if (m >> o & 1) t.moveMask[g][m] |= uint8_t(1u << t.octantTo[g][o]);
      for (int h = 0; h < 48; ++h) t.compose[g][h] = uint8_t(composeTransforms(g, h));
      for (int half = 0; half < 2; ++half)
        for (int b = 0; b < 256; ++b)
          t.moveHeaderByte[g][half][b] =
              t.moveMask[g][CompactLevelView::childMask(uint32_t(b) << (8 * half))];
    }
    return t;
  }
  // transformBrick a group at a time: stored group s (byte s) goes to real
  // octant octantTo[g][s], its voxels moved as a mask of octants is: eight
  // independent lookups (bit swaps, four for the axis permutation and six
  // for the reflections, were a chain of about 40 dependent operations,
  // 2.5 times as long).
  uint64_t moveBrick(int g, uint64_t brick) const {
    const auto& move = moveMask[size_t(g)];
    const auto& to = octantTo[size_t(g)];
    uint64_t moved = 0;
    for (int s = 0; s < 8; ++s)
      moved |= uint64_t(move[brick >> (8 * s) & 0xff]) << (8 * to[size_t(s)]);
    return moved;
  }
};

// At a fixed address, not behind a pointer: the walk's lookups then need no
// register to hold the tables (its loop is short of registers). Hidden:
// each library has its own copy, addressed from the code (lea), not
// through the global offset table (a load the loop spilled and reloaded).
[[gnu::visibility("hidden")]] inline const CompactTransformTables kCompactTransformTables =
    CompactTransformTables::build();
inline const CompactTransformTables& CompactTransformTables::get() {
  return kCompactTransformTables;
}

// What a reference at the brick level holds. Moved: the 64-bit brick moved
// into place, as the plain DAG's tree has it (python/src/cells.cpp's walks
// read it as the brick). Stored: the stored brick's index << 6 | transform,
// its groups moved one byte at a time as the walk enters them, and brick()
// the moved brick: a ray enters a brick to cross one or two of its 8
// groups, so moving all 64 bits on the way in (about 40 dependent
// operations) costs more than two table lookups per group entered.
enum class BrickRefs { Moved, Stored };

template <BrickRefs kBricks>
class CompactTreeOf {
 public:
  // Interior levels: byte offset << 6 | transform; the brick levels: as
  // kBricks says, then the group's byte (as the plain DAG's tree).
  using Ref = uint64_t;
  static constexpr int kTransformShift = 6;
  // The tracer's masks: the real mask (bits 0-7), the header (8-23), and
  // from bit 24 the note of its follows children resolved (childNoting).
  using Mask = std::conditional_t<kBricks == BrickRefs::Stored, uint64_t, uint32_t>;
  static constexpr int kNoteShift = 24;
  static_assert(CompactLevelView::kNoteLimit <= uint64_t{1} << (64 - kNoteShift));

  // `levels`: the file's level sections, root first, leaves last (validated).
  CompactTreeOf(int depth, const std::vector<std::span<const uint8_t>>& levels) : depth_(depth) {
    for (size_t l = 0; l + 1 < levels.size(); ++l)
      levels_[l] = CompactLevelView(levels[l], levels[l + 1], l + 2 == levels.size());
    empty_ = levels.size() < 2;
    if (empty_) return;
    transformBits_ = transformBits(SymmetryGroup(levels_[0].group()));
    leaves_ = reinterpret_cast<const uint64_t*>(levels.back().data());
    leafCount_ = levels.back().size() / 8;
  }
  int depth() const { return depth_; }
  bool empty() const { return empty_; }
  Ref root() const {
    return uint64_t(levels_[0].rootTransform() < 48 ? levels_[0].rootTransform() : 0);
  }
  [[gnu::always_inline]] Mask mask(int level, Ref node) const {
    if (level == depth_ - 1) return Mask(node);
    if (level == depth_ - 2) {
      if constexpr (kBricks == BrickRefs::Moved) return nonZeroBytes(node);
      return kCompactTransformTables
          .moveMask[node & 63][nonZeroBytes(leaves_[node >> kTransformShift])];
    }
    const CompactLevelView& view = levels_[size_t(level)];
    const uint32_t header = view.header(node >> kTransformShift);
    // Each header byte to its moved octants in one lookup, the two side by
    // side: the child's mask is on the walk's chain of dependent loads.
    const auto& move = kCompactTransformTables.moveHeaderByte[node & 63];
    const uint32_t mask = move[0][header & 0xff] | move[1][header >> 8];
    // The tracer's tree hands the header on above the mask, for child().
    if constexpr (kBricks == BrickRefs::Stored) return mask | Mask(header) << 8;
    return mask;
  }
  [[gnu::always_inline]] Ref child(int level, Ref node, Mask mask, int octant) const {
    return childNoting(level, node, mask, octant, nullptr);
  }
  // child(), noting in *notes (the node's mask where the walk keeps it;
  // null: nowhere) what finding a follows child resolved, so that the
  // node's later follows children start from there.
  [[gnu::always_inline]] Ref childNoting(int level, Ref node, Mask mask, int octant,
                                         Mask* notes) const {
    if (level >= depth_ - 2) {
      if constexpr (kBricks == BrickRefs::Moved) return node >> (8 * octant) & 0xff;
      // The stored group the real one comes from, its voxels moved.
      const int t = int(node & 63);
      const uint64_t stored = leaves_[node >> kTransformShift];
      return kCompactTransformTables
          .moveMask[t][stored >> (8 * kCompactTransformTables.octantFrom[t][octant]) & 0xff];
    }
    const CompactLevelView& view = levels_[size_t(level)];
    const uint64_t at = node >> kTransformShift;
    const int t = int(node & 63);
    const uint32_t header =
        kBricks == BrickRefs::Stored ? uint32_t(mask >> 8 & 0xffff) : view.header(at);
    const int from = kCompactTransformTables.octantFrom[t][octant];
    uint64_t value = view.stored(at, header, from);
    if (view.follows(header, from)) [[unlikely]]
      value |= followsPosition(view, at, header, from, mask, notes) << transformBits_;
    const uint64_t stored = value & ((uint64_t{1} << transformBits_) - 1);
    const int transform = kCompactTransformTables.compose[t][stored < 48 ? stored : 0];
    const uint64_t position = value >> transformBits_;
    if (level + 1 < depth_ - 2) {
      // Within the level below: out of it (a file rewritten under the walk) reads its first node.
      return (position < levels_[size_t(level) + 1].size() ? position : 0) << kTransformShift |
             uint64_t(transform);
    }
    const uint64_t leaf = position < leafCount_ ? position : 0;
    if constexpr (kBricks == BrickRefs::Moved)
      return kCompactTransformTables.moveBrick(transform, leaves_[leaf]);
    return leaf << kTransformShift | uint64_t(transform);
  }
  // The brick a reference of the brick level stands for, moved into place.
  uint64_t brick(Ref node) const {
    if constexpr (kBricks == BrickRefs::Moved) return node;
    return kCompactTransformTables.moveBrick(int(node & 63), leaves_[node >> kTransformShift]);
  }

 private:
  // The follows child's position, through the note the mask carries (the
  // tracer's masks: only they have room for one).
  uint64_t followsPosition(const CompactLevelView& view, uint64_t at, uint32_t header, int octant,
                           Mask mask, Mask* notes) const {
    uint64_t note = 0;
    if constexpr (kBricks == BrickRefs::Stored) note = mask >> kNoteShift;
    const uint64_t position = view.followsPosition(at, header, octant, note);
    if constexpr (kBricks == BrickRefs::Stored)
      if (notes) *notes = (mask & ((Mask{1} << kNoteShift) - 1)) | note << kNoteShift;
    return position;
  }

  int depth_;
  bool empty_ = true;
  int transformBits_ = 3;
  std::array<CompactLevelView, kMaxDepth> levels_{};
  const uint64_t* leaves_ = nullptr;
  uint64_t leafCount_ = 0;
};

// The walks of python/src/cells.cpp; the tracer takes the Stored kind.
using CompactTree = CompactTreeOf<BrickRefs::Moved>;

}  // namespace svodag::detail
