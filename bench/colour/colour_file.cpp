// The colour attribute's size and error on coloured meshes (docs/colour.md,
// "In the file"): the in-core path (voxelize with colour, octree colours,
// writeSvdag with colourLevels) at each depth and error bound, then the
// file read back. Every colour byte (directory, counts, data) over the
// voxel count; max error and PSNR over every value of every level against
// the lossless file's.
//   build/bench/colour_file TEXTURE_READER MESH... (depths 10 11 12 unless SVODAG_DEPTHS="...";
//   SVODAG_TIME=1: the time to open and validate each file, and of a voxel's colourAt, on stderr)
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "formats/colour_attribute.h"
#include "formats/svdag.h"
#include "tests/support/coloured_mesh.h"

using namespace svodag;

int main(int argc, char** argv) try {
  if (argc < 3) {
    std::fprintf(stderr, "usage: colour_file TEXTURE_READER MESH...\n");
    return 2;
  }
  std::vector<int> depths{10, 11, 12};
  if (const char* d = std::getenv("SVODAG_DEPTHS")) {
    depths.clear();
    std::istringstream in(d);
    for (int v; in >> v;) depths.push_back(v);
  }
  const std::string scratch =
      (std::filesystem::temp_directory_path() / ("colour-file-" + std::to_string(::getpid())))
          .string();
  std::printf(
      "| mesh | depth | voxels | E | colour bytes | of which counts | bits/voxel | max error | "
      "PSNR, dB |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  for (int m = 2; m < argc; ++m) {
    const std::string mesh = argv[m];
    const testing::ColouredMesh coloured = testing::readColouredMesh(mesh, argv[1]);
    for (int depth : depths) {
      const testing::OctreeColouring o = testing::colourOctree(coloured, depth, mesh);
      WriteOptions options;
      options.flushToDisk = false;
      for (const auto& level : o.levels)
        options.colourLevels.push_back(
            {{reinterpret_cast<const uint8_t*>(level.data()), level.size() * 3}, {}, level.size()});
      const std::string lossless = scratch + "-0.svdag";
      writeSvdag(lossless, o.dag.view(), WorldTransform{{0, 0, 0}, 1}, "{}", options);
      const SvdagFile reference = SvdagFile::open(lossless);
      for (int maxError : {0, 1, 2, 4, 8}) {
        const std::string path = scratch + "-" + std::to_string(maxError) + ".svdag";
        options.colourMaxError = maxError;
        if (maxError) writeSvdag(path, o.dag.view(), WorldTransform{{0, 0, 0}, 1}, "{}", options);
        const auto t0 = std::chrono::steady_clock::now();
        const SvdagFile file = SvdagFile::open(path);
        const double openSeconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const ColourAttribute& c = *file.contents().colour;
        if (std::getenv("SVODAG_TIME")) {
          // The tracer's lookup: a voxel's colour from its coordinates, over every voxel.
          const std::vector<uint64_t> keys = voxelKeys(o.set);
          uint64_t sum = 0;
          const auto t1 = std::chrono::steady_clock::now();
          for (uint64_t key : keys) sum += (*c.colourAt(depth, mortonDecode(key)))[0];
          const double lookup =
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
          std::fprintf(stderr,
                       "%s depth %d E %d: open and validate %.3f s (%.1f MB), %.0f ns per voxel "
                       "colourAt (%llu)\n",
                       mesh.c_str(), depth, maxError, openSeconds,
                       double(file.contents().fileBytes) / 1e6, 1e9 * lookup / double(keys.size()),
                       (unsigned long long)sum);
        }
        const ColourError e = compareColours(c, *reference.contents().colour);
        const uint64_t voxels = o.set.voxelCount();
        std::printf("| %s | %d | %llu | %d | %llu | %llu | %.2f | %d | %s |\n",
                    std::filesystem::path(mesh).filename().c_str(), depth,
                    (unsigned long long)voxels, maxError, (unsigned long long)c.bytes(),
                    (unsigned long long)c.countBytes(), 8.0 * double(c.bytes()) / double(voxels),
                    e.maxError,
                    std::isinf(e.psnr) ? "inf" : std::to_string(e.psnr).substr(0, 5).c_str());
        std::fflush(stdout);
        if (maxError) std::filesystem::remove(path);
      }
      std::filesystem::remove(lossless);
    }
  }
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "colour_file: %s\n", e.what());
  return 1;
}
