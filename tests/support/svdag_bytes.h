#pragma once
// A .svdag's bytes for tests: read whole, and parsed from an aligned copy.
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <vector>

#include "core/error.h"
#include "formats/svdag.h"

namespace svodag::testing {

inline std::vector<uint8_t> readBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

// `bytes` parsed from an aligned copy, which the contents view.
struct ParsedSvdag {
  std::vector<uint64_t> aligned;
  SvdagContents contents;
};
inline std::unique_ptr<ParsedSvdag> parseAligned(const std::vector<uint8_t>& bytes,
                                                 const std::string& name,
                                                 bool expandCompact = true) {
  auto p = std::make_unique<ParsedSvdag>();
  p->aligned.resize((bytes.size() + 7) / 8);
  // memcpy from an empty vector's null data() is undefined, even for 0 bytes.
  if (!bytes.empty()) std::memcpy(p->aligned.data(), bytes.data(), bytes.size());
  p->contents = parseSvdag({reinterpret_cast<const uint8_t*>(p->aligned.data()), bytes.size()},
                           name, expandCompact);
  return p;
}

// The reader's message for `bytes` as "test.svdag", "" when it accepts them;
// any error must be a Format error.
inline std::string parseError(const std::vector<uint8_t>& bytes, bool expandCompact = true,
                              CompactCheck check = CompactCheck::Whole) {
  std::vector<uint64_t> aligned((bytes.size() + 7) / 8);
  if (!bytes.empty()) std::memcpy(aligned.data(), bytes.data(), bytes.size());
  try {
    parseSvdag({reinterpret_cast<const uint8_t*>(aligned.data()), bytes.size()}, "test.svdag",
               expandCompact, check);
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Format) << e.what();
    return e.what();
  }
  return "";
}

// Every byte of a valid file flipped in turn must be refused, the file named.
inline void expectEveryFlipRefused(const std::vector<uint8_t>& bytes) {
  ASSERT_EQ(parseError(bytes), "");
  for (size_t at = 0; at < bytes.size(); ++at) {
    std::vector<uint8_t> flipped = bytes;
    flipped[at] ^= 0x10;
    const std::string error = parseError(flipped);
    ASSERT_NE(error, "") << "a flip at byte " << at << " went unnoticed";
    EXPECT_EQ(error.rfind("test.svdag: ", 0), 0u) << error;
  }
}

}  // namespace svodag::testing
