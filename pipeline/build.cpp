// The build driver: the five stages in order (docs/architecture.md). Each
// stage lives in its own file (pipeline/stages.cpp), the journal's records
// and the manifest in pipeline/resume.cpp, the cluster's steps in
// pipeline/cluster.cpp; here are the scan and the order of things.
#include "pipeline/build.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <span>

#include "core/crash_point.h"
#include "core/error.h"
#include "core/interrupter.h"
#include "core/parallel.h"
#include "formats/file_io.h"
#include "formats/mesh/triangle_stream.h"
#include "formats/svdag.h"
#include "pipeline/build_checks.h"
#include "pipeline/json_text.h"
#include "pipeline/metadata.h"
#include "pipeline/progress.h"
#include "core/reduce.h"
#include "pipeline/tile.h"
#include "pipeline/resume.h"
#include "pipeline/stages.h"
#include "pipeline/voxelize.h"
#include "pipeline/workdir.h"

namespace svodag {

namespace fs = std::filesystem;

namespace {

struct SceneScan {
  Bounds bounds;
  uint64_t triangles = 0;
  uint64_t skipped = 0;
  std::vector<std::string> warnings;   // the readers', per input
  bool coloured = false;               // a triangle has a colour (read with colour on)
  std::vector<std::string> sideFiles;  // every input's meshSideFiles, sorted, each once
};

void include(Bounds& bounds, bool& any, const Point3& v) {
  if (!any) bounds.min = bounds.max = v, any = true;
  for (int a = 0; a < 3; ++a) {
    bounds.min[a] = std::min(bounds.min[a], v[a]);
    bounds.max[a] = std::max(bounds.max[a], v[a]);
  }
}

// Pass 1: the bounds of every triangle of every input (their union is the
// scene). With `badInputs`, an input that fails to read is left out and
// named there, instead of failing the build.
SceneScan scanScene(const std::vector<InputFile>& inputs, const ReadOptions& read,
                    Progress* progress = nullptr,
                    std::vector<std::pair<size_t, std::string>>* badInputs = nullptr,
                    const Interrupter& interrupter = Interrupter::never()) {
  SceneScan scan;
  bool any = false;
  std::vector<Triangle> batch;
  for (size_t index = 0; index < inputs.size(); ++index) {
    SceneScan file;
    bool fileAny = false;
    try {
      auto stream = openTriangleStream(inputs[index], read);
      while (stream->next(batch, kBatchTriangles) > 0) {
        for (const Triangle& t : batch)
          for (const Point3& v : t.v) include(file.bounds, fileAny, v);
        if (const std::vector<SurfaceColour>* colours = stream->colours();
            colours && !file.coloured)
          file.coloured = std::any_of(colours->begin(), colours->end(),
                                      [](const SurfaceColour& c) { return c.coloured; });
        file.triangles += batch.size();
        if (progress) progress->addTriangles(batch.size());
        crashPoint("scan-batch");
        interrupter.check("while scanning " + inputs[index].path());
      }
      file.skipped = stream->skippedTriangles();
      file.warnings = stream->warnings();
      file.sideFiles = meshSideFiles(*stream);
    } catch (const Error& e) {
      if (!badInputs || e.kind() != ErrorKind::Input) throw;
      badInputs->push_back({index, e.what()});
      continue;
    }
    if (progress) progress->advance();
    if (fileAny)
      include(scan.bounds, any, file.bounds.min), include(scan.bounds, any, file.bounds.max);
    scan.triangles += file.triangles;
    scan.skipped += file.skipped;
    scan.coloured = scan.coloured || file.coloured;
    scan.warnings.insert(scan.warnings.end(), file.warnings.begin(), file.warnings.end());
    scan.sideFiles.insert(scan.sideFiles.end(), file.sideFiles.begin(), file.sideFiles.end());
  }
  std::sort(scan.sideFiles.begin(), scan.sideFiles.end());
  scan.sideFiles.erase(std::unique(scan.sideFiles.begin(), scan.sideFiles.end()),
                       scan.sideFiles.end());
  if (badInputs && badInputs->size() == inputs.size()) {
    // Nothing is left to build: the inputs' own errors are the message.
    std::string all;
    for (const auto& bad : *badInputs) all += (all.empty() ? "" : "\n") + bad.second;
    throw Error(ErrorKind::Input, all);
  }
  if (scan.triangles == 0) {
    // What the readers skipped is why (a glTF of points or lines): said here, as the build stops.
    std::string why;
    for (const std::string& warning : scan.warnings) why += (why.empty() ? " (" : "; ") + warning;
    throw Error(ErrorKind::Input, (inputs.size() == 1 ? inputs[0].path() : "the input meshes") +
                                      ": no triangles" + (why.empty() ? "" : why + ")"));
  }
  return scan;
}

// Pass 2: every batch split between the threads' voxelizers.
VoxelSet voxelizeScene(const std::vector<InputFile>& inputs, const ReadOptions& read,
                       const WorldTransform& transform, int depth, VoxelMode mode, Fill fill,
                       int threads, VoxelizeStats& stats) {
  std::vector<Voxelizer> shares;
  for (int i = 0; i < threads; ++i) shares.emplace_back(transform, depth, mode, fill);
  std::vector<Triangle> batch;
  for (const InputFile& input : inputs) {
    auto stream = openTriangleStream(input, read);
    while (stream->next(batch, kBatchTriangles) > 0) {
      onThreads(threads, [&](int i) {
        const size_t begin = batch.size() * i / threads, end = batch.size() * (i + 1) / threads;
        shares[i].add(std::span<const Triangle>(batch).subspan(begin, end - begin));
      });
    }
  }
  return Voxelizer::finishTogether(shares, &stats);
}

// --work, or by default OUTPUT.work beside the output.
std::string workRootOf(const BuildOptions& options) {
  return options.workDir.empty() ? options.output + ".work" : options.workDir;
}

// A finished build's work directory: the default one goes, a named one
// keeps its manifest and journal; --keep-work keeps everything.
void cleanUpWork(const WorkDir& work, bool defaultWork, bool keepWork) {
  if (keepWork) return;
  if (defaultWork) {
    std::error_code error;
    std::filesystem::remove_all(work.root(), error);
  } else {
    work.removeArtifacts();
  }
}

// A texture (or MTL, glTF buffer) saved over during the build: tiles of
// two textures. Refused as a changed input is (checkUnchanged).
void checkSideFilesUnchanged(const WorkDir& work) {
  if (const std::string changes = sideFileChanges(readText(work.manifest())); !changes.empty())
    throw Error(ErrorKind::Input, "a file the meshes read changed during the build:\n" + changes +
                                      "nothing was written, " + work.root() +
                                      " is kept (give --force to build the files as they are now)");
}

}  // namespace

// --colour-error: each channel's bound, in 8-bit codes.
void checkColourError(int error) {
  if (error < 0 || error > 255)
    throw Error(ErrorKind::Usage,
                "--colour-error " + std::to_string(error) + ": want an integer 0..255");
}

BuildReport buildInMemory(const BuildOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  if (options.inputs.empty()) throw Error(ErrorKind::Usage, "build: no input meshes");
  checkGridChoice(options);

  // Parameters first: a typo must not cost a pass over the inputs.
  const VoxelMode mode = parseMode(options.mode);
  const Fill fill = parseFill(options.fill);
  const int threads = threadCount(options.threads);
  ReadOptions read;
  read.skipBad = options.skipBad;
  read.sideFilesUnder = options.sideFilesUnder;
  const std::string sceneName = options.inputs.size() == 1 ? options.inputs[0] : "the input meshes";
  std::vector<InputFile> inputs;
  for (const std::string& path : options.inputs) inputs.emplace_back(path);
  const SceneScan scan = scanScene(inputs, read);
  int depth = options.depth;
  const WorldTransform transform = sceneGrid(scan.bounds, options, sceneName, depth);

  VoxelizeStats voxelizeStats;
  const VoxelSet voxels =
      voxelizeScene(inputs, read, transform, depth, mode, fill, threads, voxelizeStats);
  if (voxels.bricks.empty())
    throw Error(
        ErrorKind::Input,
        sceneName + (fill == Fill::Solid ? ": no voxel centre is inside the mesh (is it closed? " +
                                               std::to_string(voxelizeStats.openRays) +
                                               " rays met it an odd number of times)"
                                         : ": no voxels (the mesh lies outside the grid)"));
  BuildReport report;
  report.triangles = scan.triangles;
  report.skippedTriangles = scan.skipped;
  report.inputWarnings = scan.warnings;
  report.voxels = voxels.voxelCount();
  report.depth = depth;
  report.candidatePairs = voxelizeStats.candidatePairs;
  report.exactTests = voxelizeStats.exactTests;
  report.fileBytes =
      writeVoxels(options.output, voxels, transform,
                  buildMetadata(options, sourcesOf(inputs), depth, transform, report.triangles,
                                report.skippedTriangles, report.voxels),
                  &report);
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

// ---- The tiled build ------------------------------------------------------

BuildReport build(const BuildOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  if (options.inputs.empty()) throw Error(ErrorKind::Usage, "build: no input meshes");
  checkGridChoice(options);
  if (options.output.empty() && !options.planOnly)
    throw Error(ErrorKind::Usage, "build: no output file");
  if (options.planOnly && options.workDir.empty())
    throw Error(ErrorKind::Usage, "plan: give --work (the shared directory the tile jobs use)");
  const VoxelMode mode = parseMode(options.mode);
  const Fill fill = parseFill(options.fill);
  Progress progress(parseProgressFormat(options.progress));
  const Interrupter& stop = options.interrupter ? *options.interrupter : Interrupter::never();
  const int threads = threadCount(options.threads);
  const uint64_t budget = options.memoryBudget > 0 ? options.memoryBudget : defaultMemoryBudget();
  // Each input is opened once and read through that descriptor by every
  // pass (checksum, scan, partition), so that all of them read one file; a
  // FIFO, a device or a missing file fails here, before any work directory.
  checkOpenFileLimit(threads, options.inputs.size());
  if (!options.planOnly) checkOutputFolderWritable(options.output);
  std::vector<InputFile> inputs;
  for (const std::string& path : options.inputs) inputs.emplace_back(path);
  ReadOptions read;
  read.skipBad = options.skipBad;
  read.vertexMemoryBudget = MemoryPlan::of(budget).vertexStore;
  read.colour = options.colour;
  read.sideFilesUnder = options.sideFilesUnder;
  read.textureBudget = textureBudgetOf(MemoryPlan::of(budget, options.colour));
  checkColourError(options.colourMaxError);

  // The work directory: a rerun of the same build continues; a different
  // build is refused unless --force.
  const bool defaultWork = options.workDir.empty();
  WorkDir work(workRootOf(options));
  Journal journal(work.journal());
  // A failed build leaves no debris: the default work directory goes when
  // nothing in it is finished work a rerun would reuse (a --work directory
  // the user named stays).
  struct DiscardUnusedWork {
    const WorkDir& work;
    const Journal& journal;
    bool discard;
    int exceptions = std::uncaught_exceptions();
    ~DiscardUnusedWork() {
      if (!discard || std::uncaught_exceptions() <= exceptions || !journal.entries().empty())
        return;
      std::error_code error;
      fs::remove_all(work.root(), error);
    }
  } discardUnusedWork{work, journal, defaultWork};
  read.temporaryDirectory = work.root();
  // What a killed run was writing when it died.
  const fs::path outputPath(options.output);
  if (!options.planOnly)
    removeStaleTemporaries(outputPath.parent_path().string(),
                           outputPath.filename().string() + ".tmp-");
  for (const std::string& folder : work.folders()) removeStaleTemporaries(folder);
  std::vector<uint64_t> checksums;
  for (const InputFile& input : inputs) checksums.push_back(input.checksum());
  BuildReport report;
  const std::string sceneName = options.inputs.size() == 1 ? options.inputs[0] : "the input meshes";

  const std::string before = readText(work.manifest());
  if (before.empty()) {
    // No manifest: whatever else is there is not known to be this build's,
    // and is cleared only when it is svodag's own debris.
    if (const std::string foreign = work.foreignEntry(); !foreign.empty()) {
      discardUnusedWork.discard = false;  // not ours to remove
      throw Error(ErrorKind::Usage,
                  work.root() + ": not a work directory of svodag (it holds " + foreign +
                      " and no manifest.json); give a new or empty --work directory");
    }
    journal.clear();
    work.removeArtifacts();
  }
  // The side files the earlier run's readers read: unchanged, with the
  // same inputs, the readers would read them again (the scan learns them).
  std::vector<SideFile> sideFiles = sideFilesNow(sideFilesOfManifest(before));
  auto manifestFor = [&](int tileDepth) {
    return manifestJson(inputs, checksums, options, tileDepth, sideFiles);
  };

  // Stage 1: scan (bounds and counts) unless the journal has it. A manifest
  // that matches in everything but the tile depth is this build's: its scan
  // can be trusted, and its tile depth is kept unless one is given.
  int tileDepth = options.tileDepth;
  std::optional<ScanRecord> scanned;
  if (int oldTileDepth = 0;
      !before.empty() && sameBuildButTileDepth(before, manifestFor(0), oldTileDepth)) {
    scanned = ScanRecord::last(journal, work.journal());
    if (tileDepth == 0) tileDepth = oldTileDepth;
  }
  SceneScan scan;
  std::vector<std::pair<size_t, std::string>> badInputs;
  if (scanned) {
    scan.triangles = scanned->triangles;
    scan.skipped = scanned->skipped;
    scan.bounds = scanned->bounds;
    scan.coloured = scanned->coloured;
    for (uint64_t index : scanned->badInputs)
      badInputs.push_back({index, "left out (see the first run's report)"});
  } else {
    progress.beginStage("scan", options.inputs.size(), "files");
    stop.check("before the scan");
    scan = scanScene(inputs, read, &progress, options.strict ? nullptr : &badInputs, stop);
    sideFiles = sideFilesNow(scan.sideFiles);
    progress.endStage();
  }
  std::vector<const InputFile*> goodInputs;
  std::vector<std::string> goodPaths;
  for (size_t i = 0; i < inputs.size(); ++i)
    if (std::none_of(badInputs.begin(), badInputs.end(),
                     [&](const auto& b) { return b.first == i; }))
      goodInputs.push_back(&inputs[i]), goodPaths.push_back(inputs[i].path());
  for (const auto& b : badInputs) report.skippedInputs.push_back(b.second);

  int depth = options.depth;
  const WorldTransform transform = sceneGrid(scan.bounds, options, sceneName, depth);
  const bool coloured = options.colour && scan.coloured;
  if (coloured && fill == Fill::Solid)
    throw Error(ErrorKind::Usage, sceneName +
                                      ": has colour, which is not computed with --fill solid; "
                                      "give --no-colour");
  if (tileDepth == 0)
    tileDepth = chooseTileDepth(depth, budget, threads, fill == Fill::Solid, coloured);
  if (const std::string problem = tileDepthProblem(tileDepth, depth); !problem.empty())
    throw Error(ErrorKind::Usage, "--tile-depth " + std::to_string(tileDepth) + ": " + problem);
  adoptManifest(work, journal, before, manifestFor(tileDepth), options.force);
  if (!lastEntry(journal, "scan")) {
    ScanRecord record{.triangles = scan.triangles,
                      .skipped = scan.skipped,
                      .bounds = scan.bounds,
                      .badInputs = {},
                      .coloured = scan.coloured};
    for (const auto& b : badInputs) record.badInputs.push_back(b.first);
    journal.append(record.fields());
  }
  crashPoint("scan-done");
  report.triangles = scan.triangles;
  report.skippedTriangles = scan.skipped;
  report.inputWarnings =
      scan.warnings;  // empty when the scan was resumed: the first run reported them
  report.depth = depth;
  report.tileDepth = tileDepth;
  report.memoryBudget = budget;

  const BuildContext context{.options = options,
                             .mode = mode,
                             .fill = fill,
                             .binBy = fill == Fill::Solid ? BinBy::Column : BinBy::Tile,
                             .threads = threads,
                             .coloured = coloured,
                             .memory = MemoryPlan::of(budget, coloured),
                             .read = read,
                             .work = work,
                             .journal = journal,
                             .progress = progress,
                             .grid = TileGrid{depth, tileDepth},
                             .transform = transform,
                             .sceneName = sceneName,
                             .tileJournals = {&journal},
                             .interrupter = stop};
  const std::unique_ptr<TriangleBins> bins = partitionStage(context, goodInputs, report);
  if (options.planOnly) {
    checkUnchanged(inputs, work);
    checkSideFilesUnchanged(work);
    report.tiles = writePlan(context, *bins, goodPaths);
    report.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    report.peakResidentBytes = currentMemoryUse().peak;
    progress.finish(jsonText(nlohmann::json{{"work", work.root()}, {"tile_jobs", report.tiles}}));
    return report;
  }
  std::vector<TileColourFile> colourFiles;
  const std::vector<TileDagFile> tileFiles = tileStage(context, *bins, report, &colourFiles);
  const MergedDag merged = mergeStage(context, tileFiles, report);
  const std::vector<ColourLevelSource> colourLevels = colourMergeStage(context, colourFiles);
  report.coloured = coloured;
  checkUnchanged(inputs, work);
  checkSideFilesUnchanged(work);
  std::vector<SourceFile> goodSources;
  for (const InputFile* input : goodInputs) goodSources.push_back({input->path(), input->bytes()});
  writeStage(context, merged, colourLevels, goodSources, report);
  cleanUpWork(work, defaultWork, options.keepWork);
  report.peakResidentBytes = currentMemoryUse().peak;
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  progress.finish(jsonText(nlohmann::json{{"output", options.output},
                                          {"triangles", report.triangles},
                                          {"depth", depth},
                                          {"tile_depth", tileDepth},
                                          {"voxels", report.voxels},
                                          {"svo_nodes", report.svoNodes},
                                          {"dag_nodes", report.dagNodes},
                                          {"file_bytes", report.fileBytes},
                                          {"tiles", report.tiles},
                                          {"tiles_reused", report.tilesReused},
                                          {"peak_rss_bytes", report.peakResidentBytes},
                                          {"memory_budget_bytes", budget}}));
  return report;
}

std::optional<BuildReport> finishWrittenBuild(const BuildOptions& options) {
  const bool defaultWork = options.workDir.empty();
  const WorkLayout layout(workRootOf(options));
  std::error_code error;
  if (!fs::exists(layout.manifest(), error) || !fs::exists(layout.journal(), error))
    return std::nullopt;
  const WorkDir work(layout.root());
  const Journal journal(work.journal());
  const std::optional<ScanRecord> scan = ScanRecord::last(journal, work.journal());
  if (!scan) return std::nullopt;
  // The output, checked in full, is the file the journal says this build wrote ...
  std::optional<BuildReport> written =
      outputTheJournalNames(journal, work.journal(), options.output, options.symmetry);
  if (!written) return std::nullopt;
  BuildReport& report = *written;
  // ... and the work directory is this build's: the same inputs, as they are now, and parameters.
  std::vector<InputFile> inputs;
  std::vector<uint64_t> checksums;
  for (const std::string& path : options.inputs) inputs.emplace_back(path);
  for (const InputFile& input : inputs) checksums.push_back(input.checksum());
  int oldTileDepth = 0;
  const std::string manifest = readText(work.manifest());
  if (!sameBuildButTileDepth(
          manifest,
          manifestJson(inputs, checksums, options, 0, sideFilesNow(sideFilesOfManifest(manifest))),
          oldTileDepth))
    return std::nullopt;
  report.triangles = scan->triangles;
  report.skippedTriangles = scan->skipped;
  for (uint64_t index : scan->badInputs)
    if (index < options.inputs.size())
      report.skippedInputs.push_back(options.inputs[index] +
                                     ": left out (see the first run's report)");
  cleanUpWork(work, defaultWork, options.keepWork);
  return report;
}

}  // namespace svodag
