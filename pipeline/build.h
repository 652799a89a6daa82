#pragma once
// The build driver: meshes in, one .svdag file out. Triangles stream from
// the readers in two passes (bounds, then voxels); the voxels and the DAG are
// in memory until the out-of-core build lands (docs/architecture.md).
#include <cstdint>
#include <string>
#include <vector>

namespace svodag {

struct BuildOptions {
  std::vector<std::string> inputs;
  std::string output;
  int depth = 0;           // 0: derive from voxelSize
  double voxelSize = 0.0;  // 0: fit the grid to the bounds at `depth`
  std::string mode = "conservative";  // see pipeline/voxelize.h
  std::string fill = "surface";
  int threads = 0;  // 0: one per core
  bool skipBad = false;  // drop bad triangles (and count them) instead of failing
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
  int depth = 0;
  double seconds = 0.0;
};

BuildReport buildInMemory(const BuildOptions& options);

// The active voxels of an OpenVDB grid as a .svdag file (same world transform).
// An empty gridName takes the file's first grid.
uint64_t importVdbToSvdag(const std::string& vdbPath, const std::string& output, const std::string& gridName);

}  // namespace svodag
