// The build's compact stage alone (compactMergedLevels, one thread, 48
// transforms) on the levels of a plain .svdag held in memory, as the build
// hands it its merged levels: its CPU seconds, the least and the median of
// ROUNDS runs. The whole build's CPU moves by 10-25 % between runs on a
// shared machine; the stage's own is what the compact build adds.
//   stage_time FILE.svdag [ROUNDS]        (default 7)
// Loaded through LD_LIBRARY_PATH, the same binary times another build's
// libsvodag_pipeline.so (bench/compact/build_time.sh's BASE).
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/dag.h"
#include "core/error.h"
#include "formats/svdag.h"
#include "pipeline/compact_stage.h"

namespace {

double threadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || argc > 3) {
    std::fprintf(stderr, "usage: stage_time FILE.svdag [ROUNDS]\n");
    return 2;
  }
  const int rounds = argc == 3 ? std::max(1, std::stoi(argv[2])) : 7;
  try {
    const svodag::SvdagFile file = svodag::SvdagFile::open(argv[1]);
    const svodag::DagView& dag = file.contents().dag;
    std::vector<svodag::LevelSource> plain;
    for (const auto& level : dag.interior)
      plain.push_back({{reinterpret_cast<const uint8_t*>(level.data()), level.size_bytes()},
                       {},
                       svodag::interiorNodeCount(level)});
    plain.push_back({{reinterpret_cast<const uint8_t*>(dag.leaves.data()), dag.leaves.size_bytes()},
                     {},
                     dag.leaves.size()});
    namespace fs = std::filesystem;
    const fs::path dir = fs::temp_directory_path() / ("stage_time-" + std::to_string(getpid()));
    fs::create_directories(dir);
    svodag::CompactStageOptions options;
    options.levelPath = [&](int g) { return (dir / ("level-" + std::to_string(g))).string(); };
    options.spillPath = [&](const std::string& name) { return (dir / name).string(); };
    std::vector<double> seconds;
    uint64_t nodes = 0;
    for (int r = 0; r < rounds; ++r) {
      const double start = threadCpuSeconds();
      nodes = svodag::compactMergedLevels(dag.depth, plain, options).nodes;
      seconds.push_back(threadCpuSeconds() - start);
    }
    fs::remove_all(dir);
    std::sort(seconds.begin(), seconds.end());
    std::printf("%s: %llu reduced nodes, stage CPU s least %.3f median %.3f of %d\n", argv[1],
                static_cast<unsigned long long>(nodes), seconds.front(),
                seconds[seconds.size() / 2], rounds);
  } catch (const svodag::Error& e) {
    std::fprintf(stderr, "stage_time: %s\n", e.what());
    return 1;
  }
  return 0;
}
