#include "formats/mesh/mesh_test_support.h"

namespace svodag {

using namespace test;

namespace {

// The reference mesh with every face form, negative indices, a quad, a line
// continuation and the lines a reader must pass over.
const char* const kObj =
    "# a comment\n"
    "mtllib scene.mtl\n"
    "o thing\n"
    "v 0 0 0\n"
    "v 1 0 0\r\n"
    "v +1 1.75 0 1.0\n"
    "vt 0 0\n"
    "vn 0 0 1\n"
    "g group\n"
    "usemtl stone\n"
    "s 1\n"
    "\n"
    "   v -2.5 1 0.25\n"
    "f 1 2 3 4\n"
    "v 0.5 0.5 \\\n"
    "  3\n"
    "f 1/1 2/1 5/1\n"
    "f 2//1 3//1 -1//1\n"
    "f -3/1/1 -2/1/1 -1/1/1\n"
    "l 1 2\n"
    "f\t4 1 5   # trailing comment\n";

}  // namespace

TEST(ObjReader, EveryFaceFormRoundTrips) {
  const std::string path = writeFile("forms.obj", kObj);
  EXPECT_EQ(flat(streamAll(path)), flat(referenceTriangles()));
  EXPECT_EQ(flat(trianglesOf(readMesh(path))), flat(referenceTriangles()));
}

TEST(ObjReader, TooFewNumbersNameTheLine) {
  const std::string path = writeFile("model.obj", "v 0 0 0\nv 1 0 0\nv 1 x 0\n");
  EXPECT_NE(streamError(path).find("model.obj:3: expected 3 numbers"), std::string::npos)
      << streamError(path);
  const std::string shortLine = writeFile("short.obj", "v 0 0 0\n\nv 1 0\n");
  EXPECT_NE(streamError(shortLine).find("short.obj:3: expected 3 numbers"), std::string::npos)
      << streamError(shortLine);
}

TEST(ObjReader, NanNamesTheVertexAndLine) {
  const std::string path = writeFile("nan.obj", "# c\nv 0 0 0\nv 1 0 NaN\nv 0 1 0\nf 1 2 3\n");
  EXPECT_NE(streamError(path).find("nan.obj:3: vertex 1: NaN or infinite coordinate"),
            std::string::npos)
      << streamError(path);
}

TEST(ObjReader, IndicesOnlyReachEarlierVertices) {
  const std::string later = writeFile("later.obj", "v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n");
  EXPECT_NE(
      streamError(later).find("later.obj:3: face 0: vertex index 3 out of range (2 vertices)"),
      std::string::npos)
      << streamError(later);
  const std::string zero = writeFile("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
  EXPECT_NE(streamError(zero).find("zero.obj:4: face 0: vertex index 0 out of range (3 vertices)"),
            std::string::npos)
      << streamError(zero);
  const std::string back = writeFile("back.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 1 2\n");
  EXPECT_NE(streamError(back).find("back.obj:4: face 0: vertex index -4 out of range (3 vertices)"),
            std::string::npos)
      << streamError(back);
  const std::string word = writeFile("word.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 three\n");
  EXPECT_NE(streamError(word).find("word.obj:4: face 0: 'three' is not a vertex index"),
            std::string::npos)
      << streamError(word);
}

TEST(ObjReader, AContinuedLineIsNamedByItsFirstLine) {
  const std::string path =
      writeFile("continued.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 \\\n 2 \\\n 3\nf 1 2 \\\n 9\n");
  EXPECT_NE(
      streamError(path).find("continued.obj:7: face 1: vertex index 9 out of range (3 vertices)"),
      std::string::npos)
      << streamError(path);
}

TEST(ObjReader, SkipBadDropsAndCounts) {
  const std::string path = writeFile("skip.obj",
                                     "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv inf 0 0\n"
                                     "f 1 2 3 4\nf 1 2 5\nf 1 2 0\nf 1 2\nf 2 3 4\n");
  ReadOptions options;
  options.skipBad = true;
  uint64_t skipped = 0;
  EXPECT_EQ(streamAll(path, options, &skipped).size(), 3u);
  EXPECT_EQ(skipped, 3u);
}

}  // namespace svodag

namespace svodag {

using namespace test;

TEST(ObjReader, LoneCrAndCrLfLineEndsRead) {
  for (const std::string end : {"\r", "\r\n"}) {
    const std::string path = writeFile("line-ends.obj", withLineEnds(kObj, end));
    EXPECT_EQ(flat(streamAll(path)), flat(referenceTriangles())) << (end == "\r" ? "CR" : "CRLF");
    EXPECT_EQ(flat(trianglesOf(readMesh(path))), flat(referenceTriangles()));
  }
  // A continuation before a lone CR joins as before one before "\n".
  const std::string joined = writeFile("joined-cr.obj", "v 0 0 0\rv 1 0 0\rv 0 \\\r1 0\rf 1 2 3\r");
  ASSERT_EQ(streamAll(joined).size(), 1u);
  EXPECT_EQ(streamAll(joined)[0].v[2], (Point3{0, 1, 0}));
}

TEST(ObjReader, ByteOrderMarksAreReadOrNamed) {
  const std::string utf8 = writeFile("bom.obj", "\xEF\xBB\xBFv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  EXPECT_EQ(streamAll(utf8).size(), 1u);
  std::string utf16 = "\xFF\xFE";
  for (char c : std::string("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")) utf16 += std::string{c, '\0'};
  const std::string marked = writeFile("model.obj", utf16);
  EXPECT_NE(streamError(marked).find("model.obj: UTF-16 text (byte-order mark); save it as UTF-8"),
            std::string::npos)
      << streamError(marked);
  const std::string unmarked = writeFile("unmarked.obj", utf16.substr(2));
  EXPECT_NE(
      streamError(unmarked).find("unmarked.obj: UTF-16 text (NUL bytes between the characters)"),
      std::string::npos)
      << streamError(unmarked);
}

TEST(ObjReader, ConcaveFacesAreEarClippedAndNonPlanarOnesWarned) {
  // The L of polygon_test.cpp, started next to its notch, then a bent quad.
  const std::string path =
      writeFile("faces.obj",
                "v 2 1 0\nv 1 1 0\nv 1 2 0\nv 0 2 0\nv 0 0 0\nv 2 0 0\nf 1 2 3 4 5 6\n"
                "v 0 0 5\nv 1 0 5\nv 1 1 6\nv 0 1 5\nf 7 8 9 10\nf -4 -3 -2 -1\n");
  const auto triangles = streamAll(path);
  ASSERT_EQ(triangles.size(), 8u);
  double area = 0;
  for (size_t k = 0; k < 4; ++k) {
    const Triangle& t = triangles[k];
    const double twice = (t.v[1][0] - t.v[0][0]) * (t.v[2][1] - t.v[0][1]) -
                         (t.v[1][1] - t.v[0][1]) * (t.v[2][0] - t.v[0][0]);
    EXPECT_GT(twice, 0)
        << k;  // the fan would turn its first triangle the other way, over the notch
    area += twice / 2;
  }
  EXPECT_DOUBLE_EQ(area, 3.0);
  EXPECT_EQ(flat(trianglesOf(readMesh(path))), flat(triangles));
  const auto warnings = streamWarnings(path);
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("faces.obj: 2 polygons are not planar"), std::string::npos)
      << warnings[0];
  EXPECT_NE(warnings[0].find("(the first: " + path + ":12: face 1)"), std::string::npos)
      << warnings[0];
  std::vector<std::string> collected;
  readMesh(path, &collected);
  EXPECT_EQ(collected, warnings);
}

}  // namespace svodag

namespace svodag {

using namespace test;

TEST(ObjReader, BinaryDataIsRefusedNotSkippedAsUnknownStatements) {
  // An OBJ skips the statements it does not know; binary bytes are not one, and a file of them is
  // no empty mesh.
  const std::string zeros = writeFile("zeros.obj", std::string(size_t{1} << 20, '\0'));
  EXPECT_NE(streamError(zeros).find("zeros.obj:1: a NUL byte: binary data, not text"),
            std::string::npos)
      << streamError(zeros);
  const std::string later = writeFile(
      "nul-later.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n" + std::string("\x01\x02\0\x03\n", 5));
  EXPECT_NE(readMeshError(later).find("nul-later.obj:5: a NUL byte"), std::string::npos)
      << readMeshError(later);
  const std::string off =
      writeFile("zeros.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n" + std::string(1, '\0'));
  EXPECT_NE(streamError(off).find("zeros.off:7: a NUL byte"), std::string::npos)
      << streamError(off);
}

TEST(ObjReader, ControlBytesInAQuotedWordAreEscaped) {
  const std::string path = writeFile("control.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\x1b[2J\n");
  EXPECT_NE(streamError(path).find("face 0: '3\\x1b[2J' is not a vertex index"), std::string::npos)
      << streamError(path);
}

}  // namespace svodag
