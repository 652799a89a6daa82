#include "formats/encodings.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>

#include "core/error.h"
#include "core/reduce.h"
#include "formats/encoding_layout.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

std::vector<uint8_t> encodeWith(Encoding e, const VoxelSet& set) {
  const Svo svo = buildSvo(set);
  switch (e) {
    case Encoding::PointerSvo: return encodePointerSvo(svo);
    case Encoding::MaskPointerSvo: return encodeMaskPointerSvo(svo);
    case Encoding::BreadthFirstSvo: return encodeBreadthFirstSvo(svo);
    case Encoding::MaskPointerDag: return encodeMaskPointerDag(reduceToDag(svo).view());
  }
  return {};
}

}  // namespace

TEST(Encodings, EachDecodesToExactlyTheVoxelsItEncoded) {
  for (int depth : {3, 5, 8}) {
    for (uint64_t seed = 1; seed <= 3; ++seed) {
      const VoxelSet set = testing::randomSurfaceVoxels(depth, seed);
      for (Encoding e : kAllEncodings) EXPECT_EQ(decode(e, encodeWith(e, set), depth), set) << encodingName(e) << " depth " << depth;
    }
  }
}

TEST(Encodings, SizesFollowTheLayouts) {
  const VoxelSet set = testing::randomSurfaceVoxels(8, 5);
  const Svo svo = buildSvo(set);
  uint64_t interior = 0;
  for (const auto& level : svo.interior) interior += level.size();
  const uint64_t leaves = svo.leaves.size();
  EXPECT_EQ(encodePointerSvo(svo).size(), 32 * interior + 8 * leaves);
  EXPECT_EQ(encodeMaskPointerSvo(svo).size(), 4 + 5 * interior + 8 * leaves);
  EXPECT_EQ(encodeBreadthFirstSvo(svo).size(), interior + 8 * leaves);
  // What a caller can know before it builds the tree: the same sizes.
  for (Encoding e : {Encoding::PointerSvo, Encoding::MaskPointerSvo, Encoding::BreadthFirstSvo})
    EXPECT_EQ(svoEncodingBytes(e, interior, leaves), encodeWith(e, set).size()) << encodingName(e);
  EXPECT_THROW(svoEncodingBytes(Encoding::MaskPointerDag, interior, leaves), Error);
  const Dag dag = reduceToDag(svo);
  uint64_t words = 0;
  for (const auto& level : dag.interior) words += level.size();
  EXPECT_EQ(encodeMaskPointerDag(dag.view()).size(), 4 + 4 * uint64_t(dag.view().levelCount()) + 4 * words + 8 * dag.leaves.size());
}

TEST(Encodings, EmptySetEncodesToNothing) {
  VoxelSet empty;
  empty.depth = 6;
  for (Encoding e : kAllEncodings) {
    EXPECT_TRUE(encodeWith(e, empty).empty());
    EXPECT_EQ(decode(e, {}, 6), empty);
  }
}

TEST(Encodings, TruncatedBytesAreAnErrorNotACrash) {
  const VoxelSet set = testing::randomSurfaceVoxels(6, 2);
  for (Encoding e : kAllEncodings) {
    const std::vector<uint8_t> bytes = encodeWith(e, set);
    for (size_t cut : {size_t{1}, bytes.size() / 2, bytes.size() - 1}) {
      std::vector<uint8_t> truncated(bytes.begin(), bytes.begin() + cut);
      EXPECT_THROW(decode(e, truncated, 6), Error) << encodingName(e) << " cut at " << cut;
    }
  }
}

