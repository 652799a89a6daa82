#include "formats/svdag.h"

#include <gtest/gtest.h>
#include <xxhash.h>

#include <bit>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "core/error.h"
#include "formats/svdag_layout.h"
#include "core/reduce.h"
#include "tests/support/svdag_bytes.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

std::string scratch(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("svodag-test-" + std::to_string(::getpid()) + "-" + name))
      .string();
}

using testing::parseError;
using testing::readBytes;

const WorldTransform kTransform{{500000.125, 5000000.25, 12.5}, 0.001};

// A file the writer wrote, with its metadata section replaced by `text` and
// every checksum resealed: what a hostile or broken tool could write.
std::vector<uint8_t> withMetadata(std::vector<uint8_t> bytes, const std::string& text) {
  svdag::FileHeader header;
  std::memcpy(&header, bytes.data(), sizeof header);
  const size_t at = svdag::kTableOffset + (header.sectionCount - 1) * sizeof(svdag::SectionEntry);
  svdag::SectionEntry entry;
  std::memcpy(&entry, bytes.data() + at, sizeof entry);
  bytes.resize(entry.offset);
  bytes.insert(bytes.end(), text.begin(), text.end());
  entry.length = entry.itemCount = text.size();
  entry.checksum = XXH3_64bits(text.data(), text.size());
  std::memcpy(bytes.data() + at, &entry, sizeof entry);
  header.tableChecksum = XXH3_64bits(bytes.data() + svdag::kTableOffset,
                                     header.sectionCount * sizeof(svdag::SectionEntry));
  header.headerChecksum = XXH3_64bits(&header, offsetof(svdag::FileHeader, headerChecksum));
  std::memcpy(bytes.data(), &header, sizeof header);
  return bytes;
}

// A small valid file (depth 5: its metadata is section 4) with `{"a":1}`.
std::vector<uint8_t> smallFile() {
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(5, 4)));
  const std::string path = scratch("small.svdag");
  writeSvdag(path, dag.view(), kTransform, R"({"a":1})");
  std::vector<uint8_t> bytes = readBytes(path);
  std::filesystem::remove(path);
  return bytes;
}

std::string nested(int depth) {
  return R"({"a":)" + std::string(depth - 1, '[') + std::string(depth - 1, ']') + "}";
}

}  // namespace

TEST(Svdag, WriteThenReadGivesTheSameDag) {
  const VoxelSet set = testing::randomSurfaceVoxels(9, 6);
  const Dag dag = reduceToDag(buildSvo(set));
  const std::string path = scratch("roundtrip.svdag");
  writeSvdag(path, dag.view(), kTransform, R"({"source":"test"})");
  {
    const SvdagFile file = SvdagFile::open(path);
    const SvdagContents& c = file.contents();
    EXPECT_EQ(c.transform, kTransform);
    EXPECT_EQ(c.voxelCount, set.voxelCount());
    EXPECT_EQ(c.metadataJson, R"({"source":"test"})");
    EXPECT_EQ(decodeDag(c.dag), set);
    ASSERT_EQ(c.dag.interior.size(), dag.interior.size());
    for (size_t l = 0; l < dag.interior.size(); ++l)
      EXPECT_TRUE(std::ranges::equal(c.dag.interior[l], dag.interior[l])) << "level " << l;
    EXPECT_TRUE(std::ranges::equal(c.dag.leaves, dag.leaves));
    EXPECT_EQ(c.fileBytes, std::filesystem::file_size(path));
  }
  std::filesystem::remove(path);
}

TEST(Svdag, RootLevelComesFirstSoAPrefixHoldsTheCoarseLevels) {
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(8, 2)));
  const std::string path = scratch("order.svdag");
  writeSvdag(path, dag.view(), kTransform, "{}");
  const std::vector<uint8_t> bytes = readBytes(path);
  std::filesystem::remove(path);
  // Depth 8: interior levels 0..5, the leaf level 6, then metadata.
  svdag::SectionEntry table[8];
  std::memcpy(table, bytes.data() + svdag::kTableOffset, sizeof table);
  for (int i = 1; i < 8; ++i) EXPECT_GT(table[i].offset, table[i - 1].offset);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(table[i].kind, svdag::kInteriorLevel);
  EXPECT_EQ(table[0].length, 4u * (1 + std::popcount(dag.interior[0][0])));
  EXPECT_EQ(table[6].kind, svdag::kLeafLevel);
  EXPECT_EQ(table[7].kind, svdag::kMetadata);
}

