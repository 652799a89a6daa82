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
#include "formats/compact_walk.h"
#include "formats/file_io.h"
#include "formats/stats.h"
#include "formats/svdag.h"
#include "formats/vdb.h"
#include "pipeline/build.h"

using namespace svodag;

namespace {

int runStats(const std::string& path, bool json, uint64_t memoryLimit,
             const std::string& colourReference) {
  const SvdagFile file = SvdagFile::open(path);
  DagStats stats = computeStats(file.contents(), path,
                                std::filesystem::temp_directory_path().string(), memoryLimit);
  if (!colourReference.empty()) {
    const SvdagFile reference = SvdagFile::open(colourReference);
    stats.colour = colourStats(file.contents(), &reference.contents(), colourReference);
    reference.throwIfChanged();
  }
  file.throwIfChanged();
  std::cout << (json ? statsJson(stats) + "\n" : statsTable(stats));
  return 0;
}

int runExportVdb(const std::string& in, const std::string& out, VdbGridType type,
                 uint64_t memoryLimit, bool force) {
  refuseToReplace(out, force);
  // A compact file's voxels come from its levels in place, never from its plain DAG.
  const SvdagFile file = SvdagFile::open(in, false);
  const SvdagContents& c = file.contents();
  const bool compact = !c.compactLevels.empty();
  const TreeCounts counts =
      compact ? countCompactTree(c.dag.depth, c.compactLevels) : countTree(c.dag);
  checkExpansionFits(in, "export", exportVdbBytes(counts, c.dag.depth, type), memoryLimit);
  const VoxelSet voxels =
      compact ? decodeCompactDag(c.dag.depth, c.compactLevels) : decodeDag(c.dag);
  file.throwIfChanged();
  exportVdb(voxels, file.contents().transform, out, "svodag", type);
  return 0;
}

int runImportVdb(const std::string& in, const std::string& out, const std::string& gridName,
                 uint64_t memoryLimit, bool force) {
  refuseToReplace(out, force);
  // OpenVDB opens the file by its path: checked here first, so that a FIFO
  // or a device is refused rather than waited on or read forever.
  { const InputFile input(in); }
  const ImportedVolume volume = importVdb(
      in, gridName.empty() ? std::nullopt : std::optional<std::string>(gridName), memoryLimit);
  const uint64_t voxels = writeImportedVolume(volume, in, out);
  std::fprintf(stderr, "%s: %llu voxels from %s\n", out.c_str(),
               static_cast<unsigned long long>(voxels), in.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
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
      return runExportVdb(c.in, c.out, parseVdbGridType(c.gridType), memoryLimit, c.force);
    return runImportVdb(c.in, c.out, c.gridName, memoryLimit, c.force);
  } catch (...) {
    return reportFailure();
  }
}
