#include "formats/mesh/mesh_test_support.h"

namespace svodag {

using namespace test;

namespace {

std::string referenceOff() {
  std::string s = "OFF\n# the reference mesh\n\n" + std::to_string(kVertices.size()) + " " +
                  std::to_string(kPolygons.size()) + " 0\n";
  for (const Point3& v : kVertices)
    s += std::to_string(v[0]) + " " + std::to_string(v[1]) + " " + std::to_string(v[2]) + "\n";
  for (const auto& p : kPolygons) {
    s += std::to_string(p.size());
    for (uint32_t i : p) s += " " + std::to_string(i);
    s += "  # a face\n";
  }
  return s;
}

}  // namespace

TEST(OffReader, RoundTrips) {
  const std::string path = writeFile("reference.off", referenceOff());
  EXPECT_EQ(flat(streamAll(path)), flat(referenceTriangles()));
  EXPECT_EQ(flat(trianglesOf(readOff(path))), flat(referenceTriangles()));
}

TEST(OffReader, CountsOnTheHeaderLineAndColourVariant) {
  const std::string path = writeFile(
      "coff.off",
      "COFF 3 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n3 0 1 2 9 9 9\n");
  const auto triangles = streamAll(path);
  ASSERT_EQ(triangles.size(), 1u);
  EXPECT_EQ(triangles[0].v[2], (Point3{0, 1, 0}));
}

TEST(OffReader, NanNamesTheVertex) {
  const std::string path = writeFile("nan.off", "OFF\n3 1 0\n0 0 0\n0 inf 0\n0 1 0\n3 0 1 2\n");
  EXPECT_NE(streamError(path).find("nan.off:4: vertex 1: NaN or infinite coordinate"),
            std::string::npos)
      << streamError(path);
}

TEST(OffReader, AHugeVertexCountEndsAtTheEndOfTheFile) {
  const std::string path = writeFile("huge.off", "OFF\n1152921504606846976 1 0\n0 0 0\n1 0 0\n");
  EXPECT_NE(streamError(path).find(
                "huge.off:4: the file ends where a vertex is expected (the header declares "
                "1152921504606846976 vertices and 1 faces)"),
            std::string::npos)
      << streamError(path);
}

TEST(OffReader, SkipBadDropsAndCounts) {
  const std::string path = writeFile(
      "skip.off", "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\nnan 0 0\n3 0 1 2\n3 0 1 3\n3 0 1 8\n1 0\n");
  ReadOptions options;
  options.skipBad = true;
  uint64_t skipped = 0;
  EXPECT_EQ(streamAll(path, options, &skipped).size(), 1u);
  EXPECT_EQ(skipped, 3u);
}

}  // namespace svodag

namespace svodag {

using namespace test;

TEST(OffReader, LoneCrLineEndsRead) {
  const std::string path = writeFile("cr.off", withLineEnds(referenceOff(), "\r"));
  EXPECT_EQ(flat(streamAll(path)), flat(referenceTriangles()));
}

TEST(OffReader, LinesPastTheDeclaredFacesAreAnError) {
  // Four faces declared, five written: the last one would be lost.
  std::string off = referenceOff();
  off.replace(off.find("5 5 0"), 5, "5 4 0");
  const std::string path = writeFile("short.off", off);
  const size_t lastFace = off.rfind("3 3 0 4");
  EXPECT_NE(
      streamError(path).find("short.off:14: trailing data at byte " + std::to_string(lastFace) +
                             ": the header declares 5 vertices and 4 faces"),
      std::string::npos)
      << streamError(path);
  EXPECT_NE(readMeshError(path).find("trailing data"), std::string::npos);
  // A vertex count too small leaves a vertex line where a face belongs, and the faces then run past
  // their count.
  const std::string fewer =
      writeFile("fewer.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n0 1 0\n3 0 1 2\n");
  EXPECT_NE(streamError(fewer).find("fewer.off:"), std::string::npos) << streamError(fewer);
  // Comments and blank lines after the faces are not data.
  EXPECT_EQ(streamAll(writeFile("tail.off", referenceOff() + "\n# the end\n\n")).size(), 6u);
}

}  // namespace svodag

namespace svodag {

using namespace test;

TEST(OffReader, CountsWrittenAgainstTheMagicRead) {
  // trimesh's whitespace.off begins "\t   OFF8 6 12 # or nah".
  const std::string path =
      writeFile("glued.off", "\t   OFF3 1 0 # or nah\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  EXPECT_EQ(streamAll(path).size(), 1u);
  EXPECT_NE(streamError(writeFile("not.off", "4OFF 3 1 0\n")).find("not an OFF file"),
            std::string::npos);
}

}  // namespace svodag
