// svodag-vdb: svodag's commands that use OpenVDB (stats, export --vdb,
// import --vdb). svodag runs it in its own place for them, with the same
// arguments (apps/commands.h), so that only these commands load OpenVDB.
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <iostream>

#include "apps/commands.h"
#include "core/dag.h"
#include "core/error.h"
#include "formats/colour_attribute.h"
#include "formats/compact_walk.h"
#include "formats/file_io.h"
#include "formats/stats.h"
#include "formats/svdag.h"
#include "formats/vdb.h"
#include "pipeline/build.h"

using namespace svodag;

namespace {

// SvdagFile::read of `path`, refused before the copy where the file alone
// passes the memory limit (what `task` needs beyond it is checked after).
SvdagFile readWithin(const std::string& path, const std::string& task, uint64_t memoryLimit,
                     bool expandCompact) {
  return SvdagFile::read(path, expandCompact, [&](uint64_t bytes) {
    checkExpansionFits(path, task + " (a copy of the file)", bytes, memoryLimit);
  });
}

int runStats(const std::string& path, bool json, uint64_t memoryLimit,
             const std::string& colourReference) {
  // A copy: the stats walk the plain DAG without bounds on its references.
  const SvdagFile file = readWithin(path, "stats", memoryLimit, true);
  DagStats stats = computeStats(file.contents(), path,
                                std::filesystem::temp_directory_path().string(), memoryLimit);
  if (!colourReference.empty()) {
    const SvdagFile reference = readWithin(colourReference, "stats", memoryLimit, true);
    stats.colour = colourStats(file.contents(), &reference.contents(), colourReference);
  }
  std::cout << (json ? statsJson(stats) + "\n" : statsTable(stats));
  return 0;
}

int runExportVdb(const std::string& in, const std::string& out, VdbGridType type,
                 uint64_t memoryLimit, bool force, bool withColour) {
  refuseToReplace(out, force);
  // A compact file's voxels come from its levels, never from its plain DAG;
  // from a copy: a plain DAG's decoding does not bound its references.
  const SvdagFile file = readWithin(in, "export", memoryLimit, false);
  const SvdagContents& c = file.contents();
  const bool compact = !c.compactLevels.empty();
  const TreeCounts counts =
      compact ? countCompactTree(c.dag.depth, c.compactLevels) : countTree(c.dag);
  const bool coloured = withColour && c.colour;
  checkExpansionFits(
      in, "export",
      exportVdbBytes(counts, c.dag.depth, type, coloured ? c.colour->cellCount(c.dag.depth) : 0),
      memoryLimit);
  uint64_t nodes = 0;
  for (uint64_t n : counts.svoNodesPerLevel) nodes += n;
  const VoxelSet voxels =
      compact ? decodeCompactDag(c.dag.depth, c.compactLevels, nodes) : decodeDag(c.dag);
  const std::vector<Srgb8> colours =
      coloured ? c.colour->levelColours(c.dag.depth) : std::vector<Srgb8>{};
  exportVdb(voxels, file.contents().transform, out, "svodag", type, colours);
  return 0;
}

int runImportVdb(const VdbCommands& c, uint64_t memoryLimit) {
  refuseToReplace(c.out, c.force);
  // OpenVDB opens the file by its path: checked here first, so that a FIFO
  // or a device is refused rather than waited on or read forever.
  { const InputFile input(c.in); }
  const auto named = [](const std::string& name) {
    return name.empty() ? std::nullopt : std::optional<std::string>(name);
  };
  const ImportedVolume volume = importVdb(c.in, named(c.gridName), memoryLimit,
                                          c.colour ? named(c.colourGrid) : std::nullopt);
  const uint64_t voxels = writeImportedVolume(volume, c.in, c.out, c.colourMaxError);
  std::fprintf(
      stderr, "%s: %llu voxels from %s%s\n", c.out.c_str(), static_cast<unsigned long long>(voxels),
      c.in.c_str(),
      volume.colours.empty() ? "" : (", coloured by grid '" + volume.colourGridName + "'").c_str());
  return 0;
}

}  // namespace

static int runSvodagVdb(int argc, char** argv) {
  ignoreFileSizeSignal();
  CLI::App app{"svodag-vdb: svodag's commands that use OpenVDB (svodag runs it for them)"};
  app.require_subcommand(1);
  VdbCommands c;
  addVdbCommands(app, c);
  if (const std::optional<int> stop = parseCommandLine(app, argc, argv)) return *stop;
  try {
    const uint64_t memoryLimit =
        c.memory.empty() ? defaultMemoryBudget() : parseByteSize(c.memory, "--memory");
    if (*c.stats) return runStats(c.path, c.json, memoryLimit, c.colourReference);
    if (*c.exportVdb)
      return runExportVdb(c.in, c.out, parseVdbGridType(c.gridType), memoryLimit, c.force,
                          c.colour);
    return runImportVdb(c, memoryLimit);
  } catch (...) {
    return reportFailure();
  }
}

// What the command printed is part of its work (finishStandardOutput).
int main(int argc, char** argv) { return finishStandardOutput(runSvodagVdb(argc, argv)); }
