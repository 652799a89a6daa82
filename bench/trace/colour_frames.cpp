// Coloured frames: the processor time of a frame of primary rays shaded
// with each hit's colour and of the same frame without colours, one thread,
// the least of --turns, the files and the two frames in turns
// (docs/tracing.md, "Colour from the walk's path"); then, in one process,
// the primary rays and each hit's colour (no shading), the ranks from the
// walks' paths against colourAt's walk from the root, in turns.
//   colour_frames FILE.svdag... [--size 1024] [--turns 7]
// (The frames' table is the public API of before the ranks: at 4fff80d
// this file built against main's library for the A/B of the docs.)
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "bench/common/shadow_frame.h"
#include "formats/svdag.h"
#include "render/camera.h"
#include "render/compact_trace.h"
#include "render/primary_rays.h"
#include "render/render.h"

using namespace svodag;

int main(int argc, char** argv) try {
  std::vector<std::string> paths;
  int size = 1024, turns = 7;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if ((arg == "--size" || arg == "--turns") && i + 1 < argc)
      (arg == "--size" ? size : turns) = std::stoi(argv[++i]);
    else
      paths.push_back(arg);
  }
  if (paths.empty()) {
    std::fprintf(stderr, "usage: colour_frames FILE.svdag... [--size 1024] [--turns 7]\n");
    return 2;
  }
  struct Entry {
    std::unique_ptr<SvdagFile> file;
    std::unique_ptr<Tracer> tracer;
    double coloured = 1e30, plain = 1e30, fromPath = 1e30, fromRoot = 1e30;
    uint64_t hits = 0;
  };
  std::vector<Entry> entries;
  for (const std::string& path : paths) {
    Entry e;
    e.file = std::make_unique<SvdagFile>(SvdagFile::open(path, false));  // compact: in place
    if (!e.file->contents().colour) throw Error(ErrorKind::Usage, path + " has no colour");
    e.tracer = makeFileTracer(e.file->contents());
    entries.push_back(std::move(e));
  }
  for (int turn = 0; turn < turns; ++turn)
    for (Entry& e : entries)
      for (const bool colours : {true, false}) {
        Scene scene;
        scene.width = scene.height = size;
        scene.threads = 1;
        scene.effects.colours = colours;
        RenderStats stats;
        const double start = bench::cpuSeconds();
        render(*e.tracer, e.file->contents().transform, scene, &stats);
        const double seconds = bench::cpuSeconds() - start;
        double& best = colours ? e.coloured : e.plain;
        if (seconds < best) best = seconds;
        e.hits = stats.hits;
      }
  // The colours of the primary hits, as the shader asks for them.
  struct Colours final : PixelSink {
    explicit Colours(const Tracer& t) : tracer(t) {}
    const Tracer& tracer;
    double sum = 0;
    void beam(int, int, int, int, int, std::span<const Vec3>,
              std::span<const RayHit> hits) override {
      for (const RayHit& h : hits)
        if (h.hit)
          if (const auto c = tracer.colourAt(h)) sum += (*c)[0];
    }
  };
  for (int turn = 0; turn < turns; ++turn)
    for (Entry& e : entries)
      for (const bool ranks : {true, false}) {
        Scene scene;
        scene.width = scene.height = size;
        const CameraRays camera =
            cameraRays(scene, e.file->contents().transform, framingBox(*e.tracer));
        Colours sink(*e.tracer);
        const double start = bench::cpuSeconds();
        tracePrimaryRays(*e.tracer, camera, {0, true, 1, ranks}, sink);
        const double seconds = bench::cpuSeconds() - start;
        double& best = ranks ? e.fromPath : e.fromRoot;
        if (seconds < best) best = seconds;
      }
  std::printf("| file | hits | frame with colours | without | colours cost | per hit |\n");
  std::printf("|---|---:|---:|---:|---:|---:|\n");
  for (size_t i = 0; i < entries.size(); ++i) {
    const Entry& e = entries[i];
    std::printf("| %s | %llu | %.0f ms | %.0f ms | %.0f ms | %.0f ns |\n", paths[i].c_str(),
                static_cast<unsigned long long>(e.hits), e.coloured * 1e3, e.plain * 1e3,
                (e.coloured - e.plain) * 1e3,
                (e.coloured - e.plain) * 1e9 / double(std::max<uint64_t>(1, e.hits)));
  }
  std::printf(
      "\n| file | primary rays and colours: ranks from the walks' paths | from the root "
      "| path ÷ root |\n|---|---:|---:|---:|\n");
  for (size_t i = 0; i < entries.size(); ++i) {
    const Entry& e = entries[i];
    std::printf("| %s | %.0f ms | %.0f ms | %.2f |\n", paths[i].c_str(), e.fromPath * 1e3,
                e.fromRoot * 1e3, e.fromPath / e.fromRoot);
  }
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "colour_frames: %s\n", e.what());
  return 1;
}
