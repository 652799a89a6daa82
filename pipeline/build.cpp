#include "pipeline/build.h"
#include "pipeline/json_text.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <memory>
#include <optional>
#include <mutex>
#include <span>
#include <thread>
#include <nlohmann/json.hpp>

#include "core/crash_point.h"
#include "core/error.h"
#include "core/svo.h"
#include "formats/file_io.h"
#include "formats/mesh/mesh.h"
#include "formats/mesh/triangle_stream.h"
#include "formats/svdag.h"
#include "formats/vdb.h"
#include "pipeline/merge.h"
#include "core/parallel.h"
#include "pipeline/partition.h"
#include "pipeline/progress.h"
#include "core/reduce.h"
#include "pipeline/tile.h"
#include "pipeline/voxelize.h"
#include "pipeline/workdir.h"

namespace svodag {

namespace fs = std::filesystem;

namespace {

constexpr size_t kBatchTriangles = 65536;

struct SceneScan {
  Bounds bounds;
  uint64_t triangles = 0;
  uint64_t skipped = 0;
  std::vector<std::string> warnings;  // the readers', per input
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
SceneScan scanScene(const std::vector<InputFile>& inputs, const ReadOptions& read, Progress* progress = nullptr,
                    std::vector<std::pair<size_t, std::string>>* badInputs = nullptr) {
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
        file.triangles += batch.size();
        if (progress) progress->addTriangles(batch.size());
        crashPoint("scan-batch");
      }
      file.skipped = stream->skippedTriangles();
      file.warnings = stream->warnings();
    } catch (const Error& e) {
      if (!badInputs || e.kind() != ErrorKind::Input) throw;
      badInputs->push_back({index, e.what()});
      continue;
    }
    if (progress) progress->advance();
    if (fileAny) include(scan.bounds, any, file.bounds.min), include(scan.bounds, any, file.bounds.max);
    scan.triangles += file.triangles;
    scan.skipped += file.skipped;
    scan.warnings.insert(scan.warnings.end(), file.warnings.begin(), file.warnings.end());
  }
  if (badInputs && badInputs->size() == inputs.size()) {
    // Nothing is left to build: the inputs' own errors are the message.
    std::string all;
    for (const auto& bad : *badInputs) all += (all.empty() ? "" : "\n") + bad.second;
    throw Error(ErrorKind::Input, all);
  }
  if (scan.triangles == 0)
    throw Error(ErrorKind::Input, (inputs.size() == 1 ? inputs[0].path() : "the input meshes") + ": no triangles");
  return scan;
}

// The grid for the scene's bounds: --depth fits it to the largest extent,
// --voxel-size takes the smallest depth that holds the bounds (and sets `depth`).
WorldTransform sceneGrid(const Bounds& bounds, const BuildOptions& options, const std::string& sceneName, int& depth) {
  if (options.voxelSize > 0) {
    depth = depthForVoxelSize(bounds, options.voxelSize, sceneName);
    return {bounds.min, options.voxelSize};
  }
  return fitGrid(bounds, depth, sceneName);
}

// Pass 2: every batch split between the threads' voxelizers.
VoxelSet voxelizeScene(const std::vector<InputFile>& inputs, const ReadOptions& read, const WorldTransform& transform,
                       int depth, VoxelMode mode, Fill fill, int threads, VoxelizeStats& stats) {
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

// An input as the output's metadata names it: by file name and size.
struct SourceFile {
  std::string path;
  uint64_t bytes = 0;
};

std::vector<SourceFile> sourcesOf(const std::vector<InputFile>& inputs) {
  std::vector<SourceFile> sources;
  for (const InputFile& f : inputs) sources.push_back({f.path(), f.bytes()});
  return sources;
}

// The inputs of a planned build, which the merge does not open: by path.
std::vector<SourceFile> sourcesAt(const std::vector<std::string>& paths) {
  std::vector<SourceFile> sources;
  for (const std::string& path : paths) {
    std::error_code error;
    const auto bytes = std::filesystem::file_size(path, error);
    if (error) throw Error(ErrorKind::Io, path + ": cannot read its size: " + error.message());
    sources.push_back({path, bytes});
  }
  return sources;
}

nlohmann::json describeSources(const std::vector<SourceFile>& inputs) {
  nlohmann::json sources = nlohmann::json::array();
  for (const SourceFile& f : inputs) sources.push_back({{"file", std::filesystem::path(f.path).filename().string()}, {"bytes", f.bytes}});
  return sources;
}

// voxels -> octree -> minimal DAG -> file: the tail every build shares.
uint64_t writeVoxels(const std::string& output, const VoxelSet& voxels, const WorldTransform& transform,
                     const std::string& metadataJson, BuildReport* report) {
  const Svo svo = buildSvo(voxels);
  const Dag dag = reduceToDag(svo);
  if (report) {
    for (const auto& level : svo.interior) report->svoNodes += level.size();
    report->svoNodes += svo.leaves.size();
    for (uint64_t n : dagNodesPerLevel(dag.view())) report->dagNodes += n;
  }
  writeSvdag(output, dag.view(), transform, metadataJson);
  return std::filesystem::file_size(output);
}

// No times, hosts or absolute paths: the same inputs (by file name and size)
// and parameters give the same bytes.
std::string buildMetadata(const BuildOptions& options, const std::vector<SourceFile>& sources, int depth, const WorldTransform& transform,
                          uint64_t triangles, uint64_t skipped, uint64_t voxels) {
  const nlohmann::json meta = {
      {"tool", "svodag"},
      {"tool_version", SVODAG_VERSION},
      {"sources", describeSources(sources)},
      {"parameters", {{"depth", depth}, {"mode", options.mode}, {"fill", options.fill}, {"voxel_size", transform.voxelSize}}},
      {"statistics", {{"triangles", triangles}, {"skipped_triangles", skipped}, {"voxels", voxels}}},
  };
  return jsonText(meta);
}

// --depth or --voxel-size, and a voxel size that is a size: NaN, negative or
// infinite is named as given, not passed on as "no voxel size".
void checkGridChoice(const BuildOptions& options) {
  if (options.voxelSize != 0.0 && !(options.voxelSize > 0 && std::isfinite(options.voxelSize))) {
    char text[32];
    std::snprintf(text, sizeof text, "%g", options.voxelSize);
    throw Error(ErrorKind::Usage, std::string("--voxel-size ") + text + ": must be a positive finite number");
  }
  if ((options.depth == 0) == (options.voxelSize == 0.0)) throw Error(ErrorKind::Usage, "build: give exactly one of --depth and --voxel-size");
}

}  // namespace

