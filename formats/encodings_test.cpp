#include "formats/encodings.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/reduce.h"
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

}  // namespace svodag
