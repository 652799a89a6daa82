#include "render/primary_rays.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <thread>

#include "core/parallel.h"

namespace svodag {

void tracePrimaryRays(const Tracer& tracer, const CameraRays& camera, const PrimaryRays& options,
                      PixelSink& sink, PrimaryStats* stats) {
  // Pixels go out in square tiles: neighbouring rays visit the same nodes,
  // which then stay in cache. Each tile's rays go out in beams of
  // kBeam x kBeam pixels that start where their pyramid stops being empty,
  // found on cubes about half a beam wide where the model is nearest (and,
  // with a cone, no smaller than any cube a cone stops at, so that a beam
  // never starts inside such a cube).
  constexpr int kTile = 16, kBeam = 8;
  static const std::array<RayHit, kBeam * kBeam> kMisses{};  // an empty beam's hits: none, no step
  const Box box = framingBox(tracer);
  const auto [nearT, farT] = distancesTo(box, camera.eye);
  const double pixelSlope = 2 * camera.tanHalfFov / camera.height;
  const double coneSlope = options.lodPixels * pixelSlope;
  // Cells no larger than the grid (larger ones gain nothing), which also
  // ends both loops for any eye, however far or infinite.
  const int64_t gridSize = int64_t{1} << tracer.depth();
  int64_t beamCell = 1;
  while (beamCell < gridSize && double(beamCell * 2) <= 0.5 * kBeam * pixelSlope * nearT)
    beamCell *= 2;
  while (beamCell < gridSize && !(double(beamCell) >= coneSlope * farT)) beamCell *= 2;
  const int tilesAcross = (camera.width + kTile - 1) / kTile;
  const int tiles = tilesAcross * ((camera.height + kTile - 1) / kTile);
  const int threads = threadCount(options.threads);
  std::atomic<int> nextTile{0};
  std::atomic<uint64_t> hits{0}, steps{0}, beams{0}, emptyBeams{0};
  auto work = [&](int worker) {
    uint64_t myHits = 0, mySteps = 0, myBeams = 0, myEmptyBeams = 0;
    for (int tile; (tile = nextTile.fetch_add(1)) < tiles;) {
      const int tx = tile % tilesAcross * kTile, ty = tile / tilesAcross * kTile;
      for (int by = ty; by < std::min(ty + kTile, camera.height); by += kBeam)
        for (int bx = tx; bx < std::min(tx + kTile, camera.width); bx += kBeam) {
          const int bx1 = std::min(bx + kBeam, camera.width),
                    by1 = std::min(by + kBeam, camera.height);
          double tStart = 0;
          if (options.beams) {
            // The pyramid through the beam's outer pixel edges: half a pixel
            // wider than its rays' centres on every side.
            const std::array<Vec3, 4> corners = {
                camera.directionAt(bx, by), camera.directionAt(bx1, by),
                camera.directionAt(bx1, by1), camera.directionAt(bx, by1)};
            tStart = tracer.beamStart(camera.eye, corners, beamCell);
            ++myBeams;
            myEmptyBeams += tStart == kNoLimit;
          }
          // The beam's rays traced together; an empty beam's all miss and
          // are not even set up.
          std::array<Vec3, kBeam * kBeam> directions;
          const size_t count = size_t(bx1 - bx) * size_t(by1 - by);
          camera.directions(bx, by, bx1, by1, directions.data());
          if (tStart == kNoLimit) {
            sink.beam(worker, bx, by, bx1, by1, std::span(directions.data(), count),
                      std::span(kMisses.data(), count));
            continue;
          }
          std::array<RayHit, kBeam * kBeam> found;
          const RayBatch rays(std::span(&camera.eye, 1), std::span(directions.data(), count));
          if (options.ranks)
            tracer.traceManyRanked(rays, kNoLimit, coneSlope, tStart,
                                   std::span(found.data(), count));
          else
            tracer.traceMany(rays, kNoLimit, coneSlope, tStart, std::span(found.data(), count));
          for (size_t i = 0; i < count; ++i) mySteps += found[i].steps, myHits += found[i].hit;
          sink.beam(worker, bx, by, bx1, by1, std::span(directions.data(), count),
                    std::span(found.data(), count));
        }
    }
    hits += myHits, steps += mySteps, beams += myBeams, emptyBeams += myEmptyBeams;
  };
  // The first exception a sink throws is rethrown once every thread has
  // stopped (the others stop taking tiles).
  onThreads(threads, [&](int worker) {
    try {
      work(worker);
    } catch (...) {
      nextTile = tiles;
      throw;
    }
  });
  if (stats) {
    stats->rays = uint64_t(camera.width) * uint64_t(camera.height);
    stats->hits = hits;
    stats->steps = steps;
    stats->beams = beams;
    stats->emptyBeams = emptyBeams;
  }
}

}  // namespace svodag
