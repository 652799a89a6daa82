// Primary and shadow Mrays/s of the DAG in place and in the tracing layout,
// as trace_bench's first table takes them (the shading-only frame; what
// shadows add to it; the shadow rays alone, bench/common/shadow_frame.h),
// best of 9 turns, in wall time and in the process's CPU time, with 2
// decimals: for an A/B of two builds on a loaded machine, where CPU time
// moves less than wall time. Built against a tree's libraries:
//   g++ -std=c++20 -O2 -Wno-psabi -I$TREE bench/trace/ab_rates.cpp -o ab_rates \
//     -L$TREE/build/render -L$TREE/build/formats -L$TREE/build/core \
//     -lsvodag_render -lsvodag_formats -lsvodag_core \
//     -Wl,-rpath,$TREE/build/render:$TREE/build/formats:$TREE/build/core
//   ab_rates DAG.svdag SIZE [THREADS]   (default 2)
#include <cstdio>
#include <cmath>
#include <algorithm>
#include <ctime>
#include "bench/common/shadow_frame.h"
#include "formats/svdag.h"
#include "render/render.h"
#include "render/trace.h"
using namespace svodag;
int main(int argc, char** argv) {
  const SvdagFile file = SvdagFile::open(argv[1]);
  const int size = std::atoi(argv[2]);
  const int threads = argc > 3 ? std::atoi(argv[3]) : 2;
  const DagView& dag = file.contents().dag;
  const WorldTransform& transform = file.contents().transform;
  for (int layout = 0; layout < 2; ++layout) {
    const auto tracer = layout == 0 ? makeDagTracer(dag) : makeDagTracer(dag, DagLayout::Tracing);
    Scene plain;
    plain.width = plain.height = size;
    plain.threads = threads;
    Scene shadows = plain;
    shadows.effects.shadowSun = Vec3{0.3, 1.0, 0.2},
    shadows.effects.light = *shadows.effects.shadowSun;
    double best[2] = {INFINITY, INFINITY}, cpu[2] = {INFINITY, INFINITY};
    RenderStats stats[2];
    const std::vector<bench::ShadowBatch> shadowRays =
        bench::recordShadowRays(*tracer, transform, shadows);
    bench::ShadowFrame shadowOnly;
    shadowOnly.seconds = INFINITY;
    for (int turn = 0; turn < 9; ++turn) {
      for (int k = 0; k < 2; ++k) {
        RenderStats s;
        const double c0 = bench::cpuSeconds();
        render(*tracer, transform, k == 0 ? plain : shadows, &s);
        cpu[k] = std::min(cpu[k], bench::cpuSeconds() - c0);
        if (s.seconds < best[k]) best[k] = s.seconds, stats[k] = s;
      }
      bench::ShadowFrame f = bench::traceShadowFrame(*tracer, shadowRays);
      if (f.seconds < shadowOnly.seconds) shadowOnly = std::move(f);
    }
    std::printf(
        "%s primary %.2f shadow %.2f cpu-primary %.2f cpu-shadow %.2f steps %llu %llu "
        "cpu-shadow-only %.2f\n",
        layout == 0 ? "in-place" : "tracing", double(stats[0].primaryRays) / best[0] / 1e6,
        double(stats[1].shadowRays) / std::max(1e-9, best[1] - best[0]) / 1e6,
        double(stats[0].primaryRays) / cpu[0] / 1e6,
        double(stats[1].shadowRays) / std::max(1e-9, cpu[1] - cpu[0]) / 1e6,
        (unsigned long long)stats[0].steps, (unsigned long long)stats[1].steps,
        double(shadowOnly.rays) / shadowOnly.seconds / 1e6);
  }
}
