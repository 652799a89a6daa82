// Throughput of conservative voxelization, side by side with OpenVDB's
// meshToVolume (unsigned distance field, narrow band of one voxel) on the same
// mesh and grid, in the same run. Prints a Markdown table.
//   voxelize_bench MESH... [--depths 12,13] [--repeat 3] [--no-peer]
// --no-peer skips OpenVDB (for profiling svodag alone).
#include <openvdb/openvdb.h>
#include <openvdb/tools/MeshToVolume.h>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "bench/common/depth_list.h"
#include "formats/mesh/mesh.h"
#include "pipeline/voxelize.h"

using namespace svodag;

namespace {

constexpr rlim_t kOpenVdbMemoryCap = rlim_t{16} << 30;

double seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

template <class F>
double bestOf(int repeat, F&& f) {
  double best = 1e300;
  for (int i = 0; i < repeat; ++i) {
    const auto start = std::chrono::steady_clock::now();
    f();
    best = std::min(best, seconds(start));
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> meshes;
  std::vector<int> depths{12, 13};
  int repeat = 3;
  bool peer = true;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--depths" && i + 1 < argc) {
      depths = bench::parseDepthList(argv[++i]);
    } else if (arg == "--repeat" && i + 1 < argc) {
      repeat = std::stoi(argv[++i]);
    } else if (arg == "--no-peer") {
      peer = false;
    } else {
      meshes.push_back(arg);
    }
  }
  openvdb::initialize();
  std::printf("| scan | depth | triangles | svodag voxels | svodag 1 thread, s | svodag 2 threads, s | svodag voxels/s (2 threads) "
              "| exact fallbacks | OpenVDB meshToVolume, s | OpenVDB active voxels | OpenVDB / svodag (2 threads) |\n");
  std::printf("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  for (const std::string& path : meshes) {
    const TriangleMesh mesh = readMesh(path);
    const Bounds bounds = meshBounds(mesh, path);
    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> triangles;
    for (int depth : depths) {
      const WorldTransform transform = fitGrid(bounds, depth, path);
      // OpenVDB works in index space: the same voxel units as svodag's, with
      // its cell-centred convention (index i is our voxel i's centre).
      points.clear();
      for (const auto& v : mesh.vertices)
        points.emplace_back(float((v[0] - transform.origin[0]) / transform.voxelSize - 0.5),
                            float((v[1] - transform.origin[1]) / transform.voxelSize - 0.5),
                            float((v[2] - transform.origin[2]) / transform.voxelSize - 0.5));
      triangles.clear();
      for (const auto& t : mesh.triangles) triangles.emplace_back(t[0], t[1], t[2]);

      VoxelizeStats stats;
      uint64_t voxels = 0;
      const double one = bestOf(repeat, [&] { voxels = voxelizeMesh(mesh, transform, depth, VoxelMode::Conservative, Fill::Surface, &stats, 1).voxelCount(); });
      const double two = bestOf(repeat, [&] { voxels = voxelizeMesh(mesh, transform, depth, VoxelMode::Conservative, Fill::Surface, &stats, 2).voxelCount(); });
      // OpenVDB runs in a child process with a memory cap: at 8192^3 its
      // narrow band needs more than this machine has, and the table says so.
      const auto identity = openvdb::math::Transform::createLinearTransform(1.0);
      struct { double seconds; uint64_t active; } vdb{-1, 0};
      int channel[2];
      if (pipe(channel) != 0) return 1;
      const pid_t child = peer ? fork() : -1;
      if (child == 0) {
        close(channel[0]);
        const rlimit cap{kOpenVdbMemoryCap, kOpenVdbMemoryCap};
        setrlimit(RLIMIT_AS, &cap);
        try {
          vdb.seconds = bestOf(1, [&] {  // 20x slower than svodag: one run is enough
            auto grid = openvdb::tools::meshToUnsignedDistanceField<openvdb::FloatGrid>(*identity, points, triangles, {}, 1.0f);
            vdb.active = grid->activeVoxelCount();
          });
        } catch (...) {
          vdb.seconds = -1;
        }
        if (write(channel[1], &vdb, sizeof vdb) != sizeof vdb) _exit(1);
        _exit(0);
      }
      close(channel[1]);
      if (read(channel[0], &vdb, sizeof vdb) != sizeof vdb) vdb.seconds = -1;  // killed: out of memory
      close(channel[0]);
      if (child > 0) waitpid(child, nullptr, 0);
      char vdbTime[64], vdbActive[64], ratio[64];
      if (!peer) {
        std::snprintf(vdbTime, sizeof vdbTime, "not run");
        std::snprintf(vdbActive, sizeof vdbActive, "—");
        std::snprintf(ratio, sizeof ratio, "—");
      } else if (vdb.seconds >= 0) {
        std::snprintf(vdbTime, sizeof vdbTime, "%.3f", vdb.seconds);
        std::snprintf(vdbActive, sizeof vdbActive, "%llu", (unsigned long long)vdb.active);
        std::snprintf(ratio, sizeof ratio, "%.1f×", vdb.seconds / two);
      } else {
        std::snprintf(vdbTime, sizeof vdbTime, "out of memory (> %llu GiB)", (unsigned long long)(kOpenVdbMemoryCap >> 30));
        std::snprintf(vdbActive, sizeof vdbActive, "—");
        std::snprintf(ratio, sizeof ratio, "—");
      }
      std::printf("| %s | %d | %zu | %llu | %.3f | %.3f | %.1f M | %llu of %llu | %s | %s | %s |\n",
                  std::filesystem::path(path).stem().c_str(), depth, mesh.triangles.size(), (unsigned long long)voxels, one, two,
                  double(voxels) / two / 1e6, (unsigned long long)stats.exactTests, (unsigned long long)stats.candidatePairs, vdbTime,
                  vdbActive, ratio);
      std::fflush(stdout);
    }
  }
  return 0;
}
