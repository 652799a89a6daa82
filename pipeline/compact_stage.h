#pragma once
// The build's compact stage (--encoding compact; docs/compact.md, "Out of
// core"): the merged plain levels reduced under a group of cube transforms
// and encoded, level by level from the leaves up, to the bytes `svodag
// convert` gives for the plain file.
//
// The canonical reduced DAG is a function of the voxels (docs/format.md,
// section 14), so it is reduced from the merged plain DAG, one level at a
// time: each plain level is read front to back through a buffer, each of its
// nodes mapped to its class over the reduced level below, the classes
// folded and sorted. The stored order of a level depends on the references
// the level above makes, so a level is encoded once the one above it is
// reduced: memory holds two reduced levels and one level's map from plain
// node to class, never the DAG; past its share of --memory, not even those:
// the same steps run as external sorts whose runs are spilled to disk.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/interrupter.h"
#include "core/symmetry.h"
#include "formats/svdag.h"

namespace svodag {

struct CompactStageOptions {
  SymmetryGroup group = SymmetryGroup::Full;
  std::function<std::string(int)> levelPath;  // the file for compact level g
  std::function<void(int)> onLevel;           // after each level is reduced (crash points)
  int threads = 1;  // for each level's classes, fold, sort and encoding (in memory)
  // What the stage's vectors may hold (MemoryPlan::compactLevels). When the
  // in-memory reduction could take more, the stage spills: the same steps as
  // external sorts, their runs in unlinked files named by `spillPath`.
  // Error (Limit) only below what the spilling needs (16 MiB).
  uint64_t memoryLimit = UINT64_MAX;
  std::function<std::string(const std::string&)> spillPath;  // a work file of that name
  // Called with the most the spilled runs may take on disk, before the
  // stage spills (the build's free-space and --max-disk checks); none: not checked.
  std::function<void(uint64_t)> beforeSpilling;
  bool spill = false;  // spill whatever the limit (tests)
  // Hand the levels reduced in memory to the spilling path before this
  // level, as when its bound is past the limit (tests); -1: only then.
  int spillAtLevel = -1;
  // What each sort holds before it writes a run when spilling; 0: a quarter
  // of what memoryLimit leaves the sorts. Tests set it small (many runs).
  uint64_t spillSortBytes = 0;
  // Checked at each level (Error Cancelled); none: never.
  const Interrupter* interrupter = nullptr;
};

struct CompactedDag {
  std::vector<LevelSource> levels;  // root first, every level in a file
  uint64_t nodes = 0;               // reduced nodes in all levels
  uint64_t peakBytes = 0;           // the most the stage's own vectors held at once
  // Levels reduced, in memory or spilling: each once (a level reduced in
  // memory is handed on, not reduced again, when a later one spills).
  int reductions = 0;
};

// `plain`: the merged levels of a depth-`depth` DAG, root first (MergedDag::levels()).
CompactedDag compactMergedLevels(int depth, const std::vector<LevelSource>& plain,
                                 const CompactStageOptions& options);

}  // namespace svodag
