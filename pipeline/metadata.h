#pragma once
// What an output file says of how it was made (its metadata JSON), and the
// tail every build without tiles shares: voxels -> octree -> DAG -> file.
// No times, hosts or absolute paths: the same inputs (by file name and size)
// and parameters give the same bytes.
#include <cstdint>
#include <string>
#include <vector>

#include "core/world.h"

namespace svodag {

class InputFile;
struct BuildOptions;
struct BuildReport;
struct VoxelSet;

// An input as the output's metadata names it: by file name and size.
struct SourceFile {
  std::string path;
  uint64_t bytes = 0;
};
std::vector<SourceFile> sourcesOf(const std::vector<InputFile>& inputs);
// The inputs of a planned build, which the merge does not open: by path.
std::vector<SourceFile> sourcesAt(const std::vector<std::string>& paths);

std::string buildMetadata(const BuildOptions& options, const std::vector<SourceFile>& sources,
                          int depth, const WorldTransform& transform, uint64_t triangles,
                          uint64_t skipped, uint64_t voxels);
// An OpenVDB grid's import: its file, and the grid by name; with a colour
// grid (named, not empty), its name and the colour error too.
std::string importMetadata(const std::vector<SourceFile>& sources, int depth, double voxelSize,
                           const std::string& gridName, uint64_t voxels,
                           const std::string& colourGridName = "", int colourMaxError = 0);

// voxels -> octree -> minimal DAG -> file; `report`, when given, gets the node counts.
uint64_t writeVoxels(const std::string& output, const VoxelSet& voxels,
                     const WorldTransform& transform, const std::string& metadataJson,
                     BuildReport* report);

}  // namespace svodag
