#include "formats/mesh/mesh_test_support.h"

namespace svodag {

using namespace test;

namespace {

std::string asciiStl(const std::vector<Triangle>& triangles) {
  std::string s = "solid reference\n";
  for (const Triangle& t : triangles) {
    s += "  facet normal 0 0 +1\n    outer loop\n";
    for (const Point3& p : t.v)
      s += "      vertex " + std::to_string(p[0]) + " " + std::to_string(p[1]) + " " +
           std::to_string(p[2]) + "\n";
    s += "    endloop\n  endfacet\n";
  }
  return s + "endsolid reference\n";
}

// A binary STL whose header starts with "solid", as many exporters write it.
std::string binaryStl(const std::vector<Triangle>& triangles, uint32_t count) {
  Bytes b;
  std::string header = "solid but binary";
  header.resize(80, ' ');
  b.text(header).put<uint32_t>(count);
  for (const Triangle& t : triangles) {
    for (int a = 0; a < 3; ++a) b.put<float>(0);
    for (const Point3& p : t.v)
      for (double c : p) b.put<float>(float(c));
    b.put<uint16_t>(0);
  }
  return b.str();
}

std::vector<Triangle> manyTriangles(int n) {
  std::vector<Triangle> out;
  for (int i = 0; i < n; ++i)
    out.push_back({{{double(i), 0, 0}, {double(i) + 1, 0, 0}, {double(i), 1, 0}}});
  return out;
}

}  // namespace

TEST(StlReader, AsciiRoundTrips) {
  const std::string path = writeFile("ascii.stl", asciiStl(referenceTriangles()));
  EXPECT_EQ(flat(streamAll(path)), flat(referenceTriangles()));
  const TriangleMesh mesh = readMesh(path);
  EXPECT_EQ(mesh.vertices.size(), 3 * referenceTriangles().size());
  EXPECT_EQ(flat(trianglesOf(mesh)), flat(referenceTriangles()));
}

TEST(StlReader, BinaryWithASolidHeaderRoundTrips) {
  const auto reference = referenceTriangles();
  const std::string path =
      writeFile("binary.stl", binaryStl(reference, uint32_t(reference.size())));
  EXPECT_EQ(flat(streamAll(path)), flat(reference));
  EXPECT_EQ(flat(trianglesOf(readMesh(path))), flat(reference));
}

TEST(StlReader, TruncatedBinaryNamesTheByteAndTriangle) {
  std::string bytes = binaryStl(manyTriangles(85), 100);
  bytes.resize(84 + 50 * 84 + 10);  // the 85th triangle is cut short
  const std::string path = writeFile("scan.stl", bytes);
  EXPECT_NE(streamError(path).find("scan.stl: truncated at byte 4284: triangle 85 needs 50 bytes"),
            std::string::npos)
      << streamError(path);
  ReadOptions options;
  options.skipBad = true;
  EXPECT_NE(streamError(path, options).find("truncated at byte 4284"), std::string::npos)
      << streamError(path, options);
  const std::string header = writeFile("short-header.stl", std::string(40, '\0'));
  EXPECT_NE(
      streamError(header).find("short-header.stl: truncated at byte 0: the header needs 84 bytes"),
      std::string::npos)
      << streamError(header);
}

TEST(StlReader, NanAndTooFewNumbers) {
  std::vector<Triangle> triangles = manyTriangles(3);
  triangles[1].v[2][1] = std::numeric_limits<double>::quiet_NaN();
  const std::string binary = writeFile("nan-binary.stl", binaryStl(triangles, 3));
  EXPECT_NE(streamError(binary).find("nan-binary.stl: triangle 2: NaN or infinite coordinate"),
            std::string::npos)
      << streamError(binary);
  const std::string ascii = writeFile("nan-ascii.stl", asciiStl(triangles));
  EXPECT_NE(streamError(ascii).find("nan-ascii.stl:13: triangle 2: NaN or infinite coordinate"),
            std::string::npos)
      << streamError(ascii);
  const std::string shortVertex =
      writeFile("short.stl", "solid s\nfacet normal 0 0 1\nouter loop\nvertex 1 2\n");
  EXPECT_NE(streamError(shortVertex).find("short.stl:4: expected 3 numbers"), std::string::npos)
      << streamError(shortVertex);
}

TEST(StlReader, SkipBadDropsAndCounts) {
  std::vector<Triangle> triangles = manyTriangles(4);
  triangles[0].v[0][0] = std::numeric_limits<double>::infinity();
  triangles[3].v[1][2] = std::numeric_limits<double>::quiet_NaN();
  ReadOptions options;
  options.skipBad = true;
  uint64_t skipped = 0;
  EXPECT_EQ(flat(streamAll(writeFile("skip.stl", binaryStl(triangles, 4)), options, &skipped)),
            flat({triangles[1], triangles[2]}));
  EXPECT_EQ(skipped, 2u);

  std::string ascii = asciiStl(triangles);
  ascii.insert(ascii.find("endloop", ascii.find("endloop") + 1),
               "vertex 0 0 0\n");  // the second facet gets 4 corners
  skipped = 0;
  EXPECT_EQ(streamAll(writeFile("skip-ascii.stl", ascii), options, &skipped).size(), 1u);
  EXPECT_EQ(skipped, 3u);
}

TEST(StlReader, BatchesOfSevenFromAHundred) {
  const std::string path = writeFile("hundred.stl", binaryStl(manyTriangles(100), 100));
  auto stream = openTriangleStream(path);
  std::vector<Triangle> batch;
  std::vector<size_t> sizes;
  while (size_t n = stream->next(batch, 7)) sizes.push_back(n);
  sizes.push_back(stream->next(batch, 7));
  std::vector<size_t> expected(14, 7);
  expected.push_back(2);
  expected.push_back(0);
  EXPECT_EQ(sizes, expected);
}

}  // namespace svodag

