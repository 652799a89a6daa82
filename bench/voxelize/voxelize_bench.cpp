// Throughput of conservative voxelization, side by side with OpenVDB's
// meshToVolume (unsigned distance field, narrow band of one voxel) on the same
// mesh and grid, in the same run. Prints a Markdown table.
//   voxelize_bench MESH... [--depths 12,13] [--repeat 3] [--no-peer]
//                  [--cubes 9,10,11,12] [--slivers 12,14,16,18] [--sliver-modes 12,14,16,18]
// --no-peer skips OpenVDB (for profiling svodag alone). --cubes and
// --slivers print the hard shapes' tables instead (docs/voxelize.md): a cube
// with its faces on grid planes beside the same cube turned by 0.01 rad, and
// a sliver along the grid's diagonal beside a normal triangle;
// --sliver-modes prints that sliver's work in every mode.
#include <openvdb/openvdb.h>
#include <openvdb/tools/MeshToVolume.h>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "bench/common/depth_list.h"
#include "formats/mesh/mesh.h"
#include "pipeline/voxelize.h"
#include "tests/support/meshes.h"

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

struct Run {
  uint64_t voxels = 0;
  VoxelizeStats stats;
  double seconds = 0;
};

// One thread, the grid fitted to the mesh's bounds as in a build; the best
// of `repeat` in CPU seconds, which a loaded machine disturbs less than wall time.
Run voxelizeAlone(const TriangleMesh& mesh, int depth, int repeat,
                  VoxelMode mode = VoxelMode::Conservative, Fill fill = Fill::Surface) {
  const WorldTransform transform = fitGrid(meshBounds(mesh, "shape"), depth, "shape");
  Run run;
  run.seconds = 1e300;
  for (int i = 0; i < repeat; ++i) {
    const std::clock_t start = std::clock();
    run.voxels = voxelizeMesh(mesh, transform, depth, mode, fill, &run.stats, 1).voxelCount();
    run.seconds = std::min(run.seconds, double(std::clock() - start) / CLOCKS_PER_SEC);
  }
  return run;
}

TriangleMesh turned(TriangleMesh mesh, double radians) {
  const double c = std::cos(radians), s = std::sin(radians);
  for (auto& v : mesh.vertices) {  // about z, then about x: no face stays on a grid plane
    const double x = c * v[0] - s * v[1], y = s * v[0] + c * v[1];
    v = {x, c * y - s * v[2], s * y + c * v[2]};
  }
  return mesh;
}

void cubeRows(const std::vector<int>& depths, int repeat) {
  const TriangleMesh cube = svodag::testing::box({0, 0, 0}, {1, 1, 1});
  const TriangleMesh tilted = turned(cube, 0.01);
  std::printf(
      "| depth | axis-aligned voxels | exact of candidates | axis-aligned, s | turned voxels | "
      "exact of candidates "
      "| turned, s | axis-aligned / turned |\n|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  for (int depth : depths) {
    const Run flat = voxelizeAlone(cube, depth, repeat),
              turn = voxelizeAlone(tilted, depth, repeat);
    std::printf("| %d | %llu | %llu of %llu | %.3f | %llu | %llu of %llu | %.3f | %.2f× |\n", depth,
                (unsigned long long)flat.voxels, (unsigned long long)flat.stats.exactTests,
                (unsigned long long)flat.stats.candidatePairs, flat.seconds,
                (unsigned long long)turn.voxels, (unsigned long long)turn.stats.exactTests,
                (unsigned long long)turn.stats.candidatePairs, turn.seconds,
                flat.seconds / turn.seconds);
    std::fflush(stdout);
  }
}

