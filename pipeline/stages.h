#pragma once
// The stages of the tiled build after the scan (docs/architecture.md), as
// build() (pipeline/build.cpp) and the cluster steps (pipeline/cluster.cpp)
// run them: partition, tiles, merge, write. Each resumes from the journal:
// what the work directory holds and the journal names is not done again.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/interrupter.h"
#include "core/world.h"
#include "pipeline/budget.h"
#include "pipeline/colour_merge.h"
#include "formats/mesh/triangle_stream.h"  // ReadOptions
#include "pipeline/merge.h"
#include "pipeline/partition.h"
#include "pipeline/tiling.h"
#include "pipeline/voxelize.h"

namespace svodag {

class Journal;
class Progress;
class WorkDir;
struct BuildOptions;
struct BuildReport;
struct SourceFile;

// Triangles read and handed on at a time, by every pass over the inputs.
constexpr size_t kBatchTriangles = 65536;

// What every stage of one tiled build shares.
struct BuildContext {
  const BuildOptions& options;
  VoxelMode mode;
  Fill fill;
  BinBy binBy;
  int threads;
  // The build makes colour levels (docs/colour.md): colour is on and a
  // triangle of the inputs has a colour (the scan found it).
  bool coloured;
  MemoryPlan memory;
  const ReadOptions& read;
  const WorkDir& work;
  Journal& journal;  // where this step records what it finished
  Progress& progress;
  TileGrid grid;
  WorldTransform transform;
  std::string sceneName;
  // The tiles stage: the journals that list finished tiles (a build's own;
  // a merge's and a shard's: every shard's too), and which tiles to build:
  // all, those with index = shard (mod shards), or none (a merge).
  std::vector<const Journal*> tileJournals;
  int shard = 0, shards = 1;
  bool buildTiles = true;
  // A shard or a merge: the plan's journal holds the scan and the
  // partition, and the bins must be there (shards never partition).
  const Journal* planJournal = nullptr;
  // Checked before each stage, batch, tile and merge level.
  const Interrupter& interrupter = Interrupter::never();
};

// The grid for the scene's bounds: --depth fits it to the largest extent,
// --voxel-size takes the smallest depth that holds the bounds (and sets `depth`).
WorldTransform sceneGrid(const Bounds& bounds, const BuildOptions& options,
                         const std::string& sceneName, int& depth);

// Stage 2: the triangles of `goodInputs` into bins, unless the journal's bins are there.
std::unique_ptr<TriangleBins> partitionStage(const BuildContext& c,
                                             const std::vector<const InputFile*>& goodInputs,
                                             BuildReport& report);
// Stage 3: the tiles; returns those that hold voxels, in order (none for a
// shard), and, coloured, their colour files into `colourFiles`.
std::vector<TileDagFile> tileStage(const BuildContext& c, const TriangleBins& bins,
                                   BuildReport& report,
                                   std::vector<TileColourFile>* colourFiles = nullptr);
// Stage 4: the tiles merged level by level, then the levels above them.
MergedDag mergeStage(const BuildContext& c, const std::vector<TileDagFile>& tileFiles,
                     BuildReport& report);
// Stage 4, colour (after mergeStage): every level's colours from the tiles'
// (colour_merge.h); none when the build makes no colour.
std::vector<ColourLevelSource> colourMergeStage(const BuildContext& c,
                                                const std::vector<TileColourFile>& colourFiles);
// Stage 5: the file, atomically, and the journal's "done" before its rename.
void writeStage(const BuildContext& c, const MergedDag& merged,
                const std::vector<ColourLevelSource>& colourLevels,
                const std::vector<SourceFile>& sources, BuildReport& report);
// The file `output`, checked in full, when it is the one the last "done" of
// `journal` (at `journalPath`) names in the encoding `symmetry`: its voxels,
// bytes and depth. Nothing for any other file, or none (a run killed after
// the rename finds its output finished by this).
std::optional<BuildReport> outputTheJournalNames(const Journal& journal,
                                                 const std::string& journalPath,
                                                 const std::string& output, int symmetry);

// svodag plan: the tile jobs in the work directory's plan.json, for a
// cluster's scheduler; returns their number (pipeline/cluster.cpp).
uint64_t writePlan(const BuildContext& c, const TriangleBins& bins,
                   const std::vector<std::string>& goodInputs);

}  // namespace svodag
