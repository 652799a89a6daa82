// Voxelization with and without colour on one mesh, CPU seconds of one
// thread at depths 10-12 (docs/colour.md, "Cost"):
//   build/bench/colour_time MESH [libsvodag_texture_reader.so]
#include <cstdio>
#include <ctime>

#include "core/error.h"
#include "formats/mesh/triangle_stream.h"
#include "pipeline/texture.h"
#include "pipeline/voxelize.h"

using namespace svodag;

namespace {

double cpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + double(t.tv_nsec) * 1e-9;
}

}  // namespace

int main(int argc, char** argv) try {
  if (argc < 2) {
    std::fprintf(stderr, "usage: colour_time MESH [TEXTURE_READER]\n");
    return 2;
  }
  ReadOptions options;
  options.colour = true;
  auto stream = openTriangleStream(argv[1], options);
  std::vector<Triangle> triangles, part;
  std::vector<SurfaceColour> colours;
  while (stream->next(part, 4096) > 0) {
    triangles.insert(triangles.end(), part.begin(), part.end());
    if (!stream->colours())
      throw Error(ErrorKind::Usage, std::string(argv[1]) + ": the mesh has no colour");
    colours.insert(colours.end(), stream->colours()->begin(), stream->colours()->end());
  }
  Bounds bounds{{1e300, 1e300, 1e300}, {-1e300, -1e300, -1e300}};
  for (const Triangle& t : triangles)
    for (const Point3& p : t.v)
      for (int a = 0; a < 3; ++a)
        bounds.min[a] = std::min(bounds.min[a], p[a]),
        bounds.max[a] = std::max(bounds.max[a], p[a]);
  const std::vector<Texture> textures =
      argc > 2 ? readTextures(stream->textures(), argv[2]) : readTextures(stream->textures());
  std::printf(
      "| depth | voxels | without colour, s | with colour, s | ratio "
      "|\n|---:|---:|---:|---:|---:|\n");
  for (int depth : {10, 11, 12}) {
    const WorldTransform grid = fitGrid(bounds, depth, argv[1]);
    const double t0 = cpuSeconds();
    Voxelizer plain(grid, depth, VoxelMode::Conservative);
    plain.add(triangles);
    const VoxelSet voxels = plain.finish();
    const double t1 = cpuSeconds();
    Voxelizer coloured(grid, depth, VoxelMode::Conservative);
    coloured.enableColour(textures);
    coloured.add(triangles, colours);
    const std::vector<ColourSum> sums = coloured.takeColourSums();
    coloured.finish();
    const double t2 = cpuSeconds();
    std::printf("| %d | %llu | %.3f | %.3f | %.1fx |\n", depth,
                (unsigned long long)voxels.voxelCount(), t1 - t0, t2 - t1, (t2 - t1) / (t1 - t0));
  }
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "colour_time: %s\n", e.what());
  return 1;
}
