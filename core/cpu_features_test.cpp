// One owner of the CPU-feature check: every code path that picks vector
// lanes asks core/cpu_features.h, and every function built several times
// over (target_clones, an ifunc) takes its list of builds from there, so
// the choice is made, and changed, once.
#include "core/cpu_features.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace svodag {

TEST(CpuFeatures, OnlyCpuFeaturesAsksTheProcessor) {
  const std::filesystem::path top = SVODAG_SOURCE_DIR;
  std::vector<std::string> askers;
  for (const char* folder : {"core", "formats", "pipeline", "render", "service", "apps", "bench"})
    for (const auto& entry : std::filesystem::recursive_directory_iterator(top / folder)) {
      const std::string ext = entry.path().extension().string();
      if (!entry.is_regular_file() || (ext != ".h" && ext != ".cpp")) continue;
      if (entry.path().filename() == "cpu_features_test.cpp") continue;
      std::ifstream in(entry.path());
      std::stringstream text;
      text << in.rdbuf();
      const std::string s = text.str();
      if (s.find("__builtin_cpu_supports") != std::string::npos ||
          s.find("cpuid.h") != std::string::npos || s.find("__get_cpuid") != std::string::npos ||
          s.find("__builtin_cpu_is") != std::string::npos ||
          s.find("target_clones") != std::string::npos || s.find("ifunc") != std::string::npos)
        askers.push_back(std::filesystem::relative(entry.path(), top).string());
    }
  std::sort(askers.begin(), askers.end());
  EXPECT_EQ(askers, std::vector<std::string>{"core/cpu_features.h"});
}

}  // namespace svodag