BuildReport buildInMemory(const BuildOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  if (options.inputs.empty()) throw Error(ErrorKind::Usage, "build: no input meshes");
  checkGridChoice(options);

  // Parameters first: a typo must not cost a pass over the inputs.
  const VoxelMode mode = parseMode(options.mode);
  const Fill fill = parseFill(options.fill);
  const int threads = options.threads > 0 ? options.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  ReadOptions read;
  read.skipBad = options.skipBad;
  const std::string sceneName = options.inputs.size() == 1 ? options.inputs[0] : "the input meshes";
  std::vector<InputFile> inputs;
  for (const std::string& path : options.inputs) inputs.emplace_back(path);
  const SceneScan scan = scanScene(inputs, read);
  int depth = options.depth;
  const WorldTransform transform = sceneGrid(scan.bounds, options, sceneName, depth);

  VoxelizeStats voxelizeStats;
  const VoxelSet voxels = voxelizeScene(inputs, read, transform, depth, mode, fill, threads, voxelizeStats);
  if (voxels.bricks.empty())
    throw Error(ErrorKind::Input, sceneName + (fill == Fill::Solid ? ": no voxel centre is inside the mesh (is it closed? " +
                                                                        std::to_string(voxelizeStats.openRays) + " rays met it an odd number of times)"
                                                                  : ": no voxels (the mesh lies outside the grid)"));
  BuildReport report;
  report.triangles = scan.triangles;
  report.skippedTriangles = scan.skipped;
  report.inputWarnings = scan.warnings;
  report.voxels = voxels.voxelCount();
  report.depth = depth;
  report.candidatePairs = voxelizeStats.candidatePairs;
  report.exactTests = voxelizeStats.exactTests;
  report.fileBytes = writeVoxels(options.output, voxels, transform,
                                 buildMetadata(options, sourcesOf(inputs), depth, transform, report.triangles, report.skippedTriangles, report.voxels),
                                 &report);
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

// ---- The tiled build ------------------------------------------------------

namespace {

// Bytes one tile build needs per voxel of the tile's surface: bricks in the
// brick map, its sort scratch, the octree and the reduction's tables
// (measured: about 25 MB per tile of 1024^3 on the bunny at depth 16, whose
// tiles hold about 1 M voxels each; docs/scaling.md).
constexpr double kTileBytesPerFaceVoxel = 16.0;
// A surface crosses a tile of edge n in up to about 3 n^2 voxels.
constexpr double kFaceVoxelsPerTileFace = 3.0;
// A full brick of a solid tile: brick map, sort scratch, octree, reduction.
constexpr double kBytesPerSolidBrick = 64.0;

// What the work directory is for: the inputs as they are now (each
// checksum read through the descriptor the build reads the file by) and
// every parameter that changes the output (not threads or memory: they do not).
std::string manifestJson(const std::vector<InputFile>& inputs, const std::vector<uint64_t>& checksums, const BuildOptions& o, int tileDepth) {
  nlohmann::json files = nlohmann::json::array();
  for (size_t i = 0; i < inputs.size(); ++i)
    files.push_back({{"path", std::filesystem::absolute(inputs[i].path()).lexically_normal().string()},
                     {"bytes", inputs[i].bytes()},
                     {"mtime_ns", inputs[i].mtimeNs()},
                     {"xxh3", hex64(checksums[i])}});
  return jsonText(nlohmann::json{{"svodag_work", 1},
                        {"inputs", files},
                        {"parameters",
                         {{"depth", o.depth},
                          {"voxel_size", o.voxelSize},
                          {"mode", o.mode},
                          {"fill", o.fill},
                          {"skip_bad", o.skipBad},
                          {"strict", o.strict},
                          {"tile_depth", tileDepth}}}},
                  2);
}

// The file's text; "" when it does not exist. Any other failure is an error:
// an unreadable manifest must not pass for a missing one (that would start
// the build over and discard its finished work).
std::string readText(const std::string& path) {
  std::error_code error;
  if (!std::filesystem::exists(path, error) && !error) return "";
  std::ifstream in(path, std::ios::binary);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (error || in.bad() || !in.is_open()) throw Error(ErrorKind::Io, path + ": cannot read" + (error ? ": " + error.message() : ""));
  return text;
}

void writeText(const std::string& path, const std::string& text) {
  AtomicFileWriter out(path);
  out.write(text.data(), text.size());
  out.commit();
}

// The bytes this user may still write on dir's file system.
// SVODAG_TEST_FREE_BYTES stands in for it, for tests only (tests/limits_test.sh:
// a full disk without a mount).
std::optional<uint64_t> freeBytes(const std::string& dir) {
  if (const char* fake = std::getenv("SVODAG_TEST_FREE_BYTES")) return std::strtoull(fake, nullptr, 10);
  struct statvfs fs{};
  if (::statvfs(dir.c_str(), &fs) != 0) return std::nullopt;  // cannot tell: the writes will report it
  return uint64_t(fs.f_bavail) * fs.f_frsize;
}

// Refuses a write that would fill the disk, before it starts.
void checkFreeSpace(const std::string& dir, uint64_t needed, const std::string& stage) {
  const std::optional<uint64_t> free = freeBytes(dir);
  if (free && *free < needed)
    throw Error(ErrorKind::Io, std::to_string(*free) + " bytes left on the file system of " + dir + ", the build needs about " +
                                   std::to_string(needed) + " more for " + stage +
                                   " (nothing finished was lost; free some space and run the same command again)");
}

// --max-disk: refuses a stage that would take the work directory, which
// holds `used` bytes, past the limit; `where` is "at tile T", "before ...".
void checkDiskLimit(uint64_t maxDisk, uint64_t used, uint64_t needed, const std::string& stage) {
  if (maxDisk > 0 && used + needed > maxDisk)
    throw Error(ErrorKind::Limit, "the build exceeded its limit of " + std::to_string(maxDisk) + " bytes in its work directory " + stage +
                                      " (it holds " + std::to_string(used) + " bytes" +
                                      (needed > 0 ? " and needs about " + std::to_string(needed) + " more" : "") +
                                      "; its finished work is kept: run it again with a larger --max-disk to continue)");
}

uint64_t filesBytes(const std::vector<std::string>& paths) {
  uint64_t total = 0;
  for (const auto& p : paths) {
    std::error_code error;
    const uint64_t bytes = std::filesystem::file_size(p, error);
    if (!error) total += bytes;  // a missing file holds nothing (file_size gives -1)
  }
  return total;
}

// The files a build holds open at once, whatever the number of tiles: the
// work directory's lock, the journal, the bins, an input's vertex file, the
// output or a merged level, two scratch files, and one tile per thread; the
// standard streams and a margin for the libraries; and every input, each
// held open for the whole build. A soft limit below that is raised up to
// the hard one.
void checkOpenFileLimit(int threads, size_t inputs = 0) {
  struct rlimit limit{};
  if (::getrlimit(RLIMIT_NOFILE, &limit) != 0 || limit.rlim_cur == RLIM_INFINITY) return;
  const uint64_t needed = 3 + 8 + uint64_t(threads) + 8 + inputs;
  if (limit.rlim_cur < needed && (limit.rlim_max == RLIM_INFINITY || limit.rlim_max >= needed)) {
    struct rlimit raised = limit;
    raised.rlim_cur = needed;
    if (::setrlimit(RLIMIT_NOFILE, &raised) == 0) return;
  }
  if (limit.rlim_cur < needed)
    throw Error(ErrorKind::Usage, "the build needs up to " + std::to_string(needed) + " open files on " + std::to_string(threads) +
                                      " threads" + (inputs > 1 ? " with " + std::to_string(inputs) + " inputs (each held open)" : "") +
                                      ", and ulimit -n is " + std::to_string(limit.rlim_cur) + ": raise it or give fewer --threads" +
                                      (inputs > 1 ? " or inputs" : ""));
}

// The journal's finished tiles: index -> (voxels, file bytes, the file's
// header checksum, svo nodes, open rays).
struct TileRecord {
  uint64_t voxels = 0, bytes = 0, checksum = 0, svoNodes = 0, openRays = 0;
};

// A count in the journal; a damaged one is an error naming the journal.
uint64_t journalCount(const std::string& text, const std::string& journal) {
  if (text.empty() || text.size() > 19 || text.find_first_not_of("0123456789") != std::string::npos)
    throw Error(ErrorKind::Format, journal + ": expected a count, found '" + text + "' (remove the work directory or give --force)");
  return std::stoull(text);
}

std::vector<std::string> tileEntry(uint64_t tile, const TileRecord& r) {
  return {"tile", hex64(tile), std::to_string(r.voxels), std::to_string(r.bytes), hex64(r.checksum), std::to_string(r.svoNodes),
          std::to_string(r.openRays)};
}

// Whether two manifests are of the same build but for the tile depth (which
// does not change the output); `oldTileDepth` gets the earlier one's.
bool sameBuildButTileDepth(const std::string& before, const std::string& now, int& oldTileDepth) {
  auto old = nlohmann::json::parse(before, nullptr, false);
  auto current = nlohmann::json::parse(now, nullptr, false);
  if (old.is_discarded() || !old.contains("parameters") || !old["parameters"].is_object()) return false;
  const auto& oldTile = old["parameters"]["tile_depth"];
  oldTileDepth = oldTile.is_number_integer() ? oldTile.get<int>() : 0;
  old["parameters"].erase("tile_depth");
  current["parameters"].erase("tile_depth");
  return old == current;
}

// An input saved over during the build (in place, or by a rename as
// editors and exporters do) would give an output of neither file: refused
// before anything is written; the work directory stays for the rerun.
void checkUnchanged(const std::vector<InputFile>& inputs, const WorkDir& work) {
  for (const InputFile& input : inputs)
    if (const std::string change = input.changeSinceOpened(); !change.empty())
      throw Error(ErrorKind::Input, input.path() + ": changed during the build (" + change + "); nothing was written, " + work.root() +
                                        " is kept (give --force to build the file as it is now)");
}

// A folder the output cannot be written in is found before the work, not
// by the write at its end. A folder that does not exist yet is made with
// the default work directory, as before.
void checkOutputFolderWritable(const std::string& output) {
  const std::string folder = std::filesystem::path(output).parent_path().string();
  if (::access(folder.empty() ? "." : folder.c_str(), W_OK | X_OK) != 0 && errno != ENOENT)
    throwIoError(folder.empty() ? "." : folder, "cannot write " + output + " in it", errno);
}

// What is wrong with tiles of depth `tileDepth` in a grid of `depth`; ""
// when nothing is. A build checks --tile-depth, a shard or merge the plan's.
std::string tileDepthProblem(int tileDepth, int depth) {
  if (tileDepth < kMinDepth || tileDepth > depth)
    return "must lie in [" + std::to_string(kMinDepth) + ", " + std::to_string(depth) + "] (the grid's depth)";
  if (depth - tileDepth > 7) return "too many tiles; give at least " + std::to_string(depth - 7);
  return "";
}

// --work, or by default OUTPUT.work beside the output.
std::string workRootOf(const BuildOptions& options) { return options.workDir.empty() ? options.output + ".work" : options.workDir; }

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

}  // namespace

MachineMemory machineMemory() {
  MachineMemory m{uint64_t(::sysconf(_SC_PHYS_PAGES)) * uint64_t(::sysconf(_SC_PAGESIZE)), "this machine's memory"};
  std::ifstream cgroup("/sys/fs/cgroup/memory.max");  // "max" when there is no limit
  uint64_t limit = 0;
  if (cgroup >> limit && limit > 0 && limit < m.bytes) m = {limit, "the memory limit of this cgroup (/sys/fs/cgroup/memory.max)"};
  return m;
}

uint64_t defaultMemoryBudget() { return std::max<uint64_t>(machineMemory().bytes / 2, kMinimumMemoryBudget); }

uint64_t parseMemoryBudget(const std::string& text, const std::string& what) {
  const uint64_t bytes = parseByteSize(text, what);
  auto mib = [](uint64_t b) { return std::to_string((b + (1u << 19)) >> 20) + " MiB"; };
  if (bytes < kMinimumMemoryBudget)
    throw Error(ErrorKind::Usage, what + " " + text + ": below the " + mib(kMinimumMemoryBudget) + " a build needs at least");
  if (const MachineMemory m = machineMemory(); bytes > m.bytes)
    throw Error(ErrorKind::Usage, what + " " + text + ": more than " + m.source + ", " + mib(m.bytes));
  return bytes;
}

uint64_t parseByteSize(const std::string& text, const std::string& what) {
  size_t used = 0;
  double value = 0;
  try {
    value = std::stod(text, &used);
  } catch (...) {
    used = 0;
  }
  const std::string unit = text.substr(used);
  double scale = 1;
  if (unit == "K" || unit == "k" || unit == "KiB") scale = 1024.0;
  else if (unit == "M" || unit == "m" || unit == "MiB") scale = 1024.0 * 1024;
  else if (unit == "G" || unit == "g" || unit == "GiB") scale = 1024.0 * 1024 * 1024;
  else if (unit == "T" || unit == "t" || unit == "TiB") scale = 1024.0 * 1024 * 1024 * 1024;
  else if (!unit.empty()) used = 0;
  if (used == 0 || !(value > 0) || value * scale > 1e18)
    throw Error(ErrorKind::Usage, what + ": '" + text + "' is not a size (for example 512M, 2G)");
  return uint64_t(value * scale);
}

namespace {

// Worst-case bytes of one tile build of depth k: a surface crosses a tile
// in about 3 n^2 voxels; a solid tile can be full (2^(3k-6) bricks).
double tileBytes(int k, bool solid) {
  return solid ? kBytesPerSolidBrick * std::pow(2.0, 3 * k - 6) : kTileBytesPerFaceVoxel * kFaceVoxelsPerTileFace * std::pow(4.0, k);
}

}  // namespace

int chooseTileDepth(int depth, uint64_t memoryBudget, int threads, bool solid) {
  // Half of the budget goes to the tiles in flight, one per thread; the rest
  // is for the bins being read, the merge and the reporter.
  const double perTile = double(memoryBudget) * 0.5 / std::max(1, threads);
  int k = kMinDepth;
  while (k < depth && tileBytes(k + 1, solid) <= perTile) ++k;
  // At least 512 tiles' worth of grid when the grid allows it, so that the
  // threads have many tiles to share; at most 8^6 tiles for surfaces, 8^7
  // for solid fill (the merge's cost per tile, and the scan of bins, grow
  // with their number; solid tiles need the smaller size more).
  k = std::min(k, std::max(kMinDepth, depth - 3));
  while (depth - k > (solid ? 7 : 6) && k < depth) ++k;
  return k;
}

int tileThreads(int tileDepth, uint64_t memoryBudget, int threads, bool solid) {
  // Fewer tiles at once when tiles had to be larger than the budget's share.
  const double fit = double(memoryBudget) * 0.5 / tileBytes(tileDepth, solid);
  return std::clamp(int(fit), 1, std::max(1, threads));
}

namespace {

// What every stage of one tiled build shares.
struct BuildContext {
  const BuildOptions& options;
  VoxelMode mode;
  Fill fill;
  BinBy binBy;
  int threads;
  uint64_t budget;
  const ReadOptions& read;
  const WorkDir& work;
  Journal& journal;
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
};

// The last journal entry of a step (a later one supersedes an earlier one);
// the pointer lives until the next append.
const std::vector<std::string>* lastEntry(const Journal& journal, const std::string& step) {
  const auto& entries = journal.entries();
  for (auto it = entries.rbegin(); it != entries.rend(); ++it)
    if (!it->empty() && (*it)[0] == step) return &*it;
  return nullptr;
}

// --max-voxels, up front: a closed unit cube meets a plane in at most
// sqrt(2) (its largest section), so the voxels a triangle touches in
// conservative (and exact) mode are at least its area in voxel units over
// sqrt(2): a sound bound for one triangle. The sum over triangles is none
// (overlapping ones share voxels), so only a triangle alone over the limit
// is refused here; the tiles are checked as they are built.
void refuseTrianglesOverTheVoxelLimit(const std::vector<Triangle>& batch, const WorldTransform& transform, uint64_t maxVoxels,
                                      const std::string& file) {
  for (const Triangle& t : batch) {
    double u[3][3];
    for (int i = 0; i < 3; ++i)
      for (int a = 0; a < 3; ++a) u[i][a] = (t.v[i][a] - transform.origin[a]) / transform.voxelSize;
    const double e1[3] = {u[1][0] - u[0][0], u[1][1] - u[0][1], u[1][2] - u[0][2]};
    const double e2[3] = {u[2][0] - u[0][0], u[2][1] - u[0][1], u[2][2] - u[0][2]};
    const double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
    const double area = 0.5 * std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    const double atLeast = std::floor(area / std::sqrt(2.0) * (1 - 1e-9));  // below the rounding, never above the truth
    if (atLeast > double(maxVoxels))
      throw Error(ErrorKind::Limit, "the build would exceed its limit of " + std::to_string(maxVoxels) + " voxels: a triangle of " + file +
                                        " alone touches at least " + std::to_string(uint64_t(atLeast)) + " voxels (its area is " +
                                        std::to_string(uint64_t(area)) + " square voxels; give a larger --max-voxels or a smaller depth)");
  }
}

// Stage 2: the triangles into bins, unless the bins are there and match
// the journal (every extent is checked before a tile trusts it).
std::unique_ptr<TriangleBins> partitionStage(const BuildContext& c, const std::vector<const InputFile*>& goodInputs, BuildReport& report) {
  if (const auto* e = lastEntry(c.planJournal ? *c.planJournal : c.journal, "partition"); e && e->size() >= 5) {
    std::error_code error;
    if (std::filesystem::file_size(c.work.bins(), error) == journalCount((*e)[3], c.work.journal()) && !error) {
      try {
        auto bins = std::make_unique<TriangleBins>(c.work.bins());
        if (bins->indexChecksum() == parseHex64((*e)[4], c.work.journal())) {
          bins->verify();
          report.binnedTriangles = journalCount((*e)[1], c.work.journal());
          return bins;
        }
      } catch (const Error&) {
        // damaged: partition again
      }
    }
  }
  if (c.planJournal) throw Error(ErrorKind::Input, c.work.bins() + ": the plan's bins are missing or damaged (run svodag plan again)");
  const uint64_t binBytes = uint64_t(double(report.triangles) * sizeof(Triangle) * 1.5) + (1u << 20);
  checkFreeSpace(c.work.root(), binBytes, "partitioning the triangles");
  checkDiskLimit(c.options.maxDisk, 0, binBytes, "before partitioning the triangles");
  c.progress.beginStage("partition", report.triangles, "triangles");
  TrianglePartitioner partitioner(c.grid, c.transform, c.binBy, c.work.bins(), c.budget / 4);
  std::vector<Triangle> batch;
  for (const InputFile* input : goodInputs) {
    auto stream = openTriangleStream(*input, c.read);
    while (stream->next(batch, kBatchTriangles) > 0) {
      if (c.options.maxVoxels > 0 && c.fill == Fill::Surface && (c.mode == VoxelMode::Conservative || c.mode == VoxelMode::Exact))
        refuseTrianglesOverTheVoxelLimit(batch, c.transform, c.options.maxVoxels, input->path());
      partitioner.add(batch);
      c.progress.advance(batch.size());
      c.progress.addTriangles(batch.size());
      crashPoint("partition-batch");
    }
  }
  const PartitionSummary summary = partitioner.finish();
  crashPoint("partition-done");
  c.journal.append({"partition", std::to_string(summary.records), std::to_string(summary.bins), std::to_string(summary.binBytes),
                    hex64(summary.indexChecksum)});
  report.binnedTriangles = summary.records;
  c.progress.endStage();
  return std::make_unique<TriangleBins>(c.work.bins());
}

// Stage 3: the tiles. Each bin feeds its tile (or, for solid fill, every
// tile of its column). Tiles the journal has, whose files check out, stay.
// Returns the tiles that hold voxels, in order.
std::vector<TileDagFile> tileStage(const BuildContext& c, const TriangleBins& bins, BuildReport& report) {
  std::vector<uint64_t> tiles;
  if (c.binBy == BinBy::Tile) {
    tiles = bins.bins();
  } else {
    for (uint64_t column : bins.bins())
      for (int64_t tz = 0; tz < c.grid.tilesPerAxis(); ++tz)
        tiles.push_back(c.grid.tileIndex(int64_t(column / uint64_t(c.grid.tilesPerAxis())), int64_t(column % uint64_t(c.grid.tilesPerAxis())), tz));
    std::sort(tiles.begin(), tiles.end());
  }
  auto binOf = [&](uint64_t tile) { return c.binBy == BinBy::Tile ? tile : c.grid.columnOf(tile); };
  std::map<uint64_t, TileRecord> finished;
  for (const Journal* journal : c.tileJournals)
    for (const auto& e : journal->entries())
    if (e.size() == 7 && e[0] == "tile")
      finished[parseHex64(e[1], c.work.journal())] = {journalCount(e[2], c.work.journal()), journalCount(e[3], c.work.journal()),
                                                    parseHex64(e[4], c.work.journal()), journalCount(e[5], c.work.journal()),
                                                    journalCount(e[6], c.work.journal())};
  std::vector<uint64_t> todo;
  uint64_t reused = 0;  // empty tiles too: the progress counts every tile
  // What the finished tiles hold, for the limits (--max-voxels, --max-disk).
  uint64_t keptVoxels = 0, keptBytes = 0, largestTileBytes = 1u << 20;
  for (uint64_t tile : tiles) {
    if (c.shards > 1 && tile % uint64_t(c.shards) != uint64_t(c.shard)) continue;  // another shard's: not read here
    const auto it = finished.find(tile);
    bool good = it != finished.end();
    if (good && it->second.voxels > 0) {
      std::error_code error;
      good = std::filesystem::exists(c.work.tile(tile), error) && std::filesystem::file_size(c.work.tile(tile), error) == it->second.bytes;
      try {
        // Every byte checked, and the file the journal names.
        good = good && SvdagFile::open(c.work.tile(tile)).contents().headerChecksum == it->second.checksum;
      } catch (const Error&) {
        good = false;
      }
    }
    if (!good) {
      todo.push_back(tile);
      continue;
    }
    ++reused;
    // The report counts the tiles that hold voxels, and these among them.
    if (it->second.voxels > 0) ++report.tilesReused;
    keptVoxels += it->second.voxels;
    keptBytes += it->second.bytes;
  }
  if (!c.buildTiles && !todo.empty()) {
    // A merge builds no tile: say which are missing, and whose they are.
    std::string list;
    std::sort(todo.begin(), todo.end());
    for (size_t i = 0; i < todo.size() && i < 20; ++i) list += (i ? ", " : "") + std::to_string(todo[i]);
    if (todo.size() > 20) list += ", ...";
    // For each shard count the shards were run with, the shards they belong to.
    std::set<int> shardCounts;
    for (const std::string& path : c.work.shardJournals()) shardCounts.insert(std::stoi(path.substr(path.rfind('-') + 1)));
    std::string owners;
    for (int n : shardCounts) {
      std::set<uint64_t> shards;
      for (uint64_t tile : todo) shards.insert(tile % uint64_t(n));
      owners += "; in shards";
      for (uint64_t i : shards) owners += " " + std::to_string(i) + "/" + std::to_string(n);
    }
    throw Error(ErrorKind::Usage, c.work.root() + ": " + std::to_string(todo.size()) + " of " + std::to_string(tiles.size()) +
                                      " tiles are missing or damaged: tiles " + list + owners +
                                      " (run svodag tile --work " + c.work.root() + " --shard I/N for them)");
  }
  // The largest bins first, so that no thread is left with a big one at the end.
  report.tilesBuilt = todo.size();
  report.tileJobsReused = reused;
  std::vector<std::pair<uint64_t, uint64_t>> bySize;  // (triangles, tile)
  for (uint64_t tile : todo) bySize.push_back({bins.triangles(binOf(tile)), tile});
  std::stable_sort(bySize.begin(), bySize.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  for (size_t i = 0; i < todo.size(); ++i) todo[i] = bySize[i].second;
  keptBytes += filesBytes({c.work.bins()});
  // Checked before each tile (the disk: room for one more of the largest so
  // far) and after it (the limits): a build stops at the next tile.
  auto checkLimits = [&](const std::string& where) {
    if (c.options.maxVoxels > 0 && keptVoxels > c.options.maxVoxels)
      throw Error(ErrorKind::Limit, "the build exceeded its limit of " + std::to_string(c.options.maxVoxels) + " voxels " + where + " (" +
                                        std::to_string(keptVoxels) +
                                        " voxels in its finished tiles; they are kept: run it again with a larger --max-voxels to continue)");
    checkDiskLimit(c.options.maxDisk, keptBytes, 0, where);
  };
  checkLimits("before building the tiles");
  checkFreeSpace(c.work.root(), largestTileBytes, "building the tiles");
  c.progress.beginStage("tiles", tiles.size(), "tiles");
  c.progress.advance(reused);
  std::atomic<size_t> next{0};
  std::atomic<bool> failed{false};
  std::mutex finishedLock;
  VoxelizeStats totals;
  report.tileThreads = std::min(tileThreads(c.grid.tileDepth, c.budget, c.threads, c.fill == Fill::Solid), int(std::max<size_t>(1, todo.size())));
  // Each tile in flight gets its share of the half of the budget the tiles
  // have: a tile whose voxels need more (a few triangles across a deep grid)
  // is refused with the figures instead of taking the machine's memory.
  const uint64_t tileShare = uint64_t(double(c.budget) * 0.5 / report.tileThreads);
  auto mib = [](uint64_t bytes) { return std::to_string((bytes + (1u << 19)) >> 20) + " MiB"; };
  onThreads(report.tileThreads, [&](int) {
    try {
      for (size_t i; !failed && (i = next.fetch_add(1)) < todo.size();) {
        const uint64_t tile = todo[i];
        {
          std::lock_guard guard(finishedLock);
          checkFreeSpace(c.work.root(), largestTileBytes, "building tile " + std::to_string(tile));
        }
        TileOutcome outcome;
        try {
          outcome = buildTile(c.grid, tile, bins, binOf(tile), c.transform, c.mode, c.fill, c.work.tile(tile), tileShare);
        } catch (const MemoryShareExceeded& e) {
          const uint64_t edge = uint64_t{1} << c.grid.tileDepth;
          throw Error(ErrorKind::Usage, c.sceneName + ": tile " + std::to_string(tile) + " (" + std::to_string(edge) + "^3 voxels) needs " +
                                            e.what() + ", more than its " + mib(tileShare) + " of the " + mib(c.budget) + " --memory on " +
                                            std::to_string(report.tileThreads) + " thread" + (report.tileThreads > 1 ? "s" : "") +
                                            ": give more --memory or a smaller --depth (finished tiles are kept)");
        }
        crashPoint("tile-built");
        // Solid fill: each tile of a column sees the column's open rays; count them once.
        const bool countRays = c.binBy == BinBy::Tile || c.grid.tileCoord(tile).z == 0;
        const TileRecord record{outcome.voxels, outcome.fileBytes, outcome.headerChecksum, outcome.svoNodes, countRays ? outcome.voxelize.openRays : 0};
        c.journal.append(tileEntry(tile, record));
        crashPoint("tile-journaled");
        {
          std::lock_guard guard(finishedLock);
          finished[tile] = record;
          totals.candidatePairs += outcome.voxelize.candidatePairs;
          totals.exactTests += outcome.voxelize.exactTests;
          keptVoxels += outcome.voxels;
          keptBytes += outcome.fileBytes;
          largestTileBytes = std::max(largestTileBytes, outcome.fileBytes);
          checkLimits("at tile " + std::to_string(tile));
        }
        c.progress.advance();
        c.progress.addVoxels(outcome.voxels);
      }
    } catch (...) {
      failed = true;
      throw;
    }
  });
  c.progress.endStage();
  report.candidatePairs = totals.candidatePairs;
  report.exactTests = totals.exactTests;
  if (c.shards > 1) {
    // A shard's report: its own tiles.
    for (uint64_t tile : tiles)
      if (tile % uint64_t(c.shards) == uint64_t(c.shard) && finished.count(tile)) report.voxels += finished.at(tile).voxels, ++report.tiles;
    return {};
  }

  std::vector<TileDagFile> tileFiles;
  uint64_t openRays = 0;
  for (uint64_t tile : tiles) {
    const TileRecord& r = finished.at(tile);
    report.voxels += r.voxels;
    report.svoNodes += r.svoNodes;
    openRays += r.openRays;
    if (r.voxels > 0) tileFiles.push_back({tile, c.work.tile(tile)});
  }
  report.tiles = tileFiles.size();
  // The octree's nodes above the tiles: the tiles' distinct ancestors.
  std::vector<uint64_t> ancestors;
  for (const auto& t : tileFiles) ancestors.push_back(t.tile);
  for (int g = c.grid.tileLevels() - 1; g >= 0; --g) {
    for (uint64_t& key : ancestors) key >>= 3;
    ancestors.erase(std::unique(ancestors.begin(), ancestors.end()), ancestors.end());
    report.svoNodes += ancestors.size();
  }
  if (tileFiles.empty())
    throw Error(ErrorKind::Input, c.sceneName + (c.fill == Fill::Solid ? ": no voxel centre is inside the mesh (is it closed? " +
                                                                        std::to_string(openRays) + " rays met it an odd number of times)"
                                                                  : ": no voxels (the mesh lies outside the grid)"));

  return tileFiles;
}

// Stage 4: merge the tiles level by level, then the levels above them.
MergedDag mergeStage(const BuildContext& c, const std::vector<TileDagFile>& tileFiles, BuildReport& report) {
  c.work.clearLevels();  // what a killed merge left
  std::vector<std::string> tilePaths;
  for (const auto& t : tileFiles) tilePaths.push_back(t.path);
  // The merged levels, and per level a remapped copy of the tiles' level and its map.
  const uint64_t tileBytes = filesBytes(tilePaths);
  checkFreeSpace(c.work.root(), 3 * tileBytes, "before merging the tiles");
  checkDiskLimit(c.options.maxDisk, tileBytes + filesBytes({c.work.bins()}), 3 * tileBytes, "before merging the tiles");
  c.progress.beginStage("merge", uint64_t(c.grid.depth - 1), "levels");
  MergeOptions merge;
  merge.levelPath = [&](int g) { return c.work.level(g); };
  merge.scratchPath = [&](const std::string& name) { return c.work.root() + "/levels/" + name + ".scratch"; };
  merge.onLevel = [&](int) {
    c.progress.advance();
    crashPoint("merge-level");
  };
  merge.threads = c.threads;
  MergedDag merged = mergeTileDags(c.grid, tileFiles, merge);
  c.progress.advance(uint64_t(c.grid.tileLevels()));
  c.progress.endStage();
  for (uint64_t n : merged.nodesPerLevel) report.dagNodes += n;

  return merged;
}

// Stage 5: the file, atomically: it exists whole or not at all.
// The journal says "done" with the file's header checksum and size before
// the file is renamed into place: a run killed after the rename finds its
// output finished (finishWrittenBuild), one killed before it writes it again.
void writeStage(const BuildContext& c, const MergedDag& merged, const std::vector<SourceFile>& sources, BuildReport& report) {
  const std::string outputDir = std::filesystem::path(c.options.output).parent_path().string();
  checkFreeSpace(outputDir.empty() ? "." : outputDir, filesBytes(merged.levelFiles) + (1u << 20), "writing " + c.options.output);
  c.progress.beginStage("write", 1, "files");
  writeSvdagLevels(c.options.output, c.grid.depth, merged.levels(), c.transform, report.voxels,
                   buildMetadata(c.options, sources, c.grid.depth, c.transform, report.triangles, report.skippedTriangles, report.voxels),
                   {.flushToDisk = true,
                    .afterSection = [] { crashPoint("write-section"); },
                    .beforeRename = [&](uint64_t headerChecksum, uint64_t bytes) {
                      // The command checked the output at its start; another build
                      // with its own work directory may have written it since.
                      if (!c.options.force && fs::exists(c.options.output))
                        throw Error(ErrorKind::Usage, c.options.output + ": exists already (written while this build ran); give --force to replace it (" +
                                                          c.work.root() + " keeps the finished work)");
                      c.journal.append({"done", hex64(headerChecksum), std::to_string(bytes)});
                    }});
  crashPoint("output-renamed");
  report.fileBytes = std::filesystem::file_size(c.options.output);
  c.progress.advance();
  c.progress.endStage();

}

}  // namespace

BuildReport build(const BuildOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  if (options.inputs.empty()) throw Error(ErrorKind::Usage, "build: no input meshes");
  checkGridChoice(options);
  if (options.output.empty() && !options.planOnly) throw Error(ErrorKind::Usage, "build: no output file");
  if (options.planOnly && options.workDir.empty()) throw Error(ErrorKind::Usage, "plan: give --work (the shared directory the tile jobs use)");
  const VoxelMode mode = parseMode(options.mode);
  const Fill fill = parseFill(options.fill);
  Progress progress(parseProgressFormat(options.progress));
  const int threads = options.threads > 0 ? options.threads : int(std::max(1u, std::thread::hardware_concurrency()));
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
  read.vertexMemoryBudget = budget / 4;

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
      if (!discard || std::uncaught_exceptions() <= exceptions || !journal.entries().empty()) return;
      std::error_code error;
      fs::remove_all(work.root(), error);
    }
  } discardUnusedWork{work, journal, defaultWork};
  read.temporaryDirectory = work.root();
  // What a killed run was writing when it died.
  const fs::path outputPath(options.output);
  if (!options.planOnly) removeStaleTemporaries(outputPath.parent_path().string(), outputPath.filename().string() + ".tmp-");
  for (const char* sub : {"", "/bins", "/tiles", "/levels"}) removeStaleTemporaries(work.root() + sub);
  std::vector<uint64_t> checksums;
  for (const InputFile& input : inputs) checksums.push_back(input.checksum());
  BuildReport report;
  const std::string sceneName = options.inputs.size() == 1 ? options.inputs[0] : "the input meshes";

  // Stage 1: scan (bounds and counts) unless the journal has it.
  auto findEntry = [&](const std::string& step) { return lastEntry(journal, step); };
  // A manifest that matches in everything but the tile depth is this build's:
  // its scan can be trusted, and its tile depth is kept unless one is given.
  const std::string before = readText(work.manifest());
  if (before.empty()) {
    // No manifest: whatever else is there is not known to be this build's,
    // and is cleared only when it is svodag's own debris.
    if (const std::string foreign = work.foreignEntry(); !foreign.empty()) {
      discardUnusedWork.discard = false;  // not ours to remove
      throw Error(ErrorKind::Usage, work.root() + ": not a work directory of svodag (it holds " + foreign +
                                        " and no manifest.json); give a new or empty --work directory");
    }
    journal.clear();
    work.removeArtifacts();
  }
  auto manifestFor = [&](int tileDepth) { return manifestJson(inputs, checksums, options, tileDepth); };
  SceneScan scan;
  std::vector<std::pair<size_t, std::string>> badInputs;
  std::vector<const InputFile*> goodInputs;
  std::vector<std::string> goodPaths;
  int depth = options.depth;
  int tileDepth = options.tileDepth;
  const std::vector<std::string>* scanEntry = nullptr;
  if (int oldTileDepth = 0; !before.empty() && sameBuildButTileDepth(before, manifestFor(0), oldTileDepth)) {
    scanEntry = findEntry("scan");
    if (tileDepth == 0) tileDepth = oldTileDepth;
  }
  if (scanEntry && scanEntry->size() >= 9) {
    const auto& e = *scanEntry;
    scan.triangles = journalCount(e[1], work.journal());
    scan.skipped = journalCount(e[2], work.journal());
    for (int a = 0; a < 3; ++a) {
      scan.bounds.min[a] = parseExactDouble(e[3 + a], work.journal());
      scan.bounds.max[a] = parseExactDouble(e[6 + a], work.journal());
    }
    for (size_t i = 9; i < e.size(); ++i) badInputs.push_back({journalCount(e[i], work.journal()), "left out (see the first run's report)"});
  } else {
    progress.beginStage("scan", options.inputs.size(), "files");
    scan = scanScene(inputs, read, &progress, options.strict ? nullptr : &badInputs);
    progress.endStage();
  }
  for (size_t i = 0; i < inputs.size(); ++i)
    if (std::none_of(badInputs.begin(), badInputs.end(), [&](const auto& b) { return b.first == i; }))
      goodInputs.push_back(&inputs[i]), goodPaths.push_back(inputs[i].path());
  for (const auto& b : badInputs) report.skippedInputs.push_back(b.second);

  const WorldTransform transform = sceneGrid(scan.bounds, options, sceneName, depth);
  if (tileDepth == 0) tileDepth = chooseTileDepth(depth, budget, threads, fill == Fill::Solid);
  if (const std::string problem = tileDepthProblem(tileDepth, depth); !problem.empty())
    throw Error(ErrorKind::Usage, "--tile-depth " + std::to_string(tileDepth) + ": " + problem);
  const TileGrid grid{depth, tileDepth};
  const std::string manifest = manifestFor(tileDepth);
  if (const std::string differences = before.empty() ? "" : manifestDifferences(before, manifest); !differences.empty()) {
    if (!options.force)
      throw Error(ErrorKind::Usage, work.root() + ": this work directory holds another build; what differs:\n" + differences +
                                        "give --force to start over, or another --work directory");
    journal.clear();
    work.removeArtifacts();
  }
  if (before != manifest) writeText(work.manifest(), manifest);
  if (!findEntry("scan")) {
    std::vector<std::string> e = {"scan", std::to_string(scan.triangles), std::to_string(scan.skipped)};
    for (int a = 0; a < 3; ++a) e.push_back(exactDouble(scan.bounds.min[a]));
    for (int a = 0; a < 3; ++a) e.push_back(exactDouble(scan.bounds.max[a]));
    for (const auto& b : badInputs) e.push_back(std::to_string(b.first));
    journal.append(e);
  }
  crashPoint("scan-done");
  report.triangles = scan.triangles;
  report.skippedTriangles = scan.skipped;
  report.inputWarnings = scan.warnings;  // empty when the scan was resumed: the first run reported them
  report.depth = depth;
  report.tileDepth = tileDepth;
  report.memoryBudget = budget;

  const BuildContext context{options, mode, fill, fill == Fill::Solid ? BinBy::Column : BinBy::Tile, threads, budget, read, work,
                             journal, progress, grid, transform, sceneName, {&journal}, 0, 1, true, nullptr};
  const std::unique_ptr<TriangleBins> bins = partitionStage(context, goodInputs, report);
  if (options.planOnly) {
    // The jobs: one per tile that holds triangles (solid fill: every tile of
    // a column that does), listed for the scheduler in plan.json.
    nlohmann::json jobs = nlohmann::json::array();
    for (uint64_t bin : bins->bins()) {
      if (context.binBy == BinBy::Tile) {
        jobs.push_back({{"tile", bin}, {"triangles", bins->triangles(bin)}});
        continue;
      }
      for (int64_t tz = 0; tz < grid.tilesPerAxis(); ++tz)
        jobs.push_back({{"tile", grid.tileIndex(int64_t(bin / uint64_t(grid.tilesPerAxis())), int64_t(bin % uint64_t(grid.tilesPerAxis())), tz)},
                        {"triangles", bins->triangles(bin)}});
    }
    report.tiles = jobs.size();
    // Tile t is built by shard t mod N of `svodag tile --shard I/N`.
    checkUnchanged(inputs, work);
    writeText(work.root() + "/plan.json", jsonText(nlohmann::json{{"tile_jobs", report.tiles}, {"depth", depth}, {"tile_depth", tileDepth},
                                                          {"inputs", goodPaths}, {"tiles", jobs}}) +
                                              "\n");
    report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    report.peakResidentBytes = currentMemoryUse().peak;
    progress.finish(jsonText(nlohmann::json{{"work", work.root()}, {"tile_jobs", report.tiles}}));
    return report;
  }
  const std::vector<TileDagFile> tileFiles = tileStage(context, *bins, report);
  const MergedDag merged = mergeStage(context, tileFiles, report);
  checkUnchanged(inputs, work);
  std::vector<SourceFile> goodSources;
  for (const InputFile* input : goodInputs) goodSources.push_back({input->path(), input->bytes()});
  writeStage(context, merged, goodSources, report);
  cleanUpWork(work, defaultWork, options.keepWork);
  report.peakResidentBytes = currentMemoryUse().peak;
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  progress.finish(jsonText(nlohmann::json{{"output", options.output}, {"triangles", report.triangles}, {"depth", depth}, {"tile_depth", tileDepth},
                                 {"voxels", report.voxels}, {"svo_nodes", report.svoNodes}, {"dag_nodes", report.dagNodes},
                                 {"file_bytes", report.fileBytes}, {"tiles", report.tiles}, {"tiles_reused", report.tilesReused},
                                 {"peak_rss_bytes", report.peakResidentBytes}, {"memory_budget_bytes", budget}}));
  return report;
}