TEST(Svdag, WriterRefusesEmptyAndNonMinimalDags) {
  const std::string path = scratch("refused.svdag");
  Dag empty;
  empty.depth = 5;
  empty.interior.resize(3);
  EXPECT_THROW(writeSvdag(path, empty.view(), kTransform, "{}"), Error);
  Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(6, 3)));
  ASSERT_GE(dag.leaves.size(), 2u);
  std::swap(dag.leaves[0], dag.leaves[1]);
  EXPECT_THROW(writeSvdag(path, dag.view(), kTransform, "{}"), Error);
  EXPECT_THROW(writeSvdag(path, reduceToDag(buildSvo(testing::randomSurfaceVoxels(6, 3))).view(),
                          kTransform, "not json"),
               Error);
  EXPECT_FALSE(std::filesystem::exists(path));
}

TEST(Svdag, AFailedWriteLeavesTheOldFileAndNoTemporary) {
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(6, 8)));
  const std::string dir = scratch("dir");
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/out.svdag";
  writeSvdag(path, dag.view(), kTransform, "{}");
  const auto before = readBytes(path);
  // Writing into a directory that is gone fails before anything is replaced.
  EXPECT_THROW(writeSvdag(dir + "/missing/out.svdag", dag.view(), kTransform, "{}"), Error);
  EXPECT_EQ(readBytes(path), before);
  size_t files = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(dir)) ++files;
  EXPECT_EQ(files, 1u);
  std::filesystem::remove_all(dir);
}

TEST(Svdag, EveryTruncationIsAClearError) {
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(5, 1)));
  const std::string path = scratch("trunc.svdag");
  writeSvdag(path, dag.view(), kTransform, R"({"a":1})");
  const std::vector<uint8_t> bytes = readBytes(path);
  std::filesystem::remove(path);
  for (size_t cut = 0; cut < bytes.size(); ++cut) {
    const std::string error = parseError(std::vector<uint8_t>(bytes.begin(), bytes.begin() + cut));
    ASSERT_NE(error, "") << "cut at " << cut;
    EXPECT_EQ(error.rfind("test.svdag: ", 0), 0u) << error;
  }
  EXPECT_EQ(parseError(bytes), "");
}

TEST(Svdag, EveryFlippedByteIsAClearError) {
  // Checksums cover the header, table and sections; padding must be zero; nothing may follow.
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(5, 2)));
  const std::string path = scratch("flip.svdag");
  writeSvdag(path, dag.view(), kTransform, R"({"a":1})");
  const std::vector<uint8_t> bytes = readBytes(path);
  std::filesystem::remove(path);
  testing::expectEveryFlipRefused(bytes);
}

TEST(Svdag, ATinyFileOfAFullGridIsValidButNotDecodedBlindly) {
  // Depth 21, every node full, every child the same node: 2^63 voxels in
  // about a kilobyte. Valid and minimal; decoding it must be refused.
  Dag full;
  full.depth = 21;
  full.interior.assign(19, std::vector<uint32_t>{0xff, 0, 0, 0, 0, 0, 0, 0, 0});
  full.leaves = {~uint64_t{0}};
  const std::string path = scratch("full.svdag");
  writeSvdag(path, full.view(), kTransform, "{}");
  const SvdagFile file = SvdagFile::open(path);
  EXPECT_EQ(file.contents().voxelCount, uint64_t{1} << 63);
  EXPECT_EQ(findMinimalityFault(file.contents().dag), "");
  EXPECT_THROW(checkDecodableInMemory(file.contents().dag, path, 16), Error);
  std::filesystem::remove(path);
}

TEST(Svdag, DeeplyNestedMetadataIsRefusedWithItsSectionNamed) {
  // JSON nested 200 000 deep: valid JSON, but whoever copies or prints it
  // recursively runs out of stack (svodag-serve did, on every listing).
  const std::vector<uint8_t> good = smallFile();
  const std::string deep = nested(200000);
  EXPECT_EQ(
      parseError(withMetadata(good, deep)),
      "test.svdag: section 4 (metadata): metadata is nested deeper than 64 objects and arrays");
  EXPECT_EQ(
      parseError(withMetadata(good, nested(65))),
      "test.svdag: section 4 (metadata): metadata is nested deeper than 64 objects and arrays");
  EXPECT_EQ(parseError(withMetadata(good, nested(64))), "");
  // The file on disk: the error names it.
  const std::string path = scratch("deep.svdag");
  {
    const auto bytes = withMetadata(good, deep);
    std::ofstream(path, std::ios::binary)
        .write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
  }
  try {
    SvdagFile::open(path);
    ADD_FAILURE() << "opened";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Format);
    EXPECT_EQ(
        std::string(e.what()),
        path + ": section 4 (metadata): metadata is nested deeper than 64 objects and arrays");
  }
  std::filesystem::remove(path);
  // The writer holds itself to the same rules: it never writes what the reader refuses.
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(5, 4)));
  EXPECT_THROW(writeSvdag(path, dag.view(), kTransform, deep), Error);
  EXPECT_FALSE(std::filesystem::exists(path));
}

