// The svodag command line: parses, calls the library, maps errors to exit
// codes (docs/cli.md). Nothing here knows how a stage works. The commands
// that need OpenVDB or OpenImageIO run in svodag-vdb and svodag-render
// (apps/commands.h), so that this binary does not load them.
#include <CLI/CLI.hpp>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "core/dag.h"
#include "core/error.h"
#include "formats/compact.h"
#include "formats/compact_walk.h"
#include "core/interrupter.h"
#include "formats/file_io.h"
#include "formats/mesh/mesh.h"
#include "formats/colour_attribute.h"
#include "formats/svdag.h"
#include "pipeline/build.h"

using namespace svodag;

namespace {

// The plain DAG's nodes per level (dagNodesPerLevel), with each level
// section's checksum where `checksums` has them (a plain file's levels are
// those sections).
void printPlainLevels(const std::vector<uint64_t>& nodes, const std::vector<uint64_t>& checksums,
                      const char* prefix) {
  uint64_t total = 0;
  for (size_t l = 0; l < nodes.size(); ++l) {
    std::printf("%slevel %2zu    %12llu nodes", prefix, l,
                static_cast<unsigned long long>(nodes[l]));
    if (!checksums.empty())
      std::printf("  checksum %016llx", static_cast<unsigned long long>(checksums[l]));
    std::printf("%s\n", l + 1 == nodes.size() ? "  (4^3 leaf bricks)" : "");
    total += nodes[l];
  }
  std::printf("%snodes       %llu\n", prefix, static_cast<unsigned long long>(total));
}

// A compact file's levels as they lie (countCompactLevels): no plain DAG.
void printCompactLevels(const SvdagContents& c, const std::vector<CompactLevelCounts>& levels) {
  uint64_t nodes = 0, bytes = 0, references = 0;
  for (size_t l = 0; l < levels.size(); ++l) {
    const CompactLevelCounts& level = levels[l];
    std::printf("level %2zu    %12llu nodes %12llu bytes  checksum %016llx", l,
                static_cast<unsigned long long>(level.nodes),
                static_cast<unsigned long long>(level.bytes),
                static_cast<unsigned long long>(c.levelChecksums[l]));
    if (level.leaves) {
      std::printf("  (4^3 leaf bricks)\n");
    } else {
      std::printf("  layout %d, %llu references:", level.layout,
                  static_cast<unsigned long long>(level.referenceCount()));
      const char* separator = " ";
      for (int code = 1; code < 4; ++code) {
        const uint64_t n = level.references[size_t(code)];
        if (n == 0) continue;
        if (code == 3 && level.layout == compact::kLayoutFollows)
          std::printf("%s%llu follow a sibling", separator, static_cast<unsigned long long>(n));
        else
          std::printf("%s%llu of %d bits", separator, static_cast<unsigned long long>(n),
                      level.widths[size_t(code)]);
        separator = ", ";
      }
      std::printf("\n");
    }
    nodes += level.nodes, bytes += level.bytes, references += level.referenceCount();
  }
  std::printf("nodes       %llu\n", static_cast<unsigned long long>(nodes));
  std::printf("references  %llu\n", static_cast<unsigned long long>(references));
  std::printf("level bytes %llu\n", static_cast<unsigned long long>(bytes));
}

// `expand`: a compact file's plain DAG too (built in memory, as verify builds it).
int runInfo(const std::string& path, bool expand) {
  const SvdagFile file = SvdagFile::open(path, expand);
  const SvdagContents& c = file.contents();
  // Counted from the mapped file after its validation: one rewritten since
  // gives wrong counts, so it is an I/O error before anything is printed,
  // a rewrite that kept the file's size and time included.
  const std::vector<CompactLevelCounts> compactLevels =
      c.symmetryGroup ? countCompactLevels(c.compactLevels) : std::vector<CompactLevelCounts>{};
  const std::vector<uint64_t> plainNodes =
      !c.symmetryGroup || expand ? dagNodesPerLevel(c.dag) : std::vector<uint64_t>{};
  file.throwIfContentChanged();
  std::printf("file        %s\n", path.c_str());
  std::printf("bytes       %llu\n", static_cast<unsigned long long>(c.fileBytes));
  if (c.symmetryGroup)
    std::printf("format      .svdag version 2, compact levels reduced under %d cube transforms\n",
                c.symmetryGroup);
  else if (c.colour)
    std::printf("format      .svdag version 2, plain levels with colour\n");
  else
    std::printf("format      .svdag version 1\n");
  std::printf("depth       %d (%llu^3 voxels)\n", c.dag.depth,
              static_cast<unsigned long long>(uint64_t{1} << c.dag.depth));
  std::printf("origin      %.17g %.17g %.17g\n", c.transform.origin[0], c.transform.origin[1],
              c.transform.origin[2]);
  std::printf("voxel size  %.17g\n", c.transform.voxelSize);
  std::printf("voxels      %llu\n", static_cast<unsigned long long>(c.voxelCount));
  if (c.colour)
    std::printf("colour      %s, %llu bytes (%.2f bits/voxel)\n",
                c.colour->maxError()
                    ? ("each channel within " + std::to_string(c.colour->maxError())).c_str()
                    : "lossless",
                static_cast<unsigned long long>(c.colour->bytes()),
                8.0 * double(c.colour->bytes()) / double(c.voxelCount));
  if (c.symmetryGroup) {
    printCompactLevels(c, compactLevels);
    if (expand) printPlainLevels(plainNodes, {}, "plain ");
  } else {
    printPlainLevels(plainNodes, c.levelChecksums, "");
  }
  std::printf("metadata    %s\n", c.metadataJson.c_str());
  return 0;
}

int runVerify(const std::string& path) {
  // structure, checksums, references; from a copy: the minimality check walks
  // the plain DAG without bounds on its references (SvdagFile::read)
  const SvdagFile file = SvdagFile::read(path);
  const std::string fault = findMinimalityFault(file.contents().dag);
  if (!fault.empty())
    throw Error(ErrorKind::Format, path + ": not a minimal canonical DAG: " + fault);
  // A compact file's reader has checked its minimality under its group.
  const std::string under =
      file.contents().symmetryGroup
          ? ", minimal under " + std::to_string(file.contents().symmetryGroup) + " cube transforms"
          : "";
  // The reader has checked every colour byte, the counts against the DAG.
  std::string colour;
  if (const auto& c = file.contents().colour)
    colour = ", colour " +
             (c->maxError() ? "within " + std::to_string(c->maxError()) : std::string("lossless")) +
             " in " + std::to_string(c->bytes()) + " bytes";
  std::printf("%s: valid (%llu voxels, minimal DAG%s%s)\n", path.c_str(),
              static_cast<unsigned long long>(file.contents().voxelCount), under.c_str(),
              colour.c_str());
  return 0;
}

// The file's DAG again, plain or compact, with the same transform and metadata.
// A colour file keeps its colour data sections byte for byte: they do not
// depend on the levels' encoding (docs/format.md, section 16).
void writeEncoded(const std::string& in, const std::string& out, const std::string& encoding,
                  int symmetry) {
  // A copy: the writers walk the plain DAG without bounds on its references,
  // and what they write is the validated file's, whatever happens to it.
  const SvdagFile file = SvdagFile::read(in);
  const SvdagContents& c = file.contents();
  WriteOptions options;
  if (c.colour) {
    options.colourMaxError = c.colour->maxError();
    for (int k = 0; k <= c.dag.depth; ++k)
      options.colourLevels.push_back({.bytes = {},
                                      .file = {},
                                      .cells = c.colour->cellCount(k),
                                      .coded = c.colour->levelSection(k)});
  }
  if (encoding == "plain")
    writeSvdag(out, c.dag, c.transform, c.metadataJson, options);
  else
    writeCompactSvdag(out, c.dag, symmetry == 8 ? SymmetryGroup::Reflections : SymmetryGroup::Full,
                      c.transform, c.metadataJson, options);
}

void printReport(const BuildOptions& build, const BuildReport& r) {
  for (const std::string& warning : r.inputWarnings)
    std::fprintf(stderr, "svodag: warning: %s\n", warning.c_str());
  for (const std::string& skipped : r.skippedInputs)
    std::fprintf(stderr, "svodag: left out: %s\n", skipped.c_str());
  if (r.skippedTriangles > 0)
    std::fprintf(stderr, "%s: skipped %llu bad triangles (--skip-bad)\n", build.output.c_str(),
                 static_cast<unsigned long long>(r.skippedTriangles));
  std::fprintf(
      stderr,
      "%s: %llu triangles -> %llu voxels at depth %d (%s, %s; %llu of %llu candidate pairs decided "
      "exactly), "
      "%llu tiles of depth %d (%llu reused), %llu SVO nodes -> %llu DAG nodes, %llu bytes, %.2f s, "
      "peak RSS %llu MB of %llu MB budget\n",
      build.output.c_str(), static_cast<unsigned long long>(r.triangles),
      static_cast<unsigned long long>(r.voxels), r.depth, build.mode.c_str(), build.fill.c_str(),
      static_cast<unsigned long long>(r.exactTests),
      static_cast<unsigned long long>(r.candidatePairs), static_cast<unsigned long long>(r.tiles),
      r.tileDepth, static_cast<unsigned long long>(r.tilesReused),
      static_cast<unsigned long long>(r.svoNodes), static_cast<unsigned long long>(r.dagNodes),
      static_cast<unsigned long long>(r.fileBytes), r.seconds,
      static_cast<unsigned long long>(r.peakResidentBytes >> 20),
      static_cast<unsigned long long>(r.memoryBudget >> 20));
}

// Exit codes (docs/cli.md): 0 done; 6 done, but some inputs were left out.
constexpr int kSomeInputsLeftOut = 6;

struct EncodingChoice {
  std::string name = "plain";  // plain or compact
  int symmetry = 48;           // 8 or 48, for compact
};

// BuildOptions::symmetry: 0 for plain levels, else the group's size.
int symmetryOf(const EncodingChoice& encoding) {
  return encoding.name == "plain" ? 0 : encoding.symmetry;
}

int runBuild(const BuildOptions& build) {
  // An interrupted build has no output yet (it is written atomically), so
  // its rerun gets past this; one killed after the rename, before it
  // cleaned up, finds its output finished.
  refuseDirectory(build.output);
  if (!build.force && pathExists(build.output)) {
    if (const std::optional<BuildReport> r = finishWrittenBuild(build)) {
      for (const std::string& skipped : r->skippedInputs)
        std::fprintf(stderr, "svodag: left out: %s\n", skipped.c_str());
      std::fprintf(stderr,
                   "%s: written already by this build (%llu voxels at depth %d, %llu bytes); its "
                   "work directory is cleaned up\n",
                   build.output.c_str(), static_cast<unsigned long long>(r->voxels), r->depth,
                   static_cast<unsigned long long>(r->fileBytes));
      return r->skippedInputs.empty() ? 0 : kSomeInputsLeftOut;
    }
    refuseToReplace(build.output, false);
  }
  const BuildReport r = svodag::build(build);
  printReport(build, r);
  return r.skippedInputs.empty() ? 0 : kSomeInputsLeftOut;
}

// --each: one build per input; a failed input is reported at the end and
// the others go on (unless --strict).
int runBuildEach(const BuildOptions& batch) {
  createFolder(batch.output, "cannot create the output folder");
  std::vector<std::string> failures;
  int worst = 0;
  for (const std::string& input : batch.inputs) {
    BuildOptions one = batch;
    one.inputs = {input};
    one.output =
        (std::filesystem::path(batch.output) / std::filesystem::path(input).stem()).string() +
        ".svdag";
    if (!batch.workDir.empty())
      one.workDir =
          (std::filesystem::path(batch.workDir) / std::filesystem::path(input).stem()).string();
    try {
      runBuild(one);
    } catch (const Error& e) {
      if (batch.strict || e.kind() == ErrorKind::Cancelled)
        throw;  // a cancel stops the batch, not one input
      failures.push_back(input + ": " + e.what());
      worst = std::max(worst, static_cast<int>(e.kind()));
    }
  }
  for (const std::string& f : failures) std::fprintf(stderr, "svodag: failed: %s\n", f.c_str());
  if (!failures.empty())
    std::fprintf(stderr, "svodag: %zu of %zu inputs failed\n", failures.size(),
                 batch.inputs.size());
  return failures.empty() ? 0 : kSomeInputsLeftOut;
}

}  // namespace

