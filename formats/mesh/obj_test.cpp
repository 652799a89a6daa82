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
  EXPECT_NE(streamError(path).find("model.obj:3: expected 3 numbers"), std::string::npos) << streamError(path);
  const std::string shortLine = writeFile("short.obj", "v 0 0 0\n\nv 1 0\n");
  EXPECT_NE(streamError(shortLine).find("short.obj:3: expected 3 numbers"), std::string::npos) << streamError(shortLine);
}

TEST(ObjReader, NanNamesTheVertexAndLine) {
  const std::string path = writeFile("nan.obj", "# c\nv 0 0 0\nv 1 0 NaN\nv 0 1 0\nf 1 2 3\n");
  EXPECT_NE(streamError(path).find("nan.obj:3: vertex 1: NaN or infinite coordinate"), std::string::npos) << streamError(path);
}

TEST(ObjReader, IndicesOnlyReachEarlierVertices) {
  const std::string later = writeFile("later.obj", "v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n");
  EXPECT_NE(streamError(later).find("later.obj:3: face 0: vertex index 3 out of range (2 vertices)"), std::string::npos)
      << streamError(later);
  const std::string zero = writeFile("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
  EXPECT_NE(streamError(zero).find("zero.obj:4: face 0: vertex index 0 out of range (3 vertices)"), std::string::npos)
      << streamError(zero);
  const std::string back = writeFile("back.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 1 2\n");
  EXPECT_NE(streamError(back).find("back.obj:4: face 0: vertex index -4 out of range (3 vertices)"), std::string::npos)
      << streamError(back);
  const std::string word = writeFile("word.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 three\n");
  EXPECT_NE(streamError(word).find("word.obj:4: face 0: 'three' is not a vertex index"), std::string::npos)
      << streamError(word);
}

TEST(ObjReader, AContinuedLineIsNamedByItsFirstLine) {
  const std::string path = writeFile("continued.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 \\\n 2 \\\n 3\nf 1 2 \\\n 9\n");
  EXPECT_NE(streamError(path).find("continued.obj:7: face 1: vertex index 9 out of range (3 vertices)"), std::string::npos)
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
