// The svodag command line: parses, calls the library, maps errors to exit
// codes (docs/cli.md). Nothing here knows how a stage works.
#include <CLI/CLI.hpp>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "core/dag.h"
#include "core/error.h"
#include "formats/mesh/mesh.h"
#include "formats/stats.h"
#include "formats/svdag.h"
#include "formats/vdb.h"
#include "pipeline/build.h"
#include "render/render.h"

using namespace svodag;

namespace {

void refuseToReplace(const std::string& path, bool force) {
  if (!force && std::filesystem::exists(path))
    throw Error(ErrorKind::Usage, path + ": exists already; give --force to replace it");
}

int runInfo(const std::string& path) {
  const SvdagFile file = SvdagFile::open(path);
  const SvdagContents& c = file.contents();
  std::printf("file        %s\n", path.c_str());
  std::printf("bytes       %llu\n", static_cast<unsigned long long>(c.fileBytes));
  std::printf("format      .svdag version 1\n");
  std::printf("depth       %d (%llu^3 voxels)\n", c.dag.depth, static_cast<unsigned long long>(uint64_t{1} << c.dag.depth));
  std::printf("origin      %.17g %.17g %.17g\n", c.transform.origin[0], c.transform.origin[1], c.transform.origin[2]);
  std::printf("voxel size  %.17g\n", c.transform.voxelSize);
  std::printf("voxels      %llu\n", static_cast<unsigned long long>(c.voxelCount));
  const auto nodes = dagNodesPerLevel(c.dag);
  uint64_t total = 0;
  for (size_t l = 0; l < nodes.size(); ++l) {
    std::printf("level %2zu    %12llu nodes  checksum %016llx%s\n", l, static_cast<unsigned long long>(nodes[l]),
                static_cast<unsigned long long>(c.levelChecksums[l]), l + 1 == nodes.size() ? "  (4^3 leaf bricks)" : "");
    total += nodes[l];
  }
  std::printf("nodes       %llu\n", static_cast<unsigned long long>(total));
  std::printf("metadata    %s\n", c.metadataJson.c_str());
  return 0;
}

int runVerify(const std::string& path) {
  const SvdagFile file = SvdagFile::open(path);  // structure, checksums, references
  const std::string fault = findMinimalityFault(file.contents().dag);
  if (!fault.empty()) throw Error(ErrorKind::Format, path + ": not a minimal canonical DAG: " + fault);
  std::printf("%s: valid (%llu voxels, minimal DAG)\n", path.c_str(), static_cast<unsigned long long>(file.contents().voxelCount));
  return 0;
}

int runStats(const std::string& path, bool json, uint64_t memoryLimit) {
  const SvdagFile file = SvdagFile::open(path);
  const DagStats stats = computeStats(file.contents(), path, std::filesystem::temp_directory_path().string(), memoryLimit);
  file.throwIfChanged();
  std::cout << (json ? statsJson(stats) + "\n" : statsTable(stats));
  return 0;
}

int runExportVdb(const std::string& in, const std::string& out, VdbGridType type, uint64_t memoryLimit, bool force) {
  refuseToReplace(out, force);
  const SvdagFile file = SvdagFile::open(in);
  checkExpansionFits(in, "export", exportVdbBytes(file.contents().dag, type), memoryLimit);
  const VoxelSet voxels = decodeDag(file.contents().dag);
  file.throwIfChanged();
  exportVdb(voxels, file.contents().transform, out, "svodag", type);
  return 0;
}

int runImportVdb(const std::string& in, const std::string& out, const std::string& gridName, uint64_t memoryLimit, bool force) {
  refuseToReplace(out, force);
  const uint64_t voxels = importVdbToSvdag(in, out, gridName, memoryLimit);
  std::fprintf(stderr, "%s: %llu voxels from %s\n", out.c_str(), static_cast<unsigned long long>(voxels), in.c_str());
  return 0;
}

// `in` is a .svdag file (rendered with `defaults`, framed to fit) or a scene
// file (.json); the command line's view options are for the former only.
int runRender(const std::string& in, const std::string& out, Scene defaults, bool viewOptionsGiven, int threads,
              const std::string& layout, bool force) {
  Scene scene;
  if (std::filesystem::path(in).extension() == ".json") {
    if (viewOptionsGiven)
      throw Error(ErrorKind::Usage, in + ": a scene file sets the image size and the camera; leave out --width, --height, --azimuth, --elevation, --lod");
    scene = readScene(in);
  } else {
    scene = std::move(defaults);
    scene.dag = in;
  }
  if (threads > 0) scene.threads = threads;
  refuseToReplace(out, force);
  const SvdagFile file = SvdagFile::open(scene.dag);
  const auto tracer = makeDagTracer(file.contents().dag, layout == "tracing" ? DagLayout::Tracing : DagLayout::InPlace);
  RenderStats stats;
  const Image image = render(*tracer, file.contents().transform, scene, &stats);
  file.throwIfChanged();  // cut short or rewritten while it was traced: the picture is void
  writeImage(image, out);
  // Only the effects the scene lists are traced; the counts show it.
  std::fprintf(stderr, "%s: %dx%d, primary %llu rays (%llu hit, %llu beams, %llu empty), shadow %llu rays, ao %llu rays, %.1f Mrays/s, %.2f steps per ray, %.2f s\n",
               out.c_str(), scene.width, scene.height, static_cast<unsigned long long>(stats.primaryRays),
               static_cast<unsigned long long>(stats.hits), static_cast<unsigned long long>(stats.beams),
               static_cast<unsigned long long>(stats.emptyBeams), static_cast<unsigned long long>(stats.shadowRays),
               static_cast<unsigned long long>(stats.aoRays), double(stats.rays()) / stats.seconds / 1e6,
               double(stats.steps) / double(std::max<uint64_t>(1, stats.rays())), stats.seconds);
  return 0;
}

void printReport(const BuildOptions& build, const BuildReport& r) {
  for (const std::string& skipped : r.skippedInputs) std::fprintf(stderr, "svodag: left out: %s\n", skipped.c_str());
  if (r.skippedTriangles > 0)
    std::fprintf(stderr, "%s: skipped %llu bad triangles (--skip-bad)\n", build.output.c_str(), static_cast<unsigned long long>(r.skippedTriangles));
  std::fprintf(stderr,
               "%s: %llu triangles -> %llu voxels at depth %d (%s, %s; %llu of %llu candidate pairs decided exactly), "
               "%llu tiles of depth %d (%llu reused), %llu SVO nodes -> %llu DAG nodes, %llu bytes, %.2f s, peak RSS %llu MB of %llu MB budget\n",
               build.output.c_str(), static_cast<unsigned long long>(r.triangles), static_cast<unsigned long long>(r.voxels), r.depth,
               build.mode.c_str(), build.fill.c_str(), static_cast<unsigned long long>(r.exactTests),
               static_cast<unsigned long long>(r.candidatePairs), static_cast<unsigned long long>(r.tiles), r.tileDepth,
               static_cast<unsigned long long>(r.tilesReused), static_cast<unsigned long long>(r.svoNodes),
               static_cast<unsigned long long>(r.dagNodes), static_cast<unsigned long long>(r.fileBytes), r.seconds,
               static_cast<unsigned long long>(r.peakResidentBytes >> 20), static_cast<unsigned long long>(r.memoryBudget >> 20));
}

// Exit codes (docs/cli.md): 0 done; 6 done, but some inputs were left out.
constexpr int kSomeInputsLeftOut = 6;

int runBuild(const BuildOptions& build) {
  // An interrupted build has no output yet (it is written atomically), so
  // its rerun gets past this.
  refuseToReplace(build.output, build.force);
  const BuildReport r = svodag::build(build);
  printReport(build, r);
  return r.skippedInputs.empty() ? 0 : kSomeInputsLeftOut;
}

// --each: one build per input; a failed input is reported at the end and
// the others go on (unless --strict).
int runBuildEach(const BuildOptions& batch) {
  std::filesystem::create_directories(batch.output);
  std::vector<std::string> failures;
  int worst = 0;
  for (const std::string& input : batch.inputs) {
    BuildOptions one = batch;
    one.inputs = {input};
    one.output = (std::filesystem::path(batch.output) / std::filesystem::path(input).stem()).string() + ".svdag";
    if (!batch.workDir.empty()) one.workDir = (std::filesystem::path(batch.workDir) / std::filesystem::path(input).stem()).string();
    try {
      runBuild(one);
    } catch (const Error& e) {
      if (batch.strict) throw;
      failures.push_back(input + ": " + e.what());
      worst = std::max(worst, static_cast<int>(e.kind()));
    }
  }
  for (const std::string& f : failures) std::fprintf(stderr, "svodag: failed: %s\n", f.c_str());
  if (!failures.empty())
    std::fprintf(stderr, "svodag: %zu of %zu inputs failed\n", failures.size(), batch.inputs.size());
  return failures.empty() ? 0 : kSomeInputsLeftOut;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"svodag: triangle meshes to sparse voxel DAGs"};
  app.require_subcommand(1);
  app.set_version_flag("--version", SVODAG_VERSION);

