#pragma once
// The build driver: meshes in, one .svdag file out, out of core
// (docs/architecture.md): scan the inputs, partition the triangles into tile
// bins on disk, build each tile's minimal DAG, merge the tiles level by
// level, write the file. A work directory holds the steps done so far, so
// an interrupted build resumes. buildInMemory() is the same job without
// tiles, kept as the reference the tiled build must equal byte for byte.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/budget.h"  // --memory: parseMemoryBudget, defaultMemoryBudget

namespace svodag {

struct ImportedVolume;  // formats/vdb.h
class Interrupter;      // core/interrupter.h

struct BuildOptions {
  std::vector<std::string> inputs;
  std::string output;
  int depth = 0;                      // 0: derive from voxelSize
  double voxelSize = 0.0;             // 0: fit the grid to the bounds at `depth`
  std::string mode = "conservative";  // see pipeline/voxelize.h
  std::string fill = "surface";
  int threads = 0;       // 0: one per core
  bool skipBad = false;  // drop bad triangles (and count them) instead of failing
  // Colour (docs/colour.md): a mesh with colour gets its colour levels
  // (off: --no-colour, the bytes of a build without colour); each channel
  // within colourMaxError of them in the file (0..255, 0: lossless).
  bool colour = true;
  int colourMaxError = 0;
  std::string textureReader;  // the texture module (pipeline/texture.h); empty: beside svodag
  // Where every side file a mesh names (MTL libraries, textures, glTF
  // buffers and images) must lie (--side-files-under, formats/mesh/side_files.h);
  // empty: anywhere. Not part of the manifest: it changes no byte of the output.
  std::string sideFilesUnder;
  // 0: plain levels (version 1); 8 or 48: compact levels reduced under that
  // group (version 2), the bytes `svodag convert --encoding compact` gives.
  int symmetry = 0;

  // The tiled build only:
  uint64_t memoryBudget = 0;  // bytes; 0: defaultMemoryBudget()
  std::string workDir;  // empty: OUTPUT.work beside the output, removed once the file is written
  int tileDepth = 0;    // 0: from the memory budget
  std::string progress = "none";  // human, json or none (pipeline/progress.h)
  bool force = false;             // start over in a work directory made for another build
  bool strict = false;            // a bad input file fails the build instead of being skipped
  bool keepWork = false;          // keep the bins and tiles after the file is written
  bool planOnly = false;          // svodag plan: scan and partition, then stop (needs workDir)
  // Limits on one build's work (docs/robustness.md, "Limits on a build"),
  // not part of the manifest: a rerun with larger ones continues. 0: none.
  uint64_t maxVoxels = 0;  // voxels in the tiles built and kept
  uint64_t maxDisk = 0;    // bytes the work directory may hold
  // Checked at each stage, tile and merge level: once interrupted the build
  // stops with Error Cancelled and its work directory resumes. None: never.
  const Interrupter* interrupter = nullptr;
};

// The tiled build in steps, for a cluster's scheduler (docs/cluster.md):
// build() with planOnly scans and partitions into a shared work directory;
// buildShard builds every tile whose index = shard (mod shards), and may
// run on many machines at once (a shard twice at once is refused); then
// mergePlanned checks that every tile is there and intact, naming the
// missing ones, merges and writes: the same bytes as build().
struct ShardOptions {
  std::string workDir;
  int shard = 0, shards = 1;
  int threads = 0;
  uint64_t memoryBudget = 0;
  std::string progress = "none";
  const Interrupter* interrupter = nullptr;  // as BuildOptions::interrupter
};
struct MergePlanOptions {
  std::string workDir;
  std::string output;
  int threads = 0;
  uint64_t memoryBudget = 0;
  std::string progress = "none";
  bool keepWork = false;
  int symmetry = 0;                          // as BuildOptions::symmetry
  bool force = false;                        // replace an output that appears while the merge runs
  const Interrupter* interrupter = nullptr;  // as BuildOptions::interrupter
};

struct BuildReport {
  uint64_t triangles = 0;
  uint64_t skippedTriangles = 0;
  uint64_t voxels = 0;
  uint64_t svoNodes = 0;
  uint64_t dagNodes = 0;
  uint64_t fileBytes = 0;
  uint64_t candidatePairs = 0;
  uint64_t exactTests = 0;
  uint64_t tiles = 0;        // non-empty tiles
  uint64_t tilesReused = 0;  // of `tiles`, those found finished in the work directory
  uint64_t tilesBuilt = 0;   // built by this run (empty ones included)
  uint64_t tileJobsReused =
      0;  // found finished by this run, empty ones included, as tilesBuilt counts
  int tileDepth = 0;
  int tileThreads = 0;           // tiles built at once
  uint64_t binnedTriangles = 0;  // triangles written to bins (one per bin they meet)
  bool coloured = false;         // the output's colour levels were made (docs/colour.md)
  uint64_t peakResidentBytes = 0;
  uint64_t memoryBudget = 0;
  uint64_t mergeBufferBytes =
      0;  // each of the merge's read and map buffers per tile (its MemoryPlan share)
  std::vector<std::string> skippedInputs;  // "file: reason" for inputs left out
  std::vector<std::string> inputWarnings;  // TriangleStream::warnings() of each input
  int depth = 0;
  double seconds = 0.0;
};

BuildReport build(const BuildOptions& options);
// The output of `options` exists: when its work directory says this same
// build wrote it (the journal's "done" names the file's header checksum and
// size; the manifest, the same inputs and parameters), a run was killed
// after the file was renamed into place and before it cleaned up. Cleans up
// as that run would have and returns what the journal and the file say;
// nothing when the output is anything else (the caller refuses to replace it).
std::optional<BuildReport> finishWrittenBuild(const BuildOptions& options);
BuildReport buildInMemory(const BuildOptions& options);
BuildReport buildShard(const ShardOptions& options);
BuildReport mergePlanned(const MergePlanOptions& options);
// finishWrittenBuild for a merge: the output exists and the planned work
// directory's journal says this merge wrote it (a merge killed after the
// rename, before it cleaned up); cleans up and returns what the file says.
std::optional<BuildReport> finishWrittenMerge(const MergePlanOptions& options);

// The active voxels of an OpenVDB grid, as importVdb (formats/vdb.h, in
// svodag::vdb, which the pipeline does not link) read them from vdbPath, as
// a .svdag file with the same world transform; returns the voxel count.
// With the grid's colours, the file has colour levels (each channel within
// `colourMaxError`, 0..255; 0: lossless).
uint64_t writeImportedVolume(const ImportedVolume& volume, const std::string& vdbPath,
                             const std::string& output, int colourMaxError = 0);
// --colour-error: each channel's bound, in 8-bit codes (Error Usage outside 0..255).
void checkColourError(int error);

}  // namespace svodag
