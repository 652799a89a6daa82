#pragma once
// The options the tracing benchmarks share (trace_bench, compact_trace_bench)
// and their one loop over the command line: SCAN... --depths 12,14
// --cache DIR --size N --threads N, plus each bench's own options.
#include <cstdio>
#include <functional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "bench/common/depth_list.h"

namespace svodag::bench {

struct BenchOptions {
  std::vector<std::string> scans;
  std::vector<int> depths{12};
  std::string cache;
  int size = 1024, threads = 1;
};

// A bench's own option: its name ("--turns") and what to do with its value.
using BenchOption = std::pair<std::string, std::function<void(const std::string&)>>;

// Fills `o` from argv (every argument that is no option is a scan); false,
// with a line on stderr, when an option lacks its value, a number is no
// number, or no scan is named: the caller prints its usage.
inline bool parseBenchOptions(int argc, char** argv, const char* bench, BenchOptions& o,
                              const std::vector<BenchOption>& own = {}) {
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string arg = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc) throw std::invalid_argument(arg + " needs a value");
        return argv[++i];
      };
      bool found = true;
      if (arg == "--depths")
        o.depths = parseDepthList(value());
      else if (arg == "--cache")
        o.cache = value();
      else if (arg == "--size")
        o.size = std::stoi(value());
      else if (arg == "--threads")
        o.threads = std::stoi(value());
      else
        found = false;
      for (const auto& [name, set] : own)
        if (!found && arg == name) set(value()), found = true;
      if (!found) o.scans.push_back(arg);
    }
  } catch (const std::exception& e) {  // std::stoi's too
    std::fprintf(stderr, "%s: %s\n", bench, e.what());
    return false;
  }
  return !o.scans.empty();
}

}  // namespace svodag::bench