namespace svodag {

using namespace test;

TEST(StlReader, ACountThatDisagreesWithTheSizeIsCorrectedAndWarned) {
  // The header says 1, the file holds 4 (and exporters that write 0).
  for (uint32_t count : {1u, 0u, 9u}) {
    const std::string path = writeFile("count.stl", binaryStl(manyTriangles(4), count));
    EXPECT_EQ(streamAll(path).size(), 4u) << count;
    const auto warnings = streamWarnings(path);
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_EQ(warnings[0], path + ": the header says " + std::to_string(count) +
                               " triangles but the file's size holds 4; reading 4");
    std::vector<std::string> collected;
    EXPECT_EQ(readMesh(path, &collected).triangles.size(), 4u);
    EXPECT_EQ(collected, warnings);
  }
  EXPECT_TRUE(streamWarnings(writeFile("right.stl", binaryStl(manyTriangles(4), 4))).empty());
}

TEST(StlReader, TrailingBytesPastTheDeclaredTrianglesAreAnError) {
  const std::string path = writeFile("trailing.stl", binaryStl(manyTriangles(4), 2) + "xyz");
  EXPECT_NE(streamError(path).find(
                "trailing.stl: trailing data at byte 184: 103 bytes after the 2 triangles the "
                "header declares"),
            std::string::npos)
      << streamError(path);
}

}  // namespace svodag

namespace svodag {

using namespace test;

TEST(StlReader, AsciiWithoutTheSolidLineIsReadAsAscii) {
  // It was taken for binary: "truncated ... (the header declares 1701011814 triangles)".
  const std::string facet =
      "facet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  vertex 0 1 0\n "
      "endloop\nendfacet\n";
  const std::string path = writeFile("no-solid.stl", facet + facet);
  const std::vector<Triangle> triangles = streamAll(path);
  ASSERT_EQ(triangles.size(), 2u);
  EXPECT_EQ(triangles[1].v[1], (Point3{1, 0, 0}));
}

}  // namespace svodag