void sliverRows(const std::vector<int>& depths, int repeat) {
  // The grid's diagonal with a third vertex 1e-11 off its middle: the normal
  // is rounding noise. The normal triangle shares the long edge (whose ties
  // on the lattice's corners both send to the oracle) and is about two voxels
  // wide, so it has about as many voxels.
  const TriangleMesh sliver{{{0, 0, 0}, {1, 1, 1}, {0.5, 0.5, 0.5 + 1e-11}}, {{0, 1, 2}}};
  std::printf(
      "| depth | sliver voxels | candidates | exact | sliver, s | candidates / voxel | normal "
      "voxels | candidates "
      "| exact | normal, s | ns per voxel: sliver, normal "
      "|\n|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  for (int depth : depths) {
    const double voxel = std::ldexp(1.0, -depth);
    const TriangleMesh normal{
        {{0, 0, 0}, {1, 1, 1}, {0.5 + 0.31 * voxel, 0.5 - 1.73 * voxel, 0.5 + 1.91 * voxel}},
        {{0, 1, 2}}};
    const Run thin = voxelizeAlone(sliver, depth, repeat),
              wide = voxelizeAlone(normal, depth, repeat);
    std::printf(
        "| %d | %llu | %llu | %llu | %.3f | %.2f | %llu | %llu | %llu | %.3f | %.0f, %.0f |\n",
        depth, (unsigned long long)thin.voxels, (unsigned long long)thin.stats.candidatePairs,
        (unsigned long long)thin.stats.exactTests, thin.seconds,
        double(thin.stats.candidatePairs) / double(thin.voxels), (unsigned long long)wide.voxels,
        (unsigned long long)wide.stats.candidatePairs, (unsigned long long)wide.stats.exactTests,
        wide.seconds, thin.seconds / double(thin.voxels) * 1e9,
        wide.seconds / double(wide.voxels) * 1e9);
    std::fflush(stdout);
  }
}

