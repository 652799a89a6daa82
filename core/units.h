#pragma once
// Sizes in the words of messages: one rounding for every "N MiB" a user reads.
#include <cstdint>
#include <string>

namespace svodag {

// `bytes` in MiB, rounded to the nearest: "16 MiB".
inline std::string mibText(uint64_t bytes) {
  return std::to_string((bytes + (uint64_t{1} << 19)) >> 20) + " MiB";
}

}  // namespace svodag