std::optional<BuildReport> finishWrittenBuild(const BuildOptions& options) {
  const bool defaultWork = options.workDir.empty();
  const std::string workRoot = workRootOf(options);
  std::error_code error;
  if (!fs::exists(workRoot + "/manifest.json", error) || !fs::exists(workRoot + "/journal", error)) return std::nullopt;
  const WorkDir work(workRoot);
  const Journal journal(work.journal());
  const auto* done = lastEntry(journal, "done");
  const auto* scan = lastEntry(journal, "scan");
  if (!done || done->size() != 3 || !scan || scan->size() < 9) return std::nullopt;
  BuildReport report;
  try {
    // The output, checked in full, is the file the journal says this build wrote ...
    const SvdagFile file = SvdagFile::open(options.output);
    const SvdagContents& c = file.contents();
    if (hex64(c.headerChecksum) != (*done)[1] || std::to_string(c.fileBytes) != (*done)[2]) return std::nullopt;
    report.voxels = c.voxelCount;
    report.fileBytes = c.fileBytes;
    report.depth = c.dag.depth;
  } catch (const Error&) {
    return std::nullopt;
  }
  // ... and the work directory is this build's: the same inputs, as they are now, and parameters.
  std::vector<InputFile> inputs;
  std::vector<uint64_t> checksums;
  for (const std::string& path : options.inputs) inputs.emplace_back(path);
  for (const InputFile& input : inputs) checksums.push_back(input.checksum());
  int oldTileDepth = 0;
  if (!sameBuildButTileDepth(readText(work.manifest()), manifestJson(inputs, checksums, options, 0), oldTileDepth)) return std::nullopt;
  report.triangles = journalCount((*scan)[1], work.journal());
  report.skippedTriangles = journalCount((*scan)[2], work.journal());
  for (size_t i = 9; i < scan->size(); ++i)
    if (const uint64_t index = journalCount((*scan)[i], work.journal()); index < options.inputs.size())
      report.skippedInputs.push_back(options.inputs[index] + ": left out (see the first run's report)");
  cleanUpWork(work, defaultWork, options.keepWork);
  return report;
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
};

