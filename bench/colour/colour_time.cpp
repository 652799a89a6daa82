// Voxelization with and without colour on one mesh, CPU seconds of one
// thread, best of --rounds (docs/colour.md, "Cost"):
//   build/bench/colour_time MESH [--depths 10,11,12] [--rounds N] [--only plain|colour]
//                           [--reader libsvodag_texture_reader.so]
// Each row also gives the digest of the colour sums (colourSumsDigest), so
// two builds of the voxelizer can be checked to give the same colours.
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <sstream>
#include <string>

#include "core/error.h"
#include "pipeline/texture.h"
#include "pipeline/voxelize.h"

using namespace svodag;

namespace {

double cpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + double(t.tv_nsec) * 1e-9;
}

std::vector<int> parseDepths(const std::string& list) {
  std::vector<int> depths;
  std::stringstream in(list);
  for (std::string item; std::getline(in, item, ',');) depths.push_back(std::stoi(item));
  return depths;
}

}  // namespace

int main(int argc, char** argv) try {
  if (argc < 2) {
    std::fprintf(stderr,
                 "usage: colour_time MESH [--depths 10,11,12] [--rounds N] [--only plain|colour] "
                 "[--reader TEXTURE_READER]\n");
    return 2;
  }
  std::vector<int> depths{10, 11, 12};
  int rounds = 1;
  std::string only, reader = defaultTextureReaderPath();
  for (int i = 2; i < argc; ++i) {
    const std::string arg = argv[i];
    const bool hasValue = i + 1 < argc;
    if (arg == "--depths" && hasValue) {
      depths = parseDepths(argv[++i]);
    } else if (arg == "--rounds" && hasValue) {
      rounds = std::max(1, std::atoi(argv[++i]));
    } else if (arg == "--only" && hasValue) {
      only = argv[++i];
    } else if (arg == "--reader" && hasValue) {
      reader = argv[++i];
    } else if (i == 2 && arg.rfind("--", 0) != 0) {
      reader = arg;  // the older form: colour_time MESH TEXTURE_READER
    } else {
      throw Error(ErrorKind::Usage, "unknown argument " + arg);
    }
  }
  const WholeColouredMesh mesh = readWholeColouredMesh(argv[1]);
  const std::vector<Texture> textures = readTextures(mesh.textures, reader);
  std::printf(
      "| depth | voxels | coloured voxels | without colour, s | with colour, s | ratio | sums "
      "digest |\n|---:|---:|---:|---:|---:|---:|---|\n");
  for (int depth : depths) {
    const WorldTransform grid = fitGrid(mesh.bounds, depth, argv[1]);
    double plainTime = 1e300, colourTime = 1e300;
    uint64_t voxelCount = 0, colouredCount = 0, digest = 0;
    for (int round = 0; round < rounds; ++round) {
      if (only != "colour") {
        const double t0 = cpuSeconds();
        Voxelizer plain(grid, depth, VoxelMode::Conservative);
        plain.add(mesh.triangles);
        voxelCount = plain.finish().voxelCount();
        plainTime = std::min(plainTime, cpuSeconds() - t0);
      }
      if (only != "plain") {
        const double t0 = cpuSeconds();
        Voxelizer coloured(grid, depth, VoxelMode::Conservative);
        coloured.enableColour(textures);
        coloured.add(mesh.triangles, mesh.colours);
        voxelCount = coloured.finish().voxelCount();
        const std::vector<ColourSum> sums = coloured.takeColourSums();
        colourTime = std::min(colourTime, cpuSeconds() - t0);
        colouredCount = sums.size();
        digest = colourSumsDigest(sums);
      }
    }
    std::printf("| %d | %llu | %llu | %.3f | %.3f | %.2fx | %016llx |\n", depth,
                (unsigned long long)voxelCount, (unsigned long long)colouredCount,
                only == "colour" ? 0.0 : plainTime, only == "plain" ? 0.0 : colourTime,
                only.empty() ? colourTime / plainTime : 0.0, (unsigned long long)digest);
    std::fflush(stdout);
  }
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "colour_time: %s\n", e.what());
  return 1;
}