  BuildOptions build;
  build.progress.clear();
  bool force = false;
  std::string memory;
  // What build and plan share: the inputs and every parameter of the grid.
  auto addGridOptions = [&](CLI::App* cmd) {
    cmd->add_option("inputs", build.inputs, "meshes (.ply, .obj, .stl, .off, .drc); several build their union")->required();
    auto* depthOpt = cmd->add_option("-d,--depth", build.depth, "grid of 2^N voxels per axis")->check(CLI::Range(3, 21));
    cmd->add_option("-s,--voxel-size", build.voxelSize, "voxel edge in world units (instead of --depth)")->excludes(depthOpt);
    cmd->add_option("-m,--mode", build.mode, "conservative (default), thin, sample or exact (docs/robustness.md)");
    cmd->add_option("--fill", build.fill, "surface (default) or solid: the voxels whose centre is inside the closed mesh");
    cmd->add_flag("--skip-bad", build.skipBad, "drop triangles with bad indices or NaN vertices and report how many");
    cmd->add_option("-t,--threads", build.threads, "worker threads (default: one per core); the output does not depend on it");
    cmd->add_flag("-f,--force", force, "replace the output if it exists, and start over in a work directory made for another build");
    cmd->add_option("--memory", memory, "bound on the build's resident memory, e.g. 512M, 4G (default: half of the machine's)");
    cmd->add_option("--tile-depth", build.tileDepth, "tiles of 2^K voxels per axis (default: from --memory); the output does not depend on it")->check(CLI::Range(3, 21));
    cmd->add_option("--progress", build.progress, "human, json or none (default: human on a terminal, else none)");
    cmd->add_flag("--strict", build.strict, "a bad input file fails the build (default: reported and left out)");
  };
  auto* buildCmd = app.add_subcommand("build", "voxelize meshes into one .svdag file");
  addGridOptions(buildCmd);
  buildCmd->add_option("-o,--output", build.output, "the .svdag file to write")->required();
  buildCmd->add_option("--work", build.workDir, "work directory: a rerun of an interrupted build continues there (default: OUTPUT.work, removed when done)");
  buildCmd->add_flag("--keep-work", build.keepWork, "keep the bins and tile DAGs in the work directory");
  bool each = false;
  buildCmd->add_flag("--each", each, "one DAG per input, into the directory given by -o (DIR/NAME.svdag)");

