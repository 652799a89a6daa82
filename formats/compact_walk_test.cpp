// The compact levels walked in place give the plain DAG's tree counts and voxels.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "core/reduce.h"
#include "formats/compact.h"
#include "formats/compact_walk.h"
#include "formats/svdag.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

TEST(CompactWalk, CountsAndVoxelsAreThePlainDags) {
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("svodag-compact-walk-" + std::to_string(::getpid()) + ".svdag"))
                               .string();
  for (int depth : {3, 4, 6, 9})
    for (uint64_t seed : {1, 2, 3})
      for (SymmetryGroup group : {SymmetryGroup::Reflections, SymmetryGroup::Full}) {
        const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(depth, seed)));
        writeCompactSvdag(path, dag.view(), group, {}, "{}");
        const SvdagFile file = SvdagFile::open(path, false);
        ASSERT_TRUE(file.contents().decoded == nullptr);  // nothing expanded
        const auto& levels = file.contents().compactLevels;
        const TreeCounts plain = countTree(dag.view()), compact = countCompactTree(depth, levels);
        EXPECT_EQ(compact.svoNodesPerLevel, plain.svoNodesPerLevel) << depth << " " << seed;
        EXPECT_EQ(compact.voxels, plain.voxels);
        EXPECT_EQ(decodeCompactDag(depth, levels), decodeDag(dag.view())) << depth << " " << seed;
      }
  std::filesystem::remove(path);
}

}  // namespace svodag
