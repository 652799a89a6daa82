#pragma once
// The A/B of the voxelizer (bench/voxelize/ab.sh): one entry to this tree's
// pipeline/voxelize.cpp (ab_new.cpp) and one to an older commit's, compiled
// into namespace svodag_old (ab_old.cpp). Only standard types cross it, so
// the two never see each other's types.
#include <array>
#include <cstdint>
#include <vector>

namespace ab {

struct Mesh {
  std::vector<std::array<double, 3>> vertices;
  std::vector<std::array<uint32_t, 3>> triangles;
  std::array<double, 3> origin;  // the grid fitted by this tree's fitGrid, for both
  double voxelSize = 0;
};

// The modes of bench/voxelize: VoxelMode's four with surface fill, then
// conservative with solid fill.
enum Mode { Conservative, Thin, Sample, Exact, Solid, kModes };
inline const char* const kModeNames[kModes] = {"conservative", "thin", "sample", "exact", "solid"};

struct Run {
  double cpuSeconds = 0;  // the calling thread's CPU time in voxelizeMesh (one thread)
  uint64_t voxels = 0;
  uint64_t hash = 0;  // of the bricks' keys and masks: both sides must set the same voxels
};

Run voxelizeNew(const Mesh& mesh, int depth, Mode mode);
Run voxelizeOld(const Mesh& mesh, int depth, Mode mode);

}  // namespace ab