  // The same build in steps, for a cluster (docs/cluster.md).
  auto* planCmd = app.add_subcommand("plan", "scan and partition into a shared work directory, and print the number of tile jobs");
  addGridOptions(planCmd);
  planCmd->add_option("--work", build.workDir, "the work directory, on a file system every tile job can reach")->required();
  ShardOptions shard;
  std::string shardText;
  auto* tileCmd = app.add_subcommand("tile", "build the tiles of one shard of a planned work directory: those whose index is I (mod N)");
  tileCmd->add_option("--work", shard.workDir, "the planned work directory")->required();
  tileCmd->add_option("--shard", shardText, "I/N: this job's shard, 0 <= I < N")->required();
  tileCmd->add_option("-t,--threads", shard.threads, "worker threads (default: one per core)");
  tileCmd->add_option("--memory", memory, "bound on resident memory (default: half of the machine's)");
  tileCmd->add_option("--progress", shard.progress, "human, json or none (default: none)");
  MergePlanOptions mergePlan;
  auto* mergeCmd = app.add_subcommand("merge", "check that every tile of a planned work directory is there, merge them, write the file");
  mergeCmd->add_option("--work", mergePlan.workDir, "the planned work directory")->required();
  mergeCmd->add_option("-o,--output", mergePlan.output, "the .svdag file to write")->required();
  mergeCmd->add_option("-t,--threads", mergePlan.threads, "worker threads (default: one per core)");
  mergeCmd->add_option("--memory", memory, "bound on resident memory (default: half of the machine's)");
  mergeCmd->add_option("--progress", mergePlan.progress, "human, json or none (default: none)");
  mergeCmd->add_flag("-f,--force", force, "replace the output if it exists");
  mergeCmd->add_flag("--keep-work", mergePlan.keepWork, "keep the bins and tile DAGs in the work directory");

