#include "pipeline/build.h"

#include <chrono>
#include <filesystem>
#include <span>
#include <thread>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/svo.h"
#include "formats/mesh/mesh.h"
#include "formats/mesh/triangle_stream.h"
#include "formats/svdag.h"
#include "formats/vdb.h"
#include "pipeline/parallel.h"
#include "pipeline/reduce.h"
#include "pipeline/voxelize.h"

namespace svodag {

namespace {

constexpr size_t kBatchTriangles = 65536;

struct SceneScan {
  Bounds bounds;
  uint64_t triangles = 0;
  uint64_t skipped = 0;
};

// Pass 1: the bounds of every triangle of every input (their union is the scene).
SceneScan scanScene(const std::vector<std::string>& inputs, const ReadOptions& read) {
  SceneScan scan;
  bool any = false;
  std::vector<Triangle> batch;
  for (const std::string& path : inputs) {
    auto stream = openTriangleStream(path, read);
    while (stream->next(batch, kBatchTriangles) > 0) {
      for (const Triangle& t : batch)
        for (const Point3& v : t.v) {
          if (!any) scan.bounds.min = scan.bounds.max = v, any = true;
          for (int a = 0; a < 3; ++a) {
            scan.bounds.min[a] = std::min(scan.bounds.min[a], v[a]);
            scan.bounds.max[a] = std::max(scan.bounds.max[a], v[a]);
          }
        }
      scan.triangles += batch.size();
    }
    scan.skipped += stream->skippedTriangles();
  }
  if (scan.triangles == 0)
    throw Error(ErrorKind::Input, (inputs.size() == 1 ? inputs[0] : "the input meshes") + ": no triangles");
  return scan;
}

// Pass 2: every batch split between the threads' voxelizers.
VoxelSet voxelizeScene(const std::vector<std::string>& inputs, const ReadOptions& read, const WorldTransform& transform,
                       int depth, VoxelMode mode, Fill fill, int threads, VoxelizeStats& stats) {
  std::vector<Voxelizer> shares;
  for (int i = 0; i < threads; ++i) shares.emplace_back(transform, depth, mode, fill);
  std::vector<Triangle> batch;
  for (const std::string& path : inputs) {
    auto stream = openTriangleStream(path, read);
    while (stream->next(batch, kBatchTriangles) > 0) {
      onThreads(threads, [&](int i) {
        const size_t begin = batch.size() * i / threads, end = batch.size() * (i + 1) / threads;
        shares[i].add(std::span<const Triangle>(batch).subspan(begin, end - begin));
      });
    }
  }
  return Voxelizer::finishTogether(shares, &stats);
}

nlohmann::json describeSources(const std::vector<std::string>& inputs) {
  nlohmann::json sources = nlohmann::json::array();
  for (const std::string& path : inputs)
  {
    std::error_code error;
    const auto bytes = std::filesystem::file_size(path, error);
    if (error) throw Error(ErrorKind::Io, path + ": cannot read its size: " + error.message());
    sources.push_back({{"file", std::filesystem::path(path).filename().string()}, {"bytes", bytes}});
  }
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
std::string buildMetadata(const BuildOptions& options, int depth, const WorldTransform& transform, uint64_t triangles,
                          uint64_t skipped, uint64_t voxels) {
  const nlohmann::json meta = {
      {"tool", "svodag"},
      {"tool_version", SVODAG_VERSION},
      {"sources", describeSources(options.inputs)},
      {"parameters", {{"depth", depth}, {"mode", options.mode}, {"fill", options.fill}, {"voxel_size", transform.voxelSize}}},
      {"statistics", {{"triangles", triangles}, {"skipped_triangles", skipped}, {"voxels", voxels}}},
  };
  return meta.dump();
}

}  // namespace

BuildReport buildInMemory(const BuildOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  if (options.inputs.empty()) throw Error(ErrorKind::Usage, "build: no input meshes");
  if ((options.depth == 0) == (options.voxelSize == 0.0)) throw Error(ErrorKind::Usage, "build: give exactly one of --depth and --voxel-size");

  // Parameters first: a typo must not cost a pass over the inputs.
  const VoxelMode mode = parseMode(options.mode);
  const Fill fill = parseFill(options.fill);
  const int threads = options.threads > 0 ? options.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  ReadOptions read;
  read.skipBad = options.skipBad;
  const std::string sceneName = options.inputs.size() == 1 ? options.inputs[0] : "the input meshes";
  const SceneScan scan = scanScene(options.inputs, read);
  int depth = options.depth;
  WorldTransform transform;
  if (options.voxelSize > 0) {
    depth = depthForVoxelSize(scan.bounds, options.voxelSize, sceneName);
    transform = {scan.bounds.min, options.voxelSize};
  } else {
    transform = fitGrid(scan.bounds, depth, sceneName);
  }

  VoxelizeStats voxelizeStats;
  const VoxelSet voxels = voxelizeScene(options.inputs, read, transform, depth, mode, fill, threads, voxelizeStats);
  if (voxels.bricks.empty())
    throw Error(ErrorKind::Input, sceneName + (fill == Fill::Solid ? ": no voxel centre is inside the mesh (is it closed? " +
                                                                        std::to_string(voxelizeStats.openRays) + " rays met it an odd number of times)"
                                                                  : ": no voxels (the mesh lies outside the grid)"));
  BuildReport report;
  report.triangles = scan.triangles;
  report.skippedTriangles = scan.skipped;
  report.voxels = voxels.voxelCount();
  report.depth = depth;
  report.candidatePairs = voxelizeStats.candidatePairs;
  report.exactTests = voxelizeStats.exactTests;
  report.fileBytes = writeVoxels(options.output, voxels, transform,
                                 buildMetadata(options, depth, transform, report.triangles, report.skippedTriangles, report.voxels), &report);
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

uint64_t importVdbToSvdag(const std::string& vdbPath, const std::string& output, const std::string& gridName) {
  const ImportedVolume volume = importVdb(vdbPath, gridName.empty() ? std::nullopt : std::optional<std::string>(gridName));
  const nlohmann::json meta = {
      {"tool", "svodag"},
      {"tool_version", SVODAG_VERSION},
      {"sources", describeSources({vdbPath})},
      {"parameters", {{"depth", volume.voxels.depth}, {"voxel_size", volume.transform.voxelSize}, {"openvdb_grid", volume.gridName}}},
      {"statistics", {{"voxels", volume.voxels.voxelCount()}}},
  };
  writeVoxels(output, volume.voxels, volume.transform, meta.dump(), nullptr);
  return volume.voxels.voxelCount();
}

}  // namespace svodag
