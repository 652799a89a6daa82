// Mrays/s of the plain DAG and of the compact encodings, each traced in
// place, same camera and effects as docs/tracing.md, in the same run.
//   compact_trace_bench SCAN... --depths 12,14 [--cache DIR] [--size 1024] [--threads 1] [--turns
//   5]
// Rates are rays per second of processor time (the best of `turns` frames
// each, the encodings in turns); shadow rays: what they add to the frame.
// Prints a Markdown table (docs/compact.md, "Tracing in place").
#include <time.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "bench/common/depth_list.h"
#include "core/symmetry.h"
#include "formats/compact.h"
#include "formats/svdag.h"
#include "pipeline/build.h"
#include "render/compact_trace.h"
#include "render/render.h"

namespace svodag::bench {
namespace {

struct Options {
  std::vector<std::string> scans;
  std::vector<int> depths{12};
  std::string cache = "/tmp/svodag-compact-trace-bench";
  int size = 1024, threads = 1, turns = 5;
};

// The camera and sun of bench/trace (sceneWith there).
Scene sceneOf(const Options& o, bool shadows) {
  Scene scene;
  scene.width = scene.height = o.size;
  scene.threads = o.threads;
  if (shadows)
    scene.effects.shadowSun = Vec3{0.3, 1.0, 0.2}, scene.effects.light = *scene.effects.shadowSun;
  return scene;
}

// The process's processor time: on a shared, loaded machine it counts the
// frame's own work, where the wall clock also counts the other processes'.
double cpuSeconds() {
  timespec t{};
  ::clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

struct Entry {
  std::string label;
  std::unique_ptr<SvdagFile> file;
  std::unique_ptr<Tracer> tracer;
  double shading = INFINITY, shadows = INFINITY;  // best frame seconds
  RenderStats shadingStats, shadowStats;
  Image picture;
};

int run(const Options& o) {
  std::filesystem::create_directories(o.cache);
  std::printf(
      "| scan | grid | encoding | bytes traced | primary Mrays/cpu-s | shadow Mrays/cpu-s | "
      "primary ÷ plain | shadow ÷ plain | steps/ray |\n");
  std::printf("|---|---|---|---:|---:|---:|---:|---:|---:|\n");
  for (const std::string& scan : o.scans) {
    const std::string name = std::filesystem::path(scan).stem().string();
    for (int depth : o.depths) {
      const std::string base = o.cache + "/" + name + "-d" + std::to_string(depth);
      if (!std::filesystem::exists(base + ".svdag")) {
        BuildOptions build;
        build.inputs = {scan};
        build.output = base + ".svdag";
        build.depth = depth;
        build.threads = o.threads;
        svodag::build(build);
      }
      std::vector<Entry> entries(3);
      entries[0].label = "plain DAG";
      entries[0].file = std::make_unique<SvdagFile>(SvdagFile::open(base + ".svdag"));
      const SvdagContents& plain = entries[0].file->contents();
      const SymmetryGroup groups[] = {SymmetryGroup::Reflections, SymmetryGroup::Full};
      for (int g = 0; g < 2; ++g) {
        const std::string path = base + "-" + compactEncodingKey(groups[g]) + ".svdag";
        if (!std::filesystem::exists(path))
          writeCompactSvdag(path, plain.dag, groups[g], plain.transform, plain.metadataJson);
        entries[size_t(g + 1)].label = compactEncodingName(groups[g]);
        entries[size_t(g + 1)].file = std::make_unique<SvdagFile>(SvdagFile::open(path, false));
      }
      for (Entry& e : entries) e.tracer = makeFileTracer(e.file->contents());
      // In turns, best of `turns`: a burst of load slows one turn of each, not all of one.
      for (int turn = 0; turn < o.turns; ++turn)
        for (Entry& e : entries) {
          RenderStats a, b;
          double start = cpuSeconds();
          render(*e.tracer, e.file->contents().transform, sceneOf(o, false), &a);
          if (const double s = cpuSeconds() - start; s < e.shading)
            e.shading = s, e.shadingStats = a;
          start = cpuSeconds();
          Image shadowed = render(*e.tracer, e.file->contents().transform, sceneOf(o, true), &b);
          if (const double s = cpuSeconds() - start; s < e.shadows)
            e.shadows = s, e.shadowStats = b;
          if (turn == 0) e.picture = std::move(shadowed);
        }
      const double plainPrimary =
          double(entries[0].shadingStats.primaryRays) / entries[0].shading / 1e6;
      const double plainShadow = double(entries[0].shadowStats.shadowRays) /
                                 std::max(1e-9, entries[0].shadows - entries[0].shading) / 1e6;
      for (const Entry& e : entries) {
        const double primary = double(e.shadingStats.primaryRays) / e.shading / 1e6;
        const double shadow =
            double(e.shadowStats.shadowRays) / std::max(1e-9, e.shadows - e.shading) / 1e6;
        const bool same =
            e.picture.rgb == entries[0].picture.rgb && e.picture.depth == entries[0].picture.depth;
        std::printf(
            "| %s | %d³ | %s%s | %.1f MB | %.1f | %.1f | %.2f | %.2f | %.2f |\n", name.c_str(),
            1 << depth, e.label.c_str(), same ? "" : " (PICTURE DIFFERS)",
            double(e.tracer->bytes()) / 1e6, primary, shadow, primary / plainPrimary,
            shadow / plainShadow,
            double(e.shadowStats.steps) / double(std::max<uint64_t>(1, e.shadowStats.rays())));
        std::fflush(stdout);
      }
    }
  }
  return 0;
}

}  // namespace
}  // namespace svodag::bench

int main(int argc, char** argv) {
  svodag::bench::Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "compact_trace_bench: %s needs a value\n", arg.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (arg == "--depths")
      o.depths = svodag::bench::parseDepthList(value());
    else if (arg == "--cache")
      o.cache = value();
    else if (arg == "--size")
      o.size = std::stoi(value());
    else if (arg == "--threads")
      o.threads = std::stoi(value());
    else if (arg == "--turns")
      o.turns = std::stoi(value());
    else
      o.scans.push_back(arg);
  }
  if (o.scans.empty()) {
    std::fprintf(stderr,
                 "usage: compact_trace_bench SCAN... --depths 12,14 [--cache DIR] [--size 1024] "
                 "[--threads 1] [--turns 5]\n");
    return 2;
  }
  try {
    return svodag::bench::run(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "compact_trace_bench: %s\n", e.what());
    return 1;
  }
}
