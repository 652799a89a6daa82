#include "pipeline/metadata.h"

#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/svo.h"
#include "core/voxel_set.h"
#include "formats/file_io.h"
#include "formats/svdag.h"
#include "pipeline/build.h"
#include "pipeline/json_text.h"
#include "core/reduce.h"

namespace svodag {

namespace {

nlohmann::json describeSources(const std::vector<SourceFile>& inputs) {
  nlohmann::json sources = nlohmann::json::array();
  for (const SourceFile& f : inputs)
    sources.push_back(
        {{"file", std::filesystem::path(f.path).filename().string()}, {"bytes", f.bytes}});
  return sources;
}

}  // namespace

std::vector<SourceFile> sourcesOf(const std::vector<InputFile>& inputs) {
  std::vector<SourceFile> sources;
  for (const InputFile& f : inputs) sources.push_back({f.path(), f.bytes()});
  return sources;
}

// The inputs of a planned build, which the merge does not open: by path.
std::vector<SourceFile> sourcesAt(const std::vector<std::string>& paths) {
  std::vector<SourceFile> sources;
  for (const std::string& path : paths) {
    sources.push_back({path, fileBytes(path)});
  }
  return sources;
}

uint64_t writeVoxels(const std::string& output, const VoxelSet& voxels,
                     const WorldTransform& transform, const std::string& metadataJson,
                     BuildReport* report) {
  const Svo svo = buildSvo(voxels);
  const Dag dag = reduceToDag(svo);
  if (report) {
    for (const auto& level : svo.interior) report->svoNodes += level.size();
    report->svoNodes += svo.leaves.size();
    for (uint64_t n : dagNodesPerLevel(dag.view())) report->dagNodes += n;
  }
  writeSvdag(output, dag.view(), transform, metadataJson);
  return fileBytes(output);
}

std::string buildMetadata(const BuildOptions& options, const std::vector<SourceFile>& sources,
                          int depth, const WorldTransform& transform, uint64_t triangles,
                          uint64_t skipped, uint64_t voxels) {
  const nlohmann::json meta = {
      {"tool", "svodag"},
      {"tool_version", SVODAG_VERSION},
      {"sources", describeSources(sources)},
      {"parameters",
       {{"depth", depth},
        {"mode", options.mode},
        {"fill", options.fill},
        {"voxel_size", transform.voxelSize}}},
      {"statistics",
       {{"triangles", triangles}, {"skipped_triangles", skipped}, {"voxels", voxels}}},
  };
  return jsonText(meta);
}

std::string importMetadata(const std::vector<SourceFile>& sources, int depth, double voxelSize,
                           const std::string& gridName, uint64_t voxels,
                           const std::string& colourGridName, int colourMaxError) {
  nlohmann::json meta = {
      {"tool", "svodag"},
      {"tool_version", SVODAG_VERSION},
      {"sources", describeSources(sources)},
      {"parameters", {{"depth", depth}, {"voxel_size", voxelSize}, {"openvdb_grid", gridName}}},
      {"statistics", {{"voxels", voxels}}},
  };
  if (!colourGridName.empty()) {
    meta["parameters"]["openvdb_colour_grid"] = colourGridName;
    meta["parameters"]["colour_error"] = colourMaxError;
  }
  return jsonText(meta);
}

}  // namespace svodag
