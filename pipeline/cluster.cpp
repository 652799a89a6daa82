// The tiled build in steps, for a cluster's scheduler (docs/cluster.md):
// the plan's list of tile jobs, a shard of the tiles (svodag tile), and the
// merge of a planned work directory (svodag merge). Each runs the stages of
// pipeline/stages.h over the plan's work directory.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/parallel.h"
#include "core/morton.h"
#include "formats/file_io.h"
#include "pipeline/build.h"
#include "pipeline/build_checks.h"
#include "pipeline/json_text.h"
#include "pipeline/metadata.h"
#include "pipeline/progress.h"
#include "pipeline/resume.h"
#include "pipeline/stages.h"
#include "pipeline/workdir.h"

namespace svodag {

namespace fs = std::filesystem;

uint64_t writePlan(const BuildContext& c, const TriangleBins& bins,
                   const std::vector<std::string>& goodInputs) {
  // The jobs: one per tile that holds triangles (solid fill: every tile of
  // a column that does), listed for the scheduler in plan.json.
  nlohmann::json jobs = nlohmann::json::array();
  for (uint64_t bin : bins.bins()) {
    if (c.binBy == BinBy::Tile) {
      jobs.push_back({{"tile", bin}, {"triangles", bins.triangles(bin)}});
      continue;
    }
    for (int64_t tz = 0; tz < c.grid.tilesPerAxis(); ++tz)
      jobs.push_back(
          {{"tile", c.grid.tileIndex(int64_t(bin / uint64_t(c.grid.tilesPerAxis())),
                                     int64_t(bin % uint64_t(c.grid.tilesPerAxis())), tz)},
           {"triangles", bins.triangles(bin)}});
  }
  // Tile t is built by shard t mod N of `svodag tile --shard I/N`.
  writeText(c.work.plan(), jsonText(nlohmann::json{{"tile_jobs", jobs.size()},
                                                   {"depth", c.grid.depth},
                                                   {"tile_depth", c.grid.tileDepth},
                                                   {"inputs", goodInputs},
                                                   {"tiles", jobs}}) +
                               "\n");
  return jobs.size();
}

namespace {

// A planned work directory, opened for a shard or the merge: the build's
// options come from its manifest, the grid from its scan, and the inputs
// are not read again (a shard reads only the bins).
struct PlannedWork {
  BuildOptions options;
  std::unique_ptr<WorkDir> work;
  std::unique_ptr<Journal> plan;                        // scan, partition; a merge appends here
  std::unique_ptr<Journal> shard;                       // a shard's own, which it appends to
  std::vector<std::unique_ptr<Journal>> shardJournals;  // every other shard's, read
  BuildReport report;
  int depth = 0;
  TileGrid grid;
  WorldTransform transform;
  std::vector<std::string> goodInputs;
  ReadOptions read;
  bool coloured = false;  // the plan's scan found colour, and colour is on
};

// The context of a shard or a merge over a planned work directory.
BuildContext plannedContext(PlannedWork& p, Progress& progress, int threadOption,
                            uint64_t memoryBudget, int shard, int shards, bool buildTiles,
                            const Interrupter* interrupter) {
  const int threads = threadCount(threadOption);
  const uint64_t budget = memoryBudget > 0 ? memoryBudget : defaultMemoryBudget();
  checkOpenFileLimit(threads);
  p.read.skipBad = p.options.skipBad;
  p.read.colour = p.options.colour;
  p.report.memoryBudget = budget;
  p.report.coloured = p.coloured;
  const Fill fill = parseFill(p.options.fill);
  BuildContext c{.options = p.options,
                 .mode = parseMode(p.options.mode),
                 .fill = fill,
                 .binBy = fill == Fill::Solid ? BinBy::Column : BinBy::Tile,
                 .threads = threads,
                 .coloured = p.coloured,
                 .memory = MemoryPlan::of(budget, p.coloured),
                 .read = p.read,
                 .work = *p.work,
                 .journal = p.shard ? *p.shard : *p.plan,
                 .progress = progress,
                 .grid = p.grid,
                 .transform = p.transform,
                 .sceneName = p.goodInputs.size() == 1 ? p.goodInputs[0] : "the input meshes",
                 .tileJournals = {p.plan.get()},
                 .shard = shard,
                 .shards = shards,
                 .buildTiles = buildTiles,
                 .planJournal = p.plan.get(),
                 .interrupter = interrupter ? *interrupter : Interrupter::never()};
  if (p.shard) c.tileJournals.push_back(p.shard.get());
  for (const auto& j : p.shardJournals) c.tileJournals.push_back(j.get());
  return c;
}

PlannedWork openPlanned(const std::string& workDir, WorkDir::Lock lock,
                        const std::string& journalPath) {
  PlannedWork p;
  p.work = std::make_unique<WorkDir>(workDir, lock);
  const std::string manifest = readText(p.work->manifest());
  if (manifest.empty())
    throw Error(ErrorKind::Usage, workDir + ": no plan here (run svodag plan first)");
  p.options = optionsOfManifest(manifest, p.work->manifest());
  if (const std::string changes = sideFileChanges(manifest); !changes.empty())
    throw Error(ErrorKind::Usage, p.work->manifest() +
                                      ": a file the planned meshes read is not as it was; what "
                                      "differs:\n" +
                                      changes + "run svodag plan again (with --force)");
  BuildOptions& o = p.options;
  o.workDir = workDir;
  // Only a step that holds the lock alone may cut the plan's torn tail.
  p.plan = std::make_unique<Journal>(p.work->journal(), lock == WorkDir::Lock::Exclusive);
  const std::optional<ScanRecord> scan = ScanRecord::last(*p.plan, p.work->journal());
  if (!scan || !lastEntry(*p.plan, "partition"))
    throw Error(ErrorKind::Usage, workDir + ": the plan did not finish (run svodag plan again)");
  for (size_t i = 0; i < o.inputs.size(); ++i)
    if (std::find(scan->badInputs.begin(), scan->badInputs.end(), i) == scan->badInputs.end())
      p.goodInputs.push_back(o.inputs[i]);
  p.report.triangles = scan->triangles;
  p.report.skippedTriangles = scan->skipped;
  p.coloured = o.colour && scan->coloured;
  const std::string sceneName = o.inputs.size() == 1 ? o.inputs[0] : "the input meshes";
  p.depth = o.depth;
  // A manifest edited by hand must not reach the voxelizer (exit 70) or the
  // octree with a grid the plan did not make.
  const bool byDepth = o.voxelSize == 0.0 && o.depth >= kMinDepth && o.depth <= kMaxDepth;
  const bool bySize = o.depth == 0 && o.voxelSize > 0 && std::isfinite(o.voxelSize);
  if (!byDepth && !bySize) {
    char size[32];
    std::snprintf(size, sizeof size, "%g", o.voxelSize);
    throw Error(ErrorKind::Format, p.work->manifest() + ": parameters depth " +
                                       std::to_string(o.depth) + ", voxel_size " + size +
                                       ": not a grid svodag plans (run svodag plan again)");
  }
  p.transform = sceneGrid(scan->bounds, o, sceneName, p.depth);
  if (const std::string problem = tileDepthProblem(o.tileDepth, p.depth); !problem.empty())
    throw Error(ErrorKind::Format, p.work->manifest() + ": tile_depth " +
                                       std::to_string(o.tileDepth) + ": " + problem +
                                       " (run svodag plan again)");
  p.grid = TileGrid{p.depth, o.tileDepth};
  p.report.depth = p.depth;
  p.report.tileDepth = o.tileDepth;
  if (!journalPath.empty()) p.shard = std::make_unique<Journal>(journalPath);
  // Other shards may still be appending to theirs: read them, never cut them.
  for (const std::string& path : p.work->shardJournals())
    if (path != journalPath) p.shardJournals.push_back(std::make_unique<Journal>(path, false));
  return p;
}

}  // namespace

BuildReport buildShard(const ShardOptions& s) {
  const auto start = std::chrono::steady_clock::now();
  if (s.shards < 1 || s.shard < 0 || s.shard >= s.shards)
    throw Error(ErrorKind::Usage, "--shard " + std::to_string(s.shard) + "/" +
                                      std::to_string(s.shards) + ": want I/N with 0 <= I < N");
  // The same shard twice at once is refused: it would write one journal twice.
  const WorkLayout layout(s.workDir);
  const std::string journalPath = layout.shardJournal(s.shard, s.shards);
  if (!pathExists(layout.manifest()))
    throw Error(ErrorKind::Usage, s.workDir + ": no plan here (run svodag plan first)");
  // This shard's lock first: its journal is opened (and repaired) only by
  // the one process that may append to it.
  const FileLock shardLock(layout.shardLock(s.shard, s.shards), FileLock::Mode::Exclusive,
                           journalPath + ": shard " + std::to_string(s.shard) + "/" +
                               std::to_string(s.shards) + " is running already");
  PlannedWork p = openPlanned(s.workDir, WorkDir::Lock::Shared, journalPath);
  for (const std::string& folder : {p.work->binsFolder(), p.work->tilesFolder()})
    removeStaleTemporaries(folder);
  Progress progress(parseProgressFormat(s.progress));
  const BuildContext c = plannedContext(p, progress, s.threads, s.memoryBudget, s.shard, s.shards,
                                        true, s.interrupter);
  const std::unique_ptr<TriangleBins> bins =
      partitionStage(c, {}, p.report);  // the plan's bins: inputs are not read
  tileStage(c, *bins, p.report);
  p.report.peakResidentBytes = currentMemoryUse().peak;
  p.report.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  progress.finish(jsonText(nlohmann::json{{"work", s.workDir},
                                          {"shard", s.shard},
                                          {"shards", s.shards},
                                          {"tiles", p.report.tiles},
                                          {"tiles_built", p.report.tilesBuilt},
                                          {"tiles_reused", p.report.tileJobsReused},
                                          {"voxels", p.report.voxels}}));
  return p.report;
}

std::optional<BuildReport> finishWrittenMerge(const MergePlanOptions& m) {
  std::error_code error;
  if (!fs::exists(m.output, error)) return std::nullopt;
  PlannedWork p = openPlanned(m.workDir, WorkDir::Lock::Exclusive, "");
  const std::optional<BuildReport> written =
      outputTheJournalNames(*p.plan, p.work->journal(), m.output, m.symmetry);
  if (written && !m.keepWork) p.work->removeArtifacts();
  return written;
}

BuildReport mergePlanned(const MergePlanOptions& m) {
  const auto start = std::chrono::steady_clock::now();
  if (m.output.empty()) throw Error(ErrorKind::Usage, "merge: no output file");
  checkOutputFolderWritable(m.output);
  PlannedWork p = openPlanned(m.workDir, WorkDir::Lock::Exclusive, "");
  const fs::path outputPath(m.output);
  removeStaleTemporaries(outputPath.parent_path().string(),
                         outputPath.filename().string() + ".tmp-");
  // No shard runs now (they share the lock this holds): whatever
  // temporaries are left, on any host, are stale.
  for (const std::string& folder : {p.work->tilesFolder(), p.work->levelsFolder()})
    for (const std::string& path : folderEntries(folder))
      if (fs::path(path).filename().string().find(".tmp-") != std::string::npos) {
        std::error_code ignored;
        fs::remove(path, ignored);
      }
  p.options.output = m.output;
  p.options.force = m.force;
  p.options.symmetry = m.symmetry;
  Progress progress(parseProgressFormat(m.progress));
  const BuildContext c =
      plannedContext(p, progress, m.threads, m.memoryBudget, 0, 1, false, m.interrupter);
  const std::unique_ptr<TriangleBins> bins =
      partitionStage(c, {}, p.report);  // the plan's bins: inputs are not read
  std::vector<TileColourFile> colourFiles;
  const std::vector<TileDagFile> tileFiles = tileStage(c, *bins, p.report, &colourFiles);
  const MergedDag merged = mergeStage(c, tileFiles, p.report);
  const std::vector<ColourLevelSource> colourLevels = colourMergeStage(c, colourFiles);
  writeStage(c, merged, colourLevels, sourcesAt(p.goodInputs), p.report);
  if (!m.keepWork) p.work->removeArtifacts();
  p.report.peakResidentBytes = currentMemoryUse().peak;
  p.report.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  progress.finish(jsonText(nlohmann::json{{"output", m.output},
                                          {"voxels", p.report.voxels},
                                          {"dag_nodes", p.report.dagNodes},
                                          {"file_bytes", p.report.fileBytes},
                                          {"tiles", p.report.tiles}}));
  return p.report;
}

}  // namespace svodag