TEST(EncodingLayout, TheFormatExampleHasEachFieldWhereTheLayoutSays) {
  // docs/format.md, section 9's example: depth 3, a brick with mask 1 in
  // octants 0 and 7 of the root (root mask 0x81).
  const VoxelSet set = voxelSetFromKeys(3, {0, 7 << 6});
  using encoding::load;
  {
    using L = encoding::PointerSvo;
    const std::vector<uint8_t> b = encodeWith(Encoding::PointerSvo, set);
    ASSERT_EQ(b.size(), L::bytes(1, 2));
    EXPECT_EQ(b.size(), 48u);
    for (int octant = 1; octant < 7; ++octant) EXPECT_EQ(load<L::Word>(b.data() + L::childAt(0, octant)), L::kNoChild);
    EXPECT_EQ(load<L::Word>(b.data() + L::childAt(0, 0)), 8u);
    EXPECT_EQ(load<L::Word>(b.data() + L::childAt(0, 7)), 10u);
    EXPECT_EQ(load<encoding::LeafMask>(b.data() + L::leafAt(8)), 1u);
    EXPECT_EQ(load<encoding::LeafMask>(b.data() + L::leafAt(10)), 1u);
  }
  {
    using L = encoding::MaskPointerSvo;
    const std::vector<uint8_t> b = encodeWith(Encoding::MaskPointerSvo, set);
    ASSERT_EQ(b.size(), L::bytes(1, 2));
    EXPECT_EQ(b.size(), 25u);
    EXPECT_EQ(load<L::Header>(b.data()).interiorNodes, 1u);
    EXPECT_EQ(b[L::nodeAt(0) + L::kMaskOffset], 0x81);
    EXPECT_EQ(load<L::Index>(b.data() + L::nodeAt(0) + L::kFirstChildOffset), 1u);
    EXPECT_EQ(load<encoding::LeafMask>(b.data() + L::leafAt(1, 1)), 1u);
    EXPECT_EQ(load<encoding::LeafMask>(b.data() + L::leafAt(1, 2)), 1u);
  }
  {
    using L = encoding::BreadthFirstSvo;
    const std::vector<uint8_t> b = encodeWith(Encoding::BreadthFirstSvo, set);
    ASSERT_EQ(b.size(), L::bytes(1, 2));
    EXPECT_EQ(b.size(), 17u);
    EXPECT_EQ(b[L::maskAt(0)], 0x81);
    EXPECT_EQ(load<encoding::LeafMask>(b.data() + L::leafAt(1, 0)), 1u);
    EXPECT_EQ(load<encoding::LeafMask>(b.data() + L::leafAt(1, 1)), 1u);
  }
  {
    using L = encoding::MaskPointerDag;
    const std::vector<uint8_t> b = encodeWith(Encoding::MaskPointerDag, set);
    ASSERT_EQ(b.size(), 32u);
    EXPECT_EQ(load<L::Word>(b.data() + L::kLevelCountAt), 2u);
    EXPECT_EQ(load<L::Word>(b.data() + L::levelWordsAt(0)), 3u);
    EXPECT_EQ(load<L::Word>(b.data() + L::levelWordsAt(1)), L::kLeafWords);  // one leaf
    const uint64_t root = L::levelsAt(2);
    EXPECT_EQ(load<L::Word>(b.data() + root), 0x81u);
    EXPECT_EQ(load<L::Word>(b.data() + root + L::kWordBytes), 0u);
    EXPECT_EQ(load<L::Word>(b.data() + root + 2 * L::kWordBytes), 0u);
    EXPECT_EQ(load<encoding::LeafMask>(b.data() + root + 3 * L::kWordBytes), 1u);
    // The levels as the decoder and the tracer find them.
    const std::vector<MaskPointerDagLevel> levels = maskPointerDagLevels(b, 3);
    ASSERT_EQ(levels.size(), 2u);
    EXPECT_EQ(levels[0].at, root);
    EXPECT_EQ(levels[0].words, 3u);
    EXPECT_EQ(levels[1].at, root + 3 * L::kWordBytes);
    EXPECT_EQ(levels[1].words, L::kLeafWords);
  }
}

TEST(EncodingLayout, AMaskPointerDagIsViewedInPlaceAsTheDagItEncodes) {
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(6, 3)));
  const std::vector<uint8_t> bytes = encodeMaskPointerDag(dag.view());
  // Leaves 4 modulo 8 bytes in: copied aligned, or viewed where they lie.
  for (size_t shift : {size_t{0}, size_t{4}}) {
    std::vector<uint64_t> storage(bytes.size() / 8 + 2);
    uint8_t* at = reinterpret_cast<uint8_t*>(storage.data()) + shift;
    std::memcpy(at, bytes.data(), bytes.size());
    std::vector<uint64_t> aligned;
    const DagView view = viewMaskPointerDag({at, bytes.size()}, 6, aligned);
    ASSERT_EQ(view.interior.size(), dag.interior.size());
    for (size_t l = 0; l < dag.interior.size(); ++l)
      EXPECT_TRUE(std::ranges::equal(view.interior[l], dag.interior[l])) << "level " << l;
    EXPECT_TRUE(std::ranges::equal(view.leaves, dag.leaves));
  }
  std::vector<uint64_t> aligned;
  EXPECT_THROW(viewMaskPointerDag(bytes, 7, aligned), Error);  // the level count names depth 6
  std::vector<uint8_t> longer = bytes;
  longer.push_back(0);
  EXPECT_THROW(viewMaskPointerDag(longer, 6, aligned), Error);
}

}  // namespace svodag
