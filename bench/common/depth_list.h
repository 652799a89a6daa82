#pragma once
// "12,13" -> {12, 13}: the --depths argument of the benchmarks.
#include <string>
#include <vector>

namespace svodag::bench {

inline std::vector<int> parseDepthList(std::string list) {
  std::vector<int> depths;
  while (!list.empty()) {
    const auto comma = list.find(',');
    depths.push_back(std::stoi(list.substr(0, comma)));
    list = comma == std::string::npos ? "" : list.substr(comma + 1);
  }
  return depths;
}

}  // namespace svodag::bench
