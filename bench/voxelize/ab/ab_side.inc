// One side of the A/B: voxelizeMesh of the tree whose headers are on the
// include path, named AB_VOXELIZE (ab_old.cpp, ab_new.cpp).
#include <time.h>

#include "bench/voxelize/ab/ab.h"
#include "pipeline/voxelize.h"

namespace ab {

namespace {

double threadSeconds() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

}  // namespace

Run AB_VOXELIZE(const Mesh& mesh, int depth, Mode mode) {
  static const svodag::VoxelMode modes[kModes] = {
      svodag::VoxelMode::Conservative, svodag::VoxelMode::Thin, svodag::VoxelMode::Sample,
      svodag::VoxelMode::Exact, svodag::VoxelMode::Conservative};
  svodag::TriangleMesh own;  // outside the timing: the copy is the same for both
  own.vertices = mesh.vertices;
  own.triangles = mesh.triangles;
  svodag::WorldTransform transform;
  transform.origin = mesh.origin;
  transform.voxelSize = mesh.voxelSize;
  const svodag::Fill fill = mode == Solid ? svodag::Fill::Solid : svodag::Fill::Surface;
  Run run;
  const double start = threadSeconds();
  const svodag::VoxelSet set =
      svodag::voxelizeMesh(own, transform, depth, modes[mode], fill, nullptr, 1);
  run.cpuSeconds = threadSeconds() - start;
  run.voxels = set.voxelCount();
  run.hash = 14695981039346656037ull;  // FNV-1a over keys and masks
  for (const svodag::Brick& b : set.bricks)
    for (uint64_t word : {uint64_t(b.key), uint64_t(b.mask)})
      run.hash = (run.hash ^ word) * 1099511628211ull;
  return run;
}

}  // namespace ab