static int runSvodag(int argc, char** argv) {
  ignoreFileSizeSignal();
  CLI::App app{"svodag: triangle meshes to sparse voxel DAGs"};
  app.require_subcommand(1);
  app.set_version_flag("--version", SVODAG_VERSION);

  BuildOptions build;
  build.progress.clear();
  bool force = false;
  std::string memory;
  // What build and plan share: the inputs and every parameter of the grid.
  auto addGridOptions = [&](CLI::App* cmd) {
    cmd->add_option("inputs", build.inputs,
                    "meshes (.ply, .obj, .stl, .off, .drc); several build their union")
        ->required();
    auto* depthOpt = cmd->add_option("-d,--depth", build.depth, "grid of 2^N voxels per axis")
                         ->check(CLI::Range(3, 21));
    cmd->add_option("-s,--voxel-size", build.voxelSize,
                    "voxel edge in world units (instead of --depth)")
        ->excludes(depthOpt);
    cmd->add_option("-m,--mode", build.mode,
                    "conservative (default), thin, sample or exact (docs/robustness.md)");
    cmd->add_option(
        "--fill", build.fill,
        "surface (default) or solid: the voxels whose centre is inside the closed mesh");
    cmd->add_flag("--skip-bad", build.skipBad,
                  "drop triangles with bad indices or NaN vertices and report how many");
    cmd->add_option("-t,--threads", build.threads,
                    "worker threads (default: one per core); the output does not depend on it");
    cmd->add_flag("-f,--force", force,
                  "replace the output if it exists, and start over in a work directory made for "
                  "another build");
    cmd->add_option(
        "--memory", memory,
        "bound on the build's resident memory, e.g. 512M, 4G (default: half of the machine's)");
    cmd->add_option("--tile-depth", build.tileDepth,
                    "tiles of 2^K voxels per axis (default: from --memory); the output does not "
                    "depend on it")
        ->check(CLI::Range(3, 21));
    cmd->add_option("--progress", build.progress,
                    "human, json or none (default: human on a terminal, else none)");
    cmd->add_flag("--strict", build.strict,
                  "a bad input file fails the build (default: reported and left out)");
    cmd->add_flag("!--no-colour", build.colour,
                  "leave the mesh's colour out (default: a mesh with colour is built with it)");
    cmd->add_option("--colour-error", build.colourMaxError,
                    "bound on each colour channel's error in the file, 0..255 sRGB codes "
                    "(default: 0, lossless)")
        ->check(CLI::Range(0, 255));
    cmd->add_option("--side-files-under", build.sideFilesUnder,
                    "every file a mesh names (MTL libraries, textures, glTF buffers and images) "
                    "must lie under DIR: no absolute name, no .., no symlink out, regular files "
                    "only (default: anywhere)")
        ->check(CLI::ExistingDirectory);
  };
  auto* buildCmd = app.add_subcommand("build", "voxelize meshes into one .svdag file");
  addGridOptions(buildCmd);
  buildCmd->add_option("-o,--output", build.output, "the .svdag file to write")->required();
  buildCmd->add_option("--work", build.workDir,
                       "work directory: a rerun of an interrupted build continues there (default: "
                       "OUTPUT.work, removed when done)");
  buildCmd->add_flag("--keep-work", build.keepWork,
                     "keep the bins and tile DAGs in the work directory");
  std::string maxDisk;
  buildCmd->add_option(
      "--max-voxels", build.maxVoxels,
      "stop the build (exit 7) once its tiles hold more voxels than this (default: no limit)");
  buildCmd->add_option("--max-disk", maxDisk,
                       "stop the build (exit 7) before its work directory holds more than this, "
                       "e.g. 20G (default: no limit)");
  EncodingChoice encoding;
  auto addEncodingOptions = [&](CLI::App* cmd) {
    cmd->add_option("--encoding", encoding.name,
                    "plain (default: version 1) or compact (version 2, docs/compact.md)")
        ->check(CLI::IsMember({"plain", "compact"}));
    cmd->add_option("--symmetry", encoding.symmetry,
                    "compact: reduce under 8 reflections or all 48 cube transforms (default)")
        ->check(CLI::IsMember({8, 48}));
  };
  addEncodingOptions(buildCmd);
  bool each = false;
  buildCmd->add_flag("--each", each,
                     "one DAG per input, into the directory given by -o (DIR/NAME.svdag)");

  // The same build in steps, for a cluster (docs/cluster.md).
  auto* planCmd = app.add_subcommand(
      "plan", "scan and partition into a shared work directory, and print the number of tile jobs");
  addGridOptions(planCmd);
  planCmd
      ->add_option("--work", build.workDir,
                   "the work directory, on a file system every tile job can reach")
      ->required();
  ShardOptions shard;
  std::string shardText;
  auto* tileCmd = app.add_subcommand(
      "tile",
      "build the tiles of one shard of a planned work directory: those whose index is I (mod N)");
  tileCmd->add_option("--work", shard.workDir, "the planned work directory")->required();
  tileCmd->add_option("--shard", shardText, "I/N: this job's shard, 0 <= I < N")->required();
  tileCmd->add_option("-t,--threads", shard.threads, "worker threads (default: one per core)");
  tileCmd->add_option("--memory", memory,
                      "bound on resident memory (default: half of the machine's)");
  tileCmd->add_option("--progress", shard.progress, "human, json or none (default: none)");
  MergePlanOptions mergePlan;
  auto* mergeCmd = app.add_subcommand(
      "merge",
      "check that every tile of a planned work directory is there, merge them, write the file");
  mergeCmd->add_option("--work", mergePlan.workDir, "the planned work directory")->required();
  mergeCmd->add_option("-o,--output", mergePlan.output, "the .svdag file to write")->required();
  mergeCmd->add_option("-t,--threads", mergePlan.threads, "worker threads (default: one per core)");
  mergeCmd->add_option("--memory", memory,
                       "bound on resident memory (default: half of the machine's)");
  mergeCmd->add_option("--progress", mergePlan.progress, "human, json or none (default: none)");
  mergeCmd->add_flag("-f,--force", force, "replace the output if it exists");
  mergeCmd->add_flag("--keep-work", mergePlan.keepWork,
                     "keep the bins and tile DAGs in the work directory");

  std::string path;
  auto* infoCmd = app.add_subcommand("info", "header, depth and nodes per level of a .svdag file");
  infoCmd->add_option("file", path)->required();
  bool expand = false;
  infoCmd->add_flag("--expand", expand,
                    "a compact file: also the nodes per level of its plain DAG, which it expands "
                    "to in memory (as verify and convert do)");
  auto* verifyCmd =
      app.add_subcommand("verify", "validate a .svdag file completely, minimality included");
  verifyCmd->add_option("file", path)->required();
  VdbCommands vdbCommands;
  addVdbCommands(app, vdbCommands);
  RenderCommand renderCommand;
  addRenderCommand(app, renderCommand);
  std::string in, out;
  auto* convertCmd = app.add_subcommand(
      "convert", "rewrite a mesh as binary little-endian PLY, or a .svdag in another encoding");
  convertCmd->add_option("input", in, "the mesh, or a .svdag file")->required();
  convertCmd->add_option("-o,--output", out, "the .ply file, or the .svdag file")->required();
  convertCmd->add_flag("-f,--force", force, "replace the output if it exists");
  addEncodingOptions(convertCmd);
  addEncodingOptions(mergeCmd);

  if (const std::optional<int> stop = parseCommandLine(app, argc, argv)) return *stop;

  try {
    if (*buildCmd || *planCmd || *tileCmd || *mergeCmd) {
      // Ctrl-C and SIGTERM (svodag-serve's DELETE) stop a build at its next
      // check, with exit 8 and a work directory that resumes.
      installInterruptHandlers();
      build.interrupter = shard.interrupter = mergePlan.interrupter = &processInterrupter();
    }
    if (*buildCmd) {
      if (!memory.empty()) build.memoryBudget = parseMemoryBudget(memory, "--memory");
      if (build.progress.empty()) build.progress = ::isatty(2) ? "human" : "none";
      build.force = force;
      if (!maxDisk.empty()) build.maxDisk = parseByteSize(maxDisk, "--max-disk");
      build.symmetry = symmetryOf(encoding);
      return each ? runBuildEach(build) : runBuild(build);
    }
    if (*planCmd) {
      if (!memory.empty()) build.memoryBudget = parseMemoryBudget(memory, "--memory");
      if (build.progress.empty()) build.progress = ::isatty(2) ? "human" : "none";
      build.force = force;
      build.planOnly = true;
      build.workDir = std::filesystem::absolute(build.workDir).string();
      for (std::string& input : build.inputs)
        input = std::filesystem::absolute(input).string();  // tile jobs may run elsewhere
      const BuildReport r = svodag::build(build);
      std::printf("%llu tile jobs\n", static_cast<unsigned long long>(r.tiles));
      return r.skippedInputs.empty() ? 0 : kSomeInputsLeftOut;
    }
    if (*tileCmd) {
      const size_t slash = shardText.find('/');
      try {
        if (slash == std::string::npos) throw std::invalid_argument("no /");
        size_t used = 0;
        shard.shard = std::stoi(shardText.substr(0, slash), &used);
        if (used != slash) throw std::invalid_argument("I");
        shard.shards = std::stoi(shardText.substr(slash + 1), &used);
        if (used != shardText.size() - slash - 1) throw std::invalid_argument("N");
      } catch (const std::exception&) {
        throw Error(ErrorKind::Usage, "--shard " + shardText + ": want I/N, e.g. 3/16");
      }
      if (!memory.empty()) shard.memoryBudget = parseMemoryBudget(memory, "--memory");
      const BuildReport r = buildShard(shard);
      std::fprintf(stderr,
                   "%s: shard %d/%d: %llu tiles built (%llu of the plan's tiles were there "
                   "already), %llu voxels in this shard's tiles, %.2f s\n",
                   shard.workDir.c_str(), shard.shard, shard.shards,
                   static_cast<unsigned long long>(r.tilesBuilt),
                   static_cast<unsigned long long>(r.tileJobsReused),
                   static_cast<unsigned long long>(r.voxels), r.seconds);
      return 0;
    }
    if (*mergeCmd) {
      mergePlan.force = force;
      mergePlan.symmetry = symmetryOf(encoding);
      refuseDirectory(mergePlan.output);
      if (!force && std::filesystem::exists(mergePlan.output)) {
        if (const std::optional<BuildReport> r = finishWrittenMerge(mergePlan)) {
          std::fprintf(stderr,
                       "%s: written already by this merge (%llu voxels at depth %d, %llu bytes); "
                       "its work directory is cleaned up\n",
                       mergePlan.output.c_str(), static_cast<unsigned long long>(r->voxels),
                       r->depth, static_cast<unsigned long long>(r->fileBytes));
          return 0;
        }
      }
      refuseToReplace(mergePlan.output, force);
      if (!memory.empty()) mergePlan.memoryBudget = parseMemoryBudget(memory, "--memory");
      const BuildReport r = mergePlanned(mergePlan);
      std::fprintf(stderr, "%s: %llu tiles -> %llu voxels, %llu DAG nodes, %llu bytes, %.2f s\n",
                   mergePlan.output.c_str(), static_cast<unsigned long long>(r.tiles),
                   static_cast<unsigned long long>(r.voxels),
                   static_cast<unsigned long long>(r.dagNodes),
                   static_cast<unsigned long long>(r.fileBytes), r.seconds);
      return 0;
    }
    if (*infoCmd) return runInfo(path, expand);
    if (*verifyCmd) return runVerify(path);
    if (vdbCommands.chosen()) runSiblingInstead("svodag-vdb", argv);
    if (renderCommand.chosen()) runSiblingInstead("svodag-render", argv);
    if (*convertCmd && std::filesystem::path(in).extension() == ".svdag") {
      refuseToReplace(out, force);
      if (convertCmd->count("--encoding") == 0)
        throw Error(ErrorKind::Usage,
                    in + ": convert of a .svdag needs --encoding plain or compact");
      writeEncoded(in, out, encoding.name, encoding.symmetry);
      return 0;
    }
    if (*convertCmd) {
      if (convertCmd->count("--encoding") || convertCmd->count("--symmetry"))
        throw Error(ErrorKind::Usage, in + ": --encoding and --symmetry are for a .svdag input");
      refuseToReplace(out, force);
      const InputFile input(
          in);  // refused before its extension is looked at if it is not a regular file
      std::vector<std::string> warnings;
      writeBinaryPly(readMesh(in, &warnings), out);
      for (const std::string& warning : warnings)
        std::fprintf(stderr, "svodag: warning: %s\n", warning.c_str());
      return 0;
    }
  } catch (...) {
    return reportFailure();
  }
  return 0;
}

// What the command printed is part of its work (finishStandardOutput).
int main(int argc, char** argv) { return finishStandardOutput(runSvodag(argc, argv)); }
