// What accuracy costs in time: every voxelization mode against the exact
// oracle, per scan and depth. Prints one JSON object per line:
//   accuracy_bench MESH... [--depths 8,9,10,11,12,13] [--threads 2] [--sample-triangles 2000]
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "bench/common/depth_list.h"
#include "formats/mesh/mesh.h"
#include "pipeline/voxelize.h"

using namespace svodag;

namespace {

struct Difference {
  uint64_t missed = 0, extra = 0;
};

// Voxels of the reference the mode lacks, and voxels it has beyond the reference.
Difference compare(const VoxelSet& mode, const VoxelSet& reference) {
  Difference d;
  size_t i = 0, j = 0;
  while (i < mode.bricks.size() || j < reference.bricks.size()) {
    if (j == reference.bricks.size() ||
        (i < mode.bricks.size() && mode.bricks[i].key < reference.bricks[j].key)) {
      d.extra += std::popcount(mode.bricks[i++].mask);
    } else if (i == mode.bricks.size() || reference.bricks[j].key < mode.bricks[i].key) {
      d.missed += std::popcount(reference.bricks[j++].mask);
    } else {
      d.extra += std::popcount(mode.bricks[i].mask & ~reference.bricks[j].mask);
      d.missed += std::popcount(reference.bricks[j].mask & ~mode.bricks[i].mask);
      ++i, ++j;
    }
  }
  return d;
}

bool hasVoxel(const VoxelSet& set, int64_t x, int64_t y, int64_t z) {
  const int64_t n = int64_t{1} << set.depth;
  if (x < 0 || y < 0 || z < 0 || x >= n || y >= n || z >= n) return false;
  const uint64_t key = mortonEncode({uint32_t(x), uint32_t(y), uint32_t(z)});
  auto it = std::lower_bound(set.bricks.begin(), set.bricks.end(), brickKeyOfVoxel(key),
                             [](const Brick& b, uint64_t k) { return b.key < k; });
  return it != set.bricks.end() && it->key == brickKeyOfVoxel(key) &&
         (it->mask >> brickBitOfVoxel(key) & 1);
}

// Distance (voxel units) from p to the nearest set voxel, searched out to `limit`.
double distanceToSet(const VoxelSet& set, const Vec3& p, int limit) {
  const int64_t c[3] = {int64_t(std::floor(p[0])), int64_t(std::floor(p[1])),
                        int64_t(std::floor(p[2]))};
  double best = INFINITY;
  for (int r = 0; r <= limit; ++r) {
    if (best <= r - 1) break;  // nothing in a farther shell can be closer
    for (int64_t dx = -r; dx <= r; ++dx)
      for (int64_t dy = -r; dy <= r; ++dy)
        for (int64_t dz = -r; dz <= r; ++dz) {
          if (std::max({std::abs(dx), std::abs(dy), std::abs(dz)}) != r) continue;
          if (!hasVoxel(set, c[0] + dx, c[1] + dy, c[2] + dz)) continue;
          double d2 = 0;
          const int64_t cell[3] = {c[0] + dx, c[1] + dy, c[2] + dz};
          for (int a = 0; a < 3; ++a) {
            const double lo = double(cell[a]), hi = lo + 1;
            const double g = p[a] < lo ? lo - p[a] : p[a] > hi ? p[a] - hi : 0;
            d2 += g * g;
          }
          best = std::min(best, std::sqrt(d2));
        }
  }
  return best;
}

// The largest distance from points on the mesh (every quarter voxel on a
// random sample of triangles) to the nearest set voxel.
double largestDistance(const TriangleMesh& mesh, const WorldTransform& t, const VoxelSet& set,
                       size_t sampleTriangles) {
  std::mt19937_64 rng(1);
  double worst = 0;
  for (size_t s = 0; s < std::min(sampleTriangles, mesh.triangles.size()); ++s) {
    const auto& tri = mesh.triangles[rng() % mesh.triangles.size()];
    Vec3 v[3];
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a) v[k][a] = (mesh.vertices[tri[k]][a] - t.origin[a]) / t.voxelSize;
    double longest = 0;
    for (int k = 0; k < 3; ++k) {
      double l2 = 0;
      for (int a = 0; a < 3; ++a)
        l2 += (v[(k + 1) % 3][a] - v[k][a]) * (v[(k + 1) % 3][a] - v[k][a]);
      longest = std::max(longest, std::sqrt(l2));
    }
    const int steps = std::max(1, int(std::ceil(longest * 4)));
    for (int i = 0; i <= steps; ++i)
      for (int j = 0; i + j <= steps; ++j) {
        const double u = double(i) / steps, w = double(j) / steps;
        Vec3 p;
        for (int a = 0; a < 3; ++a)
          p[a] = v[0][a] + u * (v[1][a] - v[0][a]) + w * (v[2][a] - v[0][a]);
        worst = std::max(worst, distanceToSet(set, p, 4));
      }
  }
  return worst;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> meshes;
  std::vector<int> depths{8, 9, 10, 11, 12, 13};
  int threads = 2;
  size_t sampleTriangles = 2000;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--depths" && i + 1 < argc) {
      depths = bench::parseDepthList(argv[++i]);
    } else if (arg == "--threads" && i + 1 < argc) {
      threads = std::stoi(argv[++i]);
    } else if (arg == "--sample-triangles" && i + 1 < argc) {
      sampleTriangles = std::stoul(argv[++i]);
    } else {
      meshes.push_back(arg);
    }
  }
  for (const std::string& path : meshes) {
    const TriangleMesh mesh = readMesh(path);
    const Bounds bounds = meshBounds(mesh, path);
    for (int depth : depths) {
      const WorldTransform transform = fitGrid(bounds, depth, path);
      VoxelSet reference;
      for (VoxelMode mode :
           {VoxelMode::Exact, VoxelMode::Conservative, VoxelMode::Thin, VoxelMode::Sample}) {
        VoxelizeStats stats;
        const auto start = std::chrono::steady_clock::now();
        VoxelSet set = voxelizeMesh(mesh, transform, depth, mode, Fill::Surface, &stats, threads);
        const double seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (mode == VoxelMode::Exact) reference = set;
        const Difference d = compare(set, reference);
        const nlohmann::json row = {
            {"scan", std::filesystem::path(path).stem().string()},
            {"depth", depth},
            {"mode", modeName(mode)},
            {"seconds", seconds},
            {"threads", threads},
            {"voxels", set.voxelCount()},
            {"missed", d.missed},
            {"extra", d.extra},
            {"exact_tests", stats.exactTests},
            {"candidate_pairs", stats.candidatePairs},
            {"largest_distance_voxels", largestDistance(mesh, transform, set, sampleTriangles)},
            {"sample_triangles", std::min(sampleTriangles, mesh.triangles.size())}};
        std::printf("%s\n", row.dump().c_str());
        std::fflush(stdout);
      }
    }
  }
  return 0;
}
