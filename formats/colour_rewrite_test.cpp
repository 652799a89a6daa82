// A coloured file rewritten in place after it was validated (the mapping
// then shows bytes validation never saw): every colour lookup stays inside
// its sections and the DAG's levels, as the tracer's walk does, and ends.
#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "core/dag.h"
#include "core/morton.h"
#include "formats/colour_attribute.h"
#include "formats/svdag.h"
#include "formats/svdag_layout.h"
#include "tests/support/svdag_bytes.h"

namespace svodag {
namespace {

using svdag::FileHeader;
using svdag::kTableOffset;
using svdag::SectionEntry;

std::vector<SectionEntry> tableOf(const std::vector<uint64_t>& words) {
  FileHeader h;
  std::memcpy(&h, words.data(), sizeof h);
  std::vector<SectionEntry> table(h.sectionCount);
  std::memcpy(table.data(), reinterpret_cast<const uint8_t*>(words.data()) + kTableOffset,
              table.size() * sizeof(SectionEntry));
  return table;
}

// Every lookup of every cell (its coordinates from before the rewrite); the
// values do not matter, the file changed.
void lookUpEverything(const ColourAttribute& colour, const std::vector<uint64_t>& keys) {
  for (int level = 0; level <= colour.depth(); ++level) {
    const int shift = colour.depth() - level;
    for (uint64_t key : keys) {
      const VoxelCoord v = mortonDecode(key);
      (void)colour.colourAt(level, {v.x >> shift, v.y >> shift, v.z >> shift});
    }
    (void)colour.levelColours(level);
    for (uint64_t i = 0; i < colour.cellCount(level); ++i) (void)colour.value(level, i);
  }
}

TEST(ColourRewrite, LookupsStayInsideTheSectionsWhenTheFileIsRewrittenInPlace) {
  const std::vector<uint8_t> bytes = testing::readBytes(
      std::string(SVODAG_SOURCE_DIR) + "/tests/corpus/svdag/valid-colour-lossless.svdag");
  ASSERT_FALSE(bytes.empty());
  for (const uint8_t fill : {uint8_t{0xff}, uint8_t{0x7f}, uint8_t{0x00}}) {
    SCOPED_TRACE(int(fill));
    std::vector<uint64_t> words((bytes.size() + 7) / 8);
    std::memcpy(words.data(), bytes.data(), bytes.size());
    const std::span<const uint8_t> file(reinterpret_cast<const uint8_t*>(words.data()),
                                        bytes.size());
    const SvdagContents contents = parseSvdag(file, "test.svdag");
    ASSERT_TRUE(contents.colour);
    const std::vector<uint64_t> keys = voxelKeys(decodeDag(contents.dag));
    // In place: every child reference of the interior levels (0x7f: every word), the leaves,
    // the counts and the colour data (group offsets, block widths) filled.
    const std::vector<SectionEntry> table = tableOf(words);
    for (size_t i = 0; i + 1 < table.size(); ++i) {
      uint8_t* at = reinterpret_cast<uint8_t*>(words.data()) + table[i].offset;
      if (table[i].kind != svdag::kInteriorLevel || fill == 0x7f) {  // 0x7f: the masks too
        std::memset(at, fill, table[i].length);
        continue;
      }
      auto* w = reinterpret_cast<uint32_t*>(at);
      for (uint64_t n = 0; n < table[i].length / 4;) {
        const int children = std::popcount(childMaskOf(w[n]));
        for (int c = 1; c <= children; ++c) w[n + uint64_t(c)] = fill ? 0xFFFFFFFFu : 0;
        n += 1 + uint64_t(children);
      }
    }
    lookUpEverything(*contents.colour, keys);
  }
}

// The same for compact levels: every section but the metadata filled, so
// the walk meets headers, references, transforms and counts it never validated.
TEST(ColourRewrite, CompactLookupsStayInsideTheSectionsWhenTheFileIsRewrittenInPlace) {
  for (const char* name :
       {"valid-colour-compact-48.svdag", "valid-colour-compact-8-bounded.svdag"}) {
    const std::vector<uint8_t> bytes =
        testing::readBytes(std::string(SVODAG_SOURCE_DIR) + "/tests/corpus/svdag/" + name);
    ASSERT_FALSE(bytes.empty()) << name;
    for (const uint8_t fill : {uint8_t{0xff}, uint8_t{0x7f}, uint8_t{0x00}, uint8_t{0x55}}) {
      SCOPED_TRACE(std::string(name) + " " + std::to_string(int(fill)));
      std::vector<uint64_t> words((bytes.size() + 7) / 8);
      std::memcpy(words.data(), bytes.data(), bytes.size());
      const SvdagContents contents = parseSvdag(
          {reinterpret_cast<const uint8_t*>(words.data()), bytes.size()}, "test.svdag", false);
      ASSERT_TRUE(contents.colour);
      ASSERT_FALSE(contents.compactLevels.empty());
      const SvdagContents expanded =
          parseSvdag({reinterpret_cast<const uint8_t*>(words.data()), bytes.size()}, "test.svdag");
      const std::vector<uint64_t> keys = voxelKeys(decodeDag(expanded.dag));
      const std::vector<SectionEntry> table = tableOf(words);
      for (size_t i = 0; i + 1 < table.size(); ++i)
        std::memset(reinterpret_cast<uint8_t*>(words.data()) + table[i].offset, fill,
                    table[i].length);
      lookUpEverything(*contents.colour, keys);
    }
  }
}

}  // namespace
}  // namespace svodag
