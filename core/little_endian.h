#pragma once
// Little-endian integers in byte buffers: the one reader and writer of the
// byte order every file format here stores (the .svdag's compact levels and
// attributes, STL, the zip records an upload is checked by), whatever the
// host's order and alignment.
#include <cstdint>
#include <vector>

namespace svodag {

// The `bytes` (1..8) at `at` as an unsigned integer, least significant first.
inline uint64_t loadLittle(const void* at, int bytes) {
  const auto* p = static_cast<const unsigned char*>(at);
  uint64_t value = 0;
  for (int i = 0; i < bytes; ++i) value |= uint64_t(p[i]) << (8 * i);
  return value;
}

// `value`'s low `bytes` (1..8) appended to `out`, least significant first.
inline void appendLittle(std::vector<uint8_t>& out, uint64_t value, int bytes) {
  for (int i = 0; i < bytes; ++i) out.push_back(uint8_t(value >> (8 * i)));
}

}  // namespace svodag
