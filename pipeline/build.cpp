#include "pipeline/build.h"

#include <chrono>
#include <filesystem>
#include <thread>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/svo.h"
#include "formats/mesh/mesh.h"
#include "formats/svdag.h"
#include "formats/vdb.h"
#include "pipeline/reduce.h"
#include "pipeline/voxelize.h"

namespace svodag {

namespace {

// All inputs as one scene (their union).
TriangleMesh readScene(const std::vector<std::string>& inputs) {
  TriangleMesh scene;
  for (const std::string& path : inputs) {
    TriangleMesh mesh = readMesh(path);
    const auto base = static_cast<uint32_t>(scene.vertices.size());
    scene.vertices.insert(scene.vertices.end(), mesh.vertices.begin(), mesh.vertices.end());
    for (auto t : mesh.triangles) scene.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
  }
  return scene;
}

nlohmann::json describeSources(const std::vector<std::string>& inputs) {
  nlohmann::json sources = nlohmann::json::array();
  for (const std::string& path : inputs)
    sources.push_back({{"file", std::filesystem::path(path).filename().string()}, {"bytes", std::filesystem::file_size(path)}});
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
                          uint64_t voxels) {
  const nlohmann::json meta = {
      {"tool", "svodag"},
      {"tool_version", SVODAG_VERSION},
      {"sources", describeSources(options.inputs)},
      {"parameters", {{"depth", depth}, {"mode", options.mode}, {"fill", options.fill}, {"voxel_size", transform.voxelSize}}},
      {"statistics", {{"triangles", triangles}, {"voxels", voxels}}},
  };
  return meta.dump();
}

}  // namespace

BuildReport buildInMemory(const BuildOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  if (options.inputs.empty()) throw Error(ErrorKind::Usage, "build: no input meshes");
  if ((options.depth == 0) == (options.voxelSize == 0.0)) throw Error(ErrorKind::Usage, "build: give exactly one of --depth and --voxel-size");

  const TriangleMesh scene = readScene(options.inputs);
  const std::string sceneName = options.inputs.size() == 1 ? options.inputs[0] : "the input meshes";
  const Bounds bounds = meshBounds(scene, sceneName);
  int depth = options.depth;
  WorldTransform transform;
  if (options.voxelSize > 0) {
    depth = depthForVoxelSize(bounds, options.voxelSize, sceneName);
    transform = {bounds.min, options.voxelSize};
  } else {
    transform = fitGrid(bounds, depth, sceneName);
  }

  VoxelizeStats voxelizeStats;
  const VoxelSet voxels = voxelizeMesh(scene, transform, depth, parseMode(options.mode), parseFill(options.fill), &voxelizeStats,
                                        options.threads > 0 ? options.threads : int(std::max(1u, std::thread::hardware_concurrency())));
  if (voxels.bricks.empty()) throw Error(ErrorKind::Input, sceneName + ": no voxels (the mesh lies outside the grid)");
  BuildReport report;
  report.triangles = scene.triangles.size();
  report.voxels = voxels.voxelCount();
  report.depth = depth;
  report.candidatePairs = voxelizeStats.candidatePairs;
  report.exactTests = voxelizeStats.exactTests;
  report.fileBytes = writeVoxels(options.output, voxels, transform,
                                 buildMetadata(options, depth, transform, report.triangles, report.voxels), &report);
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