// The context of a shard or a merge over a planned work directory.
BuildContext plannedContext(PlannedWork& p, Progress& progress, int threadOption, uint64_t memoryBudget, int shard, int shards,
                            bool buildTiles) {
  const int threads = threadOption > 0 ? threadOption : int(std::max(1u, std::thread::hardware_concurrency()));
  const uint64_t budget = memoryBudget > 0 ? memoryBudget : defaultMemoryBudget();
  checkOpenFileLimit(threads);
  p.read.skipBad = p.options.skipBad;
  p.report.memoryBudget = budget;
  const Fill fill = parseFill(p.options.fill);
  BuildContext c{p.options, parseMode(p.options.mode), fill, fill == Fill::Solid ? BinBy::Column : BinBy::Tile, threads, budget, p.read,
                 *p.work, p.shard ? *p.shard : *p.plan, progress, p.grid, p.transform,
                 p.goodInputs.size() == 1 ? p.goodInputs[0] : "the input meshes", {p.plan.get()}, shard, shards, buildTiles, p.plan.get()};
  if (p.shard) c.tileJournals.push_back(p.shard.get());
  for (const auto& j : p.shardJournals) c.tileJournals.push_back(j.get());
  return c;
}

PlannedWork openPlanned(const std::string& workDir, WorkDir::Lock lock, const std::string& journalPath) {
  PlannedWork p;
  p.work = std::make_unique<WorkDir>(workDir, lock);
  const std::string manifest = readText(p.work->manifest());
  if (manifest.empty()) throw Error(ErrorKind::Usage, workDir + ": no plan here (run svodag plan first)");
  const auto m = nlohmann::json::parse(manifest, nullptr, false);
  if (m.is_discarded() || !m.contains("inputs") || !m.contains("parameters"))
    throw Error(ErrorKind::Format, p.work->manifest() + ": not a manifest of svodag");
  BuildOptions& o = p.options;
  try {
    for (const auto& f : m["inputs"]) o.inputs.push_back(f.at("path").get<std::string>());
    const auto& q = m["parameters"];
    o.depth = q.at("depth").get<int>();
    o.voxelSize = q.at("voxel_size").get<double>();
    o.mode = q.at("mode").get<std::string>();
    o.fill = q.at("fill").get<std::string>();
    o.skipBad = q.at("skip_bad").get<bool>();
    o.strict = q.at("strict").get<bool>();
    o.tileDepth = q.at("tile_depth").get<int>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(ErrorKind::Format, p.work->manifest() + ": " + e.what());
  }
  o.workDir = workDir;
  // Only a step that holds the lock alone may cut the plan's torn tail.
  p.plan = std::make_unique<Journal>(p.work->journal(), lock == WorkDir::Lock::Exclusive);
  const auto* scan = lastEntry(*p.plan, "scan");
  if (!scan || scan->size() < 9 || !lastEntry(*p.plan, "partition"))
    throw Error(ErrorKind::Usage, workDir + ": the plan did not finish (run svodag plan again)");
  Bounds bounds;
  for (int a = 0; a < 3; ++a) {
    bounds.min[a] = parseExactDouble((*scan)[3 + a], p.work->journal());
    bounds.max[a] = parseExactDouble((*scan)[6 + a], p.work->journal());
  }
  std::vector<size_t> bad;
  for (size_t i = 9; i < scan->size(); ++i) bad.push_back(journalCount((*scan)[i], p.work->journal()));
  for (size_t i = 0; i < o.inputs.size(); ++i)
    if (std::find(bad.begin(), bad.end(), i) == bad.end()) p.goodInputs.push_back(o.inputs[i]);
  p.report.triangles = journalCount((*scan)[1], p.work->journal());
  p.report.skippedTriangles = journalCount((*scan)[2], p.work->journal());
  const std::string sceneName = o.inputs.size() == 1 ? o.inputs[0] : "the input meshes";
  p.depth = o.depth;
  // A manifest edited by hand must not reach the voxelizer (exit 70) or the
  // octree with a grid the plan did not make.
  const bool byDepth = o.voxelSize == 0.0 && o.depth >= kMinDepth && o.depth <= kMaxDepth;
  const bool bySize = o.depth == 0 && o.voxelSize > 0 && std::isfinite(o.voxelSize);
  if (!byDepth && !bySize) {
    char size[32];
    std::snprintf(size, sizeof size, "%g", o.voxelSize);
    throw Error(ErrorKind::Format, p.work->manifest() + ": parameters depth " + std::to_string(o.depth) + ", voxel_size " + size +
                                       ": not a grid svodag plans (run svodag plan again)");
  }
  p.transform = sceneGrid(bounds, o, sceneName, p.depth);
  if (const std::string problem = tileDepthProblem(o.tileDepth, p.depth); !problem.empty())
    throw Error(ErrorKind::Format, p.work->manifest() + ": tile_depth " + std::to_string(o.tileDepth) + ": " + problem + " (run svodag plan again)");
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
    throw Error(ErrorKind::Usage, "--shard " + std::to_string(s.shard) + "/" + std::to_string(s.shards) + ": want I/N with 0 <= I < N");
  // The same shard twice at once is refused: it would write one journal twice.
  const std::string journalPath = s.workDir + "/journal.shard-" + std::to_string(s.shard) + "-of-" + std::to_string(s.shards);
  if (!fs::exists(s.workDir + "/manifest.json")) throw Error(ErrorKind::Usage, s.workDir + ": no plan here (run svodag plan first)");
  // This shard's lock first: its journal is opened (and repaired) only by
  // the one process that may append to it.
  const int shardLock = ::open((journalPath + ".lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (shardLock < 0 || ::flock(shardLock, LOCK_EX | LOCK_NB) != 0) {
    if (shardLock >= 0) ::close(shardLock);
    throw Error(ErrorKind::Usage, journalPath + ": shard " + std::to_string(s.shard) + "/" + std::to_string(s.shards) + " is running already");
  }
  struct CloseLock {
    int fd;
    ~CloseLock() { ::close(fd); }
  } closeLock{shardLock};
  PlannedWork p = openPlanned(s.workDir, WorkDir::Lock::Shared, journalPath);
  for (const char* sub : {"/bins", "/tiles"}) removeStaleTemporaries(p.work->root() + sub);
  Progress progress(parseProgressFormat(s.progress));
  const BuildContext c = plannedContext(p, progress, s.threads, s.memoryBudget, s.shard, s.shards, true);
  const std::unique_ptr<TriangleBins> bins = partitionStage(c, {}, p.report);  // the plan's bins: inputs are not read
  tileStage(c, *bins, p.report);
  p.report.peakResidentBytes = currentMemoryUse().peak;
  p.report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  progress.finish(jsonText(nlohmann::json{{"work", s.workDir}, {"shard", s.shard}, {"shards", s.shards}, {"tiles", p.report.tiles},
                                 {"tiles_built", p.report.tilesBuilt},
                                 {"tiles_reused", p.report.tileJobsReused}, {"voxels", p.report.voxels}}));
  return p.report;
}

BuildReport mergePlanned(const MergePlanOptions& m) {
  const auto start = std::chrono::steady_clock::now();
  if (m.output.empty()) throw Error(ErrorKind::Usage, "merge: no output file");
  checkOutputFolderWritable(m.output);
  PlannedWork p = openPlanned(m.workDir, WorkDir::Lock::Exclusive, "");
  const fs::path outputPath(m.output);
  removeStaleTemporaries(outputPath.parent_path().string(), outputPath.filename().string() + ".tmp-");
  // No shard runs now (they share the lock this holds): whatever
  // temporaries are left, on any host, are stale.
  for (const char* sub : {"/tiles", "/levels"}) {
    std::error_code error;
    for (const auto& entry : fs::directory_iterator(p.work->root() + sub, error))
      if (entry.path().filename().string().find(".tmp-") != std::string::npos) fs::remove(entry.path(), error);
  }
  p.options.output = m.output;
  p.options.force = m.force;
  Progress progress(parseProgressFormat(m.progress));
  const BuildContext c = plannedContext(p, progress, m.threads, m.memoryBudget, 0, 1, false);
  const std::unique_ptr<TriangleBins> bins = partitionStage(c, {}, p.report);  // the plan's bins: inputs are not read
  const std::vector<TileDagFile> tileFiles = tileStage(c, *bins, p.report);
  const MergedDag merged = mergeStage(c, tileFiles, p.report);
  writeStage(c, merged, sourcesAt(p.goodInputs), p.report);
  if (!m.keepWork) p.work->removeArtifacts();
  p.report.peakResidentBytes = currentMemoryUse().peak;
  p.report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  progress.finish(jsonText(nlohmann::json{{"output", m.output}, {"voxels", p.report.voxels}, {"dag_nodes", p.report.dagNodes},
                                 {"file_bytes", p.report.fileBytes}, {"tiles", p.report.tiles}}));
  return p.report;
}

uint64_t writeImportedVolume(const ImportedVolume& volume, const std::string& vdbPath, const std::string& output) {
  const nlohmann::json meta = {
      {"tool", "svodag"},
      {"tool_version", SVODAG_VERSION},
      {"sources", describeSources(sourcesAt({vdbPath}))},
      {"parameters", {{"depth", volume.voxels.depth}, {"voxel_size", volume.transform.voxelSize}, {"openvdb_grid", volume.gridName}}},
      {"statistics", {{"voxels", volume.voxels.voxelCount()}}},
  };
  writeVoxels(output, volume.voxels, volume.transform, jsonText(meta), nullptr);
  return volume.voxels.voxelCount();
}

}  // namespace svodag
