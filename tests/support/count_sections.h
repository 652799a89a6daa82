#pragma once
// The writer's count sections against the counts as u64 encoded (what the
// reader recomputes), for the plain and the compact layouts alike.
#include <gtest/gtest.h>

#include <vector>

#include "formats/colour_attribute.h"

namespace svodag::testing {

// `released`: the levels let go, in order; each once, after the level above it is counted.
inline void expectTheCountsEncoded(const CountSections& sections, const CellCounts& counts,
                                   const std::vector<int>& released, int depth) {
  EXPECT_EQ(sections.totals, counts.totals);
  ASSERT_EQ(sections.sections.size(), size_t(depth - 2));
  EXPECT_TRUE(sections.sections[0].empty());
  for (int l = 1; l < depth - 2; ++l)
    EXPECT_EQ(sections.sections[size_t(l)], encodeCounts(counts, l)) << "level " << l;
  std::vector<int> expected;
  for (int l = depth - 2; l >= 0; --l) expected.push_back(l);
  EXPECT_EQ(released, expected);
}

}  // namespace svodag::testing
