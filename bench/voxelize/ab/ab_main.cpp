// Same-process A/B of the voxelizer: this tree's pipeline/voxelize.cpp
// against an older commit's, on the same triangles and grid, on one thread,
// old and new in turns (the order swapped each round).
//   voxelize_ab MESH... [--depths 10,11,12] [--modes conservative,thin,...] [--rounds 5]
// Prints a Markdown table of the best CPU seconds of the calling thread
// (CLOCK_THREAD_CPUTIME_ID) of each side, and fails unless both set the same
// voxels in every case. Built by bench/voxelize/ab.sh.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>

#include "bench/common/depth_list.h"
#include "bench/voxelize/ab/ab.h"
#include "formats/mesh/mesh.h"
#include "pipeline/voxelize.h"

int main(int argc, char** argv) {
  std::vector<std::string> meshes;
  std::vector<int> depths{10, 11, 12};
  std::vector<ab::Mode> modes{ab::Conservative, ab::Thin, ab::Sample, ab::Exact, ab::Solid};
  int rounds = 5;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--depths" && i + 1 < argc) {
      depths = svodag::bench::parseDepthList(argv[++i]);
    } else if (arg == "--rounds" && i + 1 < argc) {
      rounds = std::stoi(argv[++i]);
    } else if (arg == "--modes" && i + 1 < argc) {
      modes.clear();
      std::string list = argv[++i];
      for (size_t at = 0; at <= list.size();) {
        const size_t end = std::min(list.find(',', at), list.size());
        const std::string name = list.substr(at, end - at);
        const auto* found = std::find(ab::kModeNames, ab::kModeNames + ab::kModes, name);
        if (found == ab::kModeNames + ab::kModes) {
          std::fprintf(stderr, "--modes: no mode %s\n", name.c_str());
          return 2;
        }
        modes.push_back(ab::Mode(found - ab::kModeNames));
        at = end + 1;
      }
    } else {
      meshes.push_back(arg);
    }
  }
  std::printf(
      "| mesh | depth | mode | voxels | old, s | new, s | new / old |\n"
      "|---|---:|---|---:|---:|---:|---:|\n");
  bool same = true;
  for (const std::string& path : meshes) {
    const svodag::TriangleMesh read = svodag::readMesh(path);
    ab::Mesh mesh{read.vertices, read.triangles, {}, 0};
    for (int depth : depths) {
      const svodag::WorldTransform grid =
          svodag::fitGrid(svodag::meshBounds(read, path), depth, path);
      mesh.origin = grid.origin;
      mesh.voxelSize = grid.voxelSize;
      for (ab::Mode mode : modes) {
        double best[2] = {1e300, 1e300};
        ab::Run last[2];
        for (int round = 0; round < rounds; ++round)
          for (int turn = 0; turn < 2; ++turn) {
            const int side = (round + turn) % 2;  // old first in even rounds, new first in odd
            last[side] =
                side == 0 ? ab::voxelizeOld(mesh, depth, mode) : ab::voxelizeNew(mesh, depth, mode);
            best[side] = std::min(best[side], last[side].cpuSeconds);
          }
        if (last[0].voxels != last[1].voxels || last[0].hash != last[1].hash) {
          std::fprintf(stderr, "%s depth %d %s: old and new set different voxels\n", path.c_str(),
                       depth, ab::kModeNames[mode]);
          same = false;
        }
        std::printf("| %s | %d | %s | %llu | %.3f | %.3f | %.3f |\n",
                    std::filesystem::path(path).stem().c_str(), depth, ab::kModeNames[mode],
                    (unsigned long long)last[1].voxels, best[0], best[1], best[1] / best[0]);
        std::fflush(stdout);
      }
    }
  }
  return same ? 0 : 1;
}
