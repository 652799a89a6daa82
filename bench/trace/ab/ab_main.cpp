// Same-process A/B of the encoded tracers: this tree's render/trace.cpp
// against an older commit's, on the same bytes and rays, taken in turns.
//   ab_encoded FILE.svdag [--size 512] [--rounds 7]
// Prints a Markdown table (Mrays/s from the best of the rounds of each slice
// of the frame) and fails unless
// both give the same hits and steps for every ray. Built by ab_encoded.sh.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "bench/trace/ab/ab.h"
#include "core/dag.h"
#include "formats/encodings.h"
#include "formats/svdag.h"

namespace {

// A pinhole camera in voxel units looking at the grid's centre from outside
// it, 35° azimuth and 20° elevation as bench/trace frames its pictures;
// rays in 8x8 blocks of pixels, each block one batch (as render's beams).
std::vector<std::array<double, 3>> cameraRays(int depth, int size, std::array<double, 3>& eye) {
  const double n = double(int64_t{1} << depth), pi = std::acos(-1.0);
  const double az = 35 * pi / 180, el = 20 * pi / 180, distance = 2.2 * n;
  const std::array<double, 3> centre{n / 2, n / 2, n / 2};
  const std::array<double, 3> back{std::cos(el) * std::sin(az), std::sin(el),
                                   std::cos(el) * std::cos(az)};
  for (int a = 0; a < 3; ++a) eye[a] = centre[a] + distance * back[a];
  const std::array<double, 3> right{std::cos(az), 0, -std::sin(az)};
  const std::array<double, 3> up{-std::sin(el) * std::sin(az), std::cos(el),
                                 -std::sin(el) * std::cos(az)};
  const double half = std::tan(15 * pi / 180);  // 30° field of view
  std::vector<std::array<double, 3>> rays;
  for (int by = 0; by < size; by += 8)
    for (int bx = 0; bx < size; bx += 8)
      for (int y = by; y < by + 8; ++y)
        for (int x = bx; x < bx + 8; ++x) {
          const double u = (2 * (x + 0.5) / size - 1) * half, v = (1 - 2 * (y + 0.5) / size) * half;
          std::array<double, 3> d;
          for (int a = 0; a < 3; ++a) d[a] = -back[a] + u * right[a] + v * up[a];
          rays.push_back(d);
        }
  return rays;
}

double seconds(const ab::Tracer& tracer, const std::array<double, 3>& eye,
               std::span<const std::array<double, 3>> rays, ab::Hit* hits) {
  const auto start = std::chrono::steady_clock::now();
  tracer.trace(eye, rays, 64, hits);
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2)
    return std::fprintf(stderr, "usage: ab_encoded FILE.svdag [--size N] [--rounds N]\n"), 2;
  int size = 512, rounds = 7;
  for (int i = 2; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--size")
      size = std::stoi(argv[i + 1]);
    else if (a == "--rounds")
      rounds = std::stoi(argv[i + 1]);
  }
  using namespace svodag;
  const SvdagFile file = SvdagFile::open(argv[1]);
  const DagView& dag = file.contents().dag;
  const Svo svo = svoOfDag(dag);
  std::array<double, 3> eye;
  const std::vector<std::array<double, 3>> rays = cameraRays(dag.depth, size, eye);
  std::printf(
      "| encoding | bytes | old Mrays/s | new Mrays/s | new ÷ old | hits "
      "|\n|---|---|---|---|---|---|\n");
  bool same = true;
  for (Encoding e : kAllEncodings) {
    const std::vector<uint8_t> bytes = e == Encoding::PointerSvo        ? encodePointerSvo(svo)
                                       : e == Encoding::MaskPointerSvo  ? encodeMaskPointerSvo(svo)
                                       : e == Encoding::BreadthFirstSvo ? encodeBreadthFirstSvo(svo)
                                                                        : encodeMaskPointerDag(dag);
    const auto oldTracer = ab::makeOld(int(e), bytes, dag.depth),
               newTracer = ab::makeNew(int(e), bytes, dag.depth);
    std::vector<ab::Hit> oldHits(rays.size()), newHits(rays.size());
    // The frame in slices of 64 batches; each slice traced by both in
    // turns, the first of each pair alternating, and its best time kept: a
    // burst of load on a shared machine then costs one slice a turn, not a
    // frame, and neither tracer always runs on the other's warm caches.
    double oldBest = 0, newBest = 0;
    constexpr size_t kSlice = 64 * 64;
    for (size_t at = 0; at < rays.size(); at += kSlice) {
      const std::span<const std::array<double, 3>> slice =
          std::span(rays).subspan(at, std::min(kSlice, rays.size() - at));
      double oldSlice = INFINITY, newSlice = INFINITY;
      for (int r = 0; r < rounds; ++r)
        for (int turn = 0; turn < 2; ++turn) {
          if ((r + turn) % 2 == 0)
            oldSlice = std::min(oldSlice, seconds(*oldTracer, eye, slice, oldHits.data() + at));
          else
            newSlice = std::min(newSlice, seconds(*newTracer, eye, slice, newHits.data() + at));
        }
      oldBest += oldSlice;
      newBest += newSlice;
    }
    same = same && oldHits == newHits;
    const double rate = double(rays.size()) / 1e6;
    const auto hits =
        std::count_if(newHits.begin(), newHits.end(), [](const ab::Hit& h) { return h.hit; });
    std::printf("| %s | %.1f MB | %.2f | %.2f | %.3f | %ld%s |\n", encodingName(e).c_str(),
                double(bytes.size()) / 1e6, rate / oldBest, rate / newBest, oldBest / newBest,
                long(hits), oldHits == newHits ? "" : " (DIFFER)");
  }
  if (!same) std::fprintf(stderr, "ab_encoded: the old and the new tracer gave different hits\n");
  return same ? 0 : 1;
}
