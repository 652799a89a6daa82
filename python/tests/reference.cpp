// What the Python module computes, computed by the C++ library directly, for
// the package's tests and bench/python/run.sh:
//   svodag_python_reference trace FILE RAYS OUT    traceRay for each ray
//   svodag_python_reference time-trace FILE RAYS T rays on T threads, Mrays/s
//   svodag_python_reference time-voxels FILE       decodeDag and the (x, y, z) rows, voxels/s
//   svodag_python_reference colours FILE LEVEL OUT ColourAttribute::levelColours, r g b bytes
// (a compact file: traced in place, makeFileTracer; decoded by decodeCompactDag)
// RAYS: float64 rows of world origin x y z and direction x y z. OUT: the
// distances (float64, inf on a miss), hits (uint8), voxels (3 int32, -1 on
// a miss) and normals (3 int8), one array after the other.
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <limits>
#include <thread>
#include <vector>

#include "core/dag.h"
#include "core/error.h"
#include "core/parallel.h"
#include "formats/colour_attribute.h"
#include "formats/compact_walk.h"
#include "formats/svdag.h"
#include "render/compact_trace.h"
#include "render/trace.h"

using namespace svodag;

namespace {

struct Rays {
  std::vector<std::array<double, 3>> origins, directions;
};

Rays readRays(const std::string& path, const WorldTransform& t) {
  std::ifstream in(path, std::ios::binary);
  std::vector<double> row(6);
  Rays rays;
  while (in.read(reinterpret_cast<char*>(row.data()), 48)) {
    std::array<double, 3> o, d;
    for (int a = 0; a < 3; ++a)
      o[a] = (row[a] - t.origin[a]) / t.voxelSize, d[a] = row[3 + a] / t.voxelSize;
    rays.origins.push_back(o);
    rays.directions.push_back(d);
  }
  return rays;
}

template <class T>
void writeArray(std::ofstream& out, const std::vector<T>& v) {
  out.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(T)));
}

double secondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

int main(int argc, char** argv) try {
  const std::string command = argc > 2 ? argv[1] : "";
  // `trace` takes the plain DAG (traceRay); the timings take a compact
  // file's levels in place, as the module does.
  const SvdagFile file = SvdagFile::open(argc > 2 ? argv[2] : "", command == "trace");
  const DagView& dag = file.contents().dag;
  const auto& compact = file.contents().compactLevels;
  if (command == "trace" && argc == 5) {
    const Rays rays = readRays(argv[3], file.contents().transform);
    const size_t n = rays.origins.size();
    std::vector<double> distance(n);
    std::vector<uint8_t> hit(n);
    std::vector<int32_t> voxel(3 * n);
    std::vector<int8_t> normal(3 * n);
    for (size_t i = 0; i < n; ++i) {
      const RayHit h = traceRay(dag, rays.origins[i], rays.directions[i]);
      hit[i] = h.hit;
      distance[i] = h.hit ? h.t : std::numeric_limits<double>::infinity();
      for (int a = 0; a < 3; ++a) {
        voxel[3 * i + a] = h.hit ? int32_t(h.voxel[a]) : -1;
        normal[3 * i + a] = h.hit && a == h.axis ? int8_t(h.normalSign) : 0;
      }
    }
    std::ofstream out(argv[4], std::ios::binary);
    writeArray(out, distance), writeArray(out, hit), writeArray(out, voxel),
        writeArray(out, normal);
    return out ? 0 : 5;
  }
  if (command == "time-trace" && argc == 5) {
    const Rays rays = readRays(argv[3], file.contents().transform);
    const size_t n = rays.origins.size();
    const auto tracer = makeFileTracer(file.contents());
    const auto start = std::chrono::steady_clock::now();
    std::atomic<size_t> next{0}, hits{0};
    constexpr size_t kBatch = 64;  // as the module's raycast
    onThreads(std::stoi(argv[4]), [&](int) {
      std::vector<RayHit> out(kBatch);
      for (size_t begin; (begin = next.fetch_add(kBatch)) < n;) {
        const size_t count = std::min(kBatch, n - begin);
        tracer->traceMany(RayBatch({&rays.origins[begin], count}, {&rays.directions[begin], count}),
                          kNoLimit, 0, 0, {out.data(), count});
        for (size_t k = 0; k < count; ++k) hits += out[k].hit;
      }
    });
    const double seconds = secondsSince(start);
    std::printf("rays %zu hits %zu seconds %.4f mrays_per_s %.3f\n", n, size_t(hits), seconds,
                n / seconds / 1e6);
    return 0;
  }
  if (command == "time-voxels" && argc == 3) {
    const auto start = std::chrono::steady_clock::now();
    const VoxelSet set = compact.empty() ? decodeDag(dag) : decodeCompactDag(dag.depth, compact);
    std::vector<int32_t> xyz;
    xyz.reserve(3 * set.voxelCount());
    for (const Brick& b : set.bricks)
      for (uint64_t m = b.mask; m != 0; m &= m - 1) {
        const VoxelCoord c = mortonDecode(b.key << 6 | uint64_t(__builtin_ctzll(m)));
        xyz.push_back(int32_t(c.x)), xyz.push_back(int32_t(c.y)), xyz.push_back(int32_t(c.z));
      }
    const double seconds = secondsSince(start);
    std::printf("voxels %zu seconds %.4f voxels_per_s %.4g\n", xyz.size() / 3, seconds,
                xyz.size() / 3 / seconds);
    return 0;
  }
  if (command == "colours" && argc == 5 && file.contents().colour) {
    const std::vector<Srgb8> rgb = file.contents().colour->levelColours(std::stoi(argv[3]));
    std::ofstream out(argv[4], std::ios::binary);
    writeArray(out, rgb);
    return out ? 0 : 5;
  }
  std::cerr << "usage: svodag_python_reference trace FILE RAYS OUT | time-trace FILE RAYS THREADS "
               "| time-voxels FILE | colours FILE LEVEL OUT (a colour file)\n";
  return 2;
} catch (const std::exception& e) {
  std::cerr << "svodag_python_reference: " << e.what() << "\n";
  return 1;
}