  std::string path;
  auto* infoCmd = app.add_subcommand("info", "header, depth and nodes per level of a .svdag file");
  infoCmd->add_option("file", path)->required();
  auto* verifyCmd = app.add_subcommand("verify", "validate a .svdag file completely, minimality included");
  verifyCmd->add_option("file", path)->required();
  bool json = false;
  auto* statsCmd = app.add_subcommand("stats", "sizes of the seed's encodings and OpenVDB on the file's voxels");
  statsCmd->add_option("file", path)->required();
  statsCmd->add_flag("--json", json, "one JSON object instead of tables");
  const char* expansionMemory = "the most memory the expansion of the DAG may take, e.g. 8G (default: half of the machine's, or of the cgroup limit)";
  statsCmd->add_option("--memory", memory, expansionMemory);

  std::string in, out, gridName;
  bool vdb = false;
  auto* exportCmd = app.add_subcommand("export", "write the voxels in another format");
  std::string gridType = "bool";
  exportCmd->add_flag("--vdb", vdb, "as an OpenVDB grid")->required();
  exportCmd->add_option("input", in, "the .svdag file")->required();
  exportCmd->add_option("output", out, "the .vdb file")->required();
  exportCmd->add_option("--grid-type", gridType, "bool (default: what most readers take, OpenVDB's Python module among them) or mask")
      ->check(CLI::IsMember({"bool", "mask"}));
  exportCmd->add_option("--memory", memory, expansionMemory);
  exportCmd->add_flag("-f,--force", force, "replace the output if it exists");
  auto* importCmd = app.add_subcommand("import", "make a .svdag file from another format");
  importCmd->add_flag("--vdb", vdb, "from an OpenVDB grid's active voxels")->required();
  importCmd->add_option("input", in, "the .vdb file")->required();
  importCmd->add_option("-o,--output", out, "the .svdag file")->required();
  importCmd->add_option("--grid", gridName, "the grid to take (default: the first)");
  importCmd->add_option("--memory", memory, "the most memory OpenVDB's reader and the voxels may take (default: half of the machine's, or of the cgroup limit)");
  importCmd->add_flag("-f,--force", force, "replace the output if it exists");
  Scene renderDefaults;
  int renderThreads = 0;
  std::string renderLayout = "in-place";
  auto* renderCmd = app.add_subcommand("render", "a picture of a .svdag file (framed to fit) or of a scene file (.json): camera, size, shading, shadows, ambient occlusion");
  renderCmd->add_option("input", in, "the .svdag file, or a scene .json (docs/rendering.md)")->required();
  renderCmd->add_option("-o,--output", out, "the image (.png for people; .exr with depth and normal channels; any OpenImageIO format)")->required();
  auto* widthOpt = renderCmd->add_option("--width", renderDefaults.width, "pixels (default 1024)");
  auto* heightOpt = renderCmd->add_option("--height", renderDefaults.height, "pixels (default 1024)");
  auto* azimuthOpt = renderCmd->add_option("--azimuth", renderDefaults.camera.azimuthDegrees, "camera azimuth in degrees around +y (default 35)");
  auto* elevationOpt = renderCmd->add_option("--elevation", renderDefaults.camera.elevationDegrees, "camera elevation in degrees (default 20)");
  auto* lodOpt = renderCmd->add_option("--lod", renderDefaults.lodPixels,
                                       "stop primary rays at cubes no wider than this many pixels (default 0: every ray to its voxel)");
  renderCmd->add_option("-t,--threads", renderThreads, "threads (default: one per core)");
  renderCmd->add_option("--layout", renderLayout,
                        "in-place: trace the file where it lies (default); tracing: copy the DAG into the traversal's layout first "
                        "(faster rays, about 1.6 times the DAG's bytes in memory)")
      ->check(CLI::IsMember({"in-place", "tracing"}));
  renderCmd->add_flag("-f,--force", force, "replace the output if it exists");
  auto* convertCmd = app.add_subcommand("convert", "rewrite a mesh as binary little-endian PLY");
  convertCmd->add_option("input", in, "the mesh")->required();
  convertCmd->add_option("-o,--output", out, "the .ply file")->required();
  convertCmd->add_flag("-f,--force", force, "replace the output if it exists");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : static_cast<int>(ErrorKind::Usage);
  }

  try {
    if (*buildCmd) {
      if (!memory.empty()) build.memoryBudget = parseByteSize(memory, "--memory");
      if (build.progress.empty()) build.progress = ::isatty(2) ? "human" : "none";
      build.force = force;
      return each ? runBuildEach(build) : runBuild(build);
    }
    if (*planCmd) {
      if (!memory.empty()) build.memoryBudget = parseByteSize(memory, "--memory");
      if (build.progress.empty()) build.progress = ::isatty(2) ? "human" : "none";
      build.force = force;
      build.planOnly = true;
      build.workDir = std::filesystem::absolute(build.workDir).string();
      for (std::string& input : build.inputs) input = std::filesystem::absolute(input).string();  // tile jobs may run elsewhere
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
      if (!memory.empty()) shard.memoryBudget = parseByteSize(memory, "--memory");
      const BuildReport r = buildShard(shard);
      std::fprintf(stderr, "%s: shard %d/%d: %llu tiles built (%llu of the plan's tiles were there already), %llu voxels in this shard's tiles, %.2f s\n", shard.workDir.c_str(),
                   shard.shard, shard.shards, static_cast<unsigned long long>(r.tilesBuilt),
                   static_cast<unsigned long long>(r.tilesReused), static_cast<unsigned long long>(r.voxels), r.seconds);
      return 0;
    }
    if (*mergeCmd) {
      refuseToReplace(mergePlan.output, force);
      if (!memory.empty()) mergePlan.memoryBudget = parseByteSize(memory, "--memory");
      const BuildReport r = mergePlanned(mergePlan);
      std::fprintf(stderr, "%s: %llu tiles -> %llu voxels, %llu DAG nodes, %llu bytes, %.2f s\n", mergePlan.output.c_str(),
                   static_cast<unsigned long long>(r.tiles), static_cast<unsigned long long>(r.voxels),
                   static_cast<unsigned long long>(r.dagNodes), static_cast<unsigned long long>(r.fileBytes), r.seconds);
      return 0;
    }
    if (*infoCmd) return runInfo(path);
    if (*verifyCmd) return runVerify(path);
    const uint64_t expansionLimit = memory.empty() ? defaultMemoryBudget() : parseByteSize(memory, "--memory");
    if (*statsCmd) return runStats(path, json, expansionLimit);
    if (*exportCmd) return runExportVdb(in, out, parseVdbGridType(gridType), expansionLimit, force);
    if (*renderCmd)
      return runRender(in, out, renderDefaults, widthOpt->count() + heightOpt->count() + azimuthOpt->count() + elevationOpt->count() + lodOpt->count() > 0,
                       renderThreads, renderLayout, force);
    if (*importCmd) return runImportVdb(in, out, gridName, expansionLimit, force);
    if (*convertCmd) {
      refuseToReplace(out, force);
      writeBinaryPly(readMesh(in), out);
      return 0;
    }
  } catch (const Error& e) {
    std::fprintf(stderr, "svodag: error: %s\n", e.what());
    return static_cast<int>(e.kind());
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "svodag: error: out of memory\n");
    return static_cast<int>(ErrorKind::Io);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "svodag: internal error: %s\n", e.what());
    return static_cast<int>(ErrorKind::Internal);
  }
  return 0;
}