void sliverModeRows(const std::vector<int>& depths, int repeat) {
  // The diagonal sliver in every mode. Solid fill takes it 1e-11 off the
  // middle along x instead: along z its projection onto (x, y) has no area,
  // and no ray along z is tested at all. A lone triangle is open, so solid
  // fill sets no voxel; its work is the rays it tests.
  const TriangleMesh alongZ{{{0, 0, 0}, {1, 1, 1}, {0.5, 0.5, 0.5 + 1e-11}}, {{0, 1, 2}}};
  const TriangleMesh alongX{{{0, 0, 0}, {1, 1, 1}, {0.5 + 1e-11, 0.5, 0.5}}, {{0, 1, 2}}};
  const struct {
    const char* name;
    VoxelMode mode;
    Fill fill;
    const TriangleMesh* mesh;
  } modes[] = {{"conservative", VoxelMode::Conservative, Fill::Surface, &alongZ},
               {"thin", VoxelMode::Thin, Fill::Surface, &alongZ},
               {"sample", VoxelMode::Sample, Fill::Surface, &alongZ},
               {"solid (off along x)", VoxelMode::Conservative, Fill::Solid, &alongX},
               {"exact", VoxelMode::Exact, Fill::Surface, &alongZ}};
  std::printf(
      "| mode | depth | voxels | candidates | exact | candidates / touched voxel | s | ns per "
      "touched voxel |\n"
      "|---|---:|---:|---:|---:|---:|---:|---:|\n");
  for (const auto& m : modes)
    for (int depth : depths) {
      // The voxels the triangle touches (conservative's): the yardstick for every mode's work.
      const uint64_t touched = voxelizeAlone(*m.mesh, depth, 1).voxels;
      const Run run = voxelizeAlone(*m.mesh, depth, repeat, m.mode, m.fill);
      std::printf("| %s | %d | %llu | %llu | %llu | %.2f | %.3f | %.0f |\n", m.name, depth,
                  (unsigned long long)run.voxels, (unsigned long long)run.stats.candidatePairs,
                  (unsigned long long)run.stats.exactTests,
                  double(run.stats.candidatePairs) / double(touched), run.seconds,
                  run.seconds / double(touched) * 1e9);
      std::fflush(stdout);
    }
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> meshes;
  std::vector<int> depths{12, 13};
  int repeat = 3;
  bool peer = true;
  std::vector<int> cubeDepths, sliverDepths, sliverModeDepths;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--depths" && i + 1 < argc) {
      depths = bench::parseDepthList(argv[++i]);
    } else if (arg == "--repeat" && i + 1 < argc) {
      repeat = std::stoi(argv[++i]);
    } else if (arg == "--no-peer") {
      peer = false;
    } else if (arg == "--cubes" && i + 1 < argc) {
      cubeDepths = bench::parseDepthList(argv[++i]);
    } else if (arg == "--slivers" && i + 1 < argc) {
      sliverDepths = bench::parseDepthList(argv[++i]);
    } else if (arg == "--sliver-modes" && i + 1 < argc) {
      sliverModeDepths = bench::parseDepthList(argv[++i]);
    } else {
      meshes.push_back(arg);
    }
  }
  if (!cubeDepths.empty() || !sliverDepths.empty() || !sliverModeDepths.empty()) {
    if (!cubeDepths.empty()) cubeRows(cubeDepths, repeat);
    if (!cubeDepths.empty() && !sliverDepths.empty()) std::printf("\n");
    if (!sliverDepths.empty()) sliverRows(sliverDepths, repeat);
    if (!sliverModeDepths.empty()) sliverModeRows(sliverModeDepths, repeat);
    return 0;
  }
  openvdb::initialize();
  std::printf(
      "| scan | depth | triangles | svodag voxels | svodag 1 thread, s | svodag 2 threads, s | "
      "svodag voxels/s (2 threads) "
      "| exact fallbacks | OpenVDB meshToVolume, s | OpenVDB active voxels | OpenVDB / svodag (2 "
      "threads) |\n");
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
      const double one = bestOf(repeat, [&] {
        voxels =
            voxelizeMesh(mesh, transform, depth, VoxelMode::Conservative, Fill::Surface, &stats, 1)
                .voxelCount();
      });
      const double two = bestOf(repeat, [&] {
        voxels =
            voxelizeMesh(mesh, transform, depth, VoxelMode::Conservative, Fill::Surface, &stats, 2)
                .voxelCount();
      });
      // OpenVDB runs in a child process with a memory cap: at 8192^3 its
      // narrow band needs more than this machine has, and the table says so.
      const auto identity = openvdb::math::Transform::createLinearTransform(1.0);
      struct {
        double seconds;
        uint64_t active;
      } vdb{-1, 0};
      int channel[2];
      if (pipe(channel) != 0) return 1;
      const pid_t child = peer ? fork() : -1;
      if (child == 0) {
        close(channel[0]);
        const rlimit cap{kOpenVdbMemoryCap, kOpenVdbMemoryCap};
        setrlimit(RLIMIT_AS, &cap);
        try {
          vdb.seconds = bestOf(1, [&] {  // 20x slower than svodag: one run is enough
            auto grid = openvdb::tools::meshToUnsignedDistanceField<openvdb::FloatGrid>(
                *identity, points, triangles, {}, 1.0f);
            vdb.active = grid->activeVoxelCount();
          });
        } catch (...) {
          vdb.seconds = -1;
        }
        if (write(channel[1], &vdb, sizeof vdb) != sizeof vdb) _exit(1);
        _exit(0);
      }
      close(channel[1]);
      if (read(channel[0], &vdb, sizeof vdb) != sizeof vdb)
        vdb.seconds = -1;  // killed: out of memory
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
        std::snprintf(vdbTime, sizeof vdbTime, "out of memory (> %llu GiB)",
                      (unsigned long long)(kOpenVdbMemoryCap >> 30));
        std::snprintf(vdbActive, sizeof vdbActive, "—");
        std::snprintf(ratio, sizeof ratio, "—");
      }
      std::printf("| %s | %d | %zu | %llu | %.3f | %.3f | %.1f M | %llu of %llu | %s | %s | %s |\n",
                  std::filesystem::path(path).stem().c_str(), depth, mesh.triangles.size(),
                  (unsigned long long)voxels, one, two, double(voxels) / two / 1e6,
                  (unsigned long long)stats.exactTests, (unsigned long long)stats.candidatePairs,
                  vdbTime, vdbActive, ratio);
      std::fflush(stdout);
    }
  }
  return 0;
}