TEST(Svdag, EveryByteOfTheMetadataIsChecked) {
  const std::vector<uint8_t> good = smallFile();
  const std::string where = "test.svdag: section 4 (metadata): ";
  using namespace std::string_literals;
  const std::vector<std::pair<std::string, std::string>> refused = {
      {"{\"tool\":\"x\"}\0junk after the NUL"s, "metadata byte 12 is NUL"},
      {"{\"tool\":\"x\"}\0"s, "metadata byte 12 is NUL"},
      {"{\"tool\":\"x\0y\"}"s, "metadata byte 10 is NUL"},
      {"{\"tool\":\"\xff\"}", "metadata byte 9 is not UTF-8"},
      {"{\"tool\":\"\xc0\xaf\"}", "metadata byte 9 is not UTF-8"},          // overlong '/'
      {"{\"tool\":\"\xed\xa0\x80\"}", "metadata byte 9 is not UTF-8"},      // a surrogate
      {"{\"tool\":\"\xf4\x90\x80\x80\"}", "metadata byte 9 is not UTF-8"},  // above U+10FFFF
      {"{\"tool\":\"\xe2\x82\"}", "metadata byte 9 is not UTF-8"},          // cut short
      {"{\"tool\":\"x\"}\xff", "metadata byte 12 is not UTF-8"},
      {R"({"tool":"x"}{"tool":"y"})",
       "metadata is not one JSON object: text follows it at byte 12"},
      {R"({"tool":"x"} junk)", "metadata is not one JSON object: text follows it at byte 13"},
      {R"({"tool":"x"}})", "metadata is not one JSON object: text follows it at byte 12"},
      {"\xef\xbb\xbf{\"tool\":\"x\"}", "metadata starts with a byte order mark"},
      {R"({"tool":"x")", "metadata is not a JSON object: invalid JSON at byte 11"},
      {R"({"tool":"\ud800"})",
       "metadata is not a JSON object: invalid JSON at byte 15"},  // a lone surrogate escape
      {R"(["tool"])", "metadata is not a JSON object (its top-level value is not an object)"},
      {R"("tool")", "metadata is not a JSON object (its top-level value is not an object)"},
      {"", "metadata is not a JSON object: the section is empty"},
  };
  const Dag dag = reduceToDag(buildSvo(testing::randomSurfaceVoxels(5, 4)));
  const std::string path = scratch("refused-metadata.svdag");
  for (const auto& [text, fault] : refused) {
    EXPECT_EQ(parseError(withMetadata(good, text)), where + fault) << text;
    EXPECT_EQ(metadataFault(text), fault) << text;
    EXPECT_THROW(writeSvdag(path, dag.view(), kTransform, text), Error) << text;
  }
  EXPECT_FALSE(std::filesystem::exists(path));
  for (const std::string text :
       {"{\"tool\":\"x\"}\n", " {} ", "{\"caf\xc3\xa9\":\"\xf0\x9f\x98\x80 \xe2\x82\xac\"}",
        R"({"a":"\u00e9\ud83d\ude00"})"})
    EXPECT_EQ(parseError(withMetadata(good, text)), "") << text;
}

TEST(Svdag, MetadataSizeAndItemCountAreBounded) {
  const std::vector<uint8_t> good = smallFile();
  const std::string where = "test.svdag: section 4 (metadata): ";
  // One string up to the byte limit, then one byte more.
  std::string large = R"({"a":")" + std::string(svdag::kMaxMetadataBytes - 8, 'x') + R"("})";
  EXPECT_EQ(parseError(withMetadata(good, large)), "");
  large.insert(6, "x");
  EXPECT_EQ(parseError(withMetadata(good, large)),
            where + "metadata of 4194305 bytes is larger than the limit of 4194304");
  // Values and keys: the object, its key "a", the array and its elements.
  auto array = [](uint64_t elements) {
    std::string text = R"({"a":[)";
    for (uint64_t i = 0; i < elements; ++i) text += i ? ",0" : "0";
    return text + "]}";
  };
  EXPECT_EQ(parseError(withMetadata(good, array(svdag::kMaxMetadataItems - 3))), "");
  EXPECT_EQ(parseError(withMetadata(good, array(svdag::kMaxMetadataItems - 2))),
            where + "metadata holds more than 262144 values and keys");
  std::string keys = "{";
  for (uint64_t i = 0; i < svdag::kMaxMetadataItems / 2; ++i)
    keys += (i ? ",\"" : "\"") + std::to_string(i) + "\":0";
  EXPECT_EQ(parseError(withMetadata(good, keys + "}")),
            where + "metadata holds more than 262144 values and keys");
}

}  // namespace svodag
