#include "formats/mesh/mesh_test_support.h"

namespace svodag {

namespace {

using namespace test;

std::string asciiPly() {
  std::string s =
      "ply\r\nformat ascii 1.0\r\ncomment CRLF header\r\nelement vertex 5\r\nproperty float nx\r\n"
      "property double x\r\nproperty float y\r\nproperty float z\r\nelement face 5\r\nproperty "
      "uchar flags\r\n"
      "property list uint short vertex_indices\r\nend_header\r\n";
  for (const Point3& v : kVertices)
    s += "9 " + std::to_string(v[0]) + " +" + std::to_string(v[1]) + "  " + std::to_string(v[2]) +
         "\n";
  for (const auto& p : kPolygons) {
    s += "7 " + std::to_string(p.size());
    for (uint32_t i : p) s += " " + std::to_string(i);
    s += "\n";
  }
  return s;
}

// A binary PLY with extra elements and properties around the ones that matter.
template <typename Count, typename Index>
std::string binaryPly(bool bigEndian, const std::string& countType, const std::string& indexType) {
  Bytes b(bigEndian);
  b.text("ply\nformat ")
      .text(bigEndian ? "binary_big_endian" : "binary_little_endian")
      .text(
          " 1.0\ncomment extra elements before and after\nelement material 2\nproperty uchar r\n"
          "property list uchar int16 ids\nelement vertex 5\nproperty uchar red\nproperty double x\n"
          "property list uint8 float extra\nproperty float y\nproperty float z\nelement face "
          "5\nproperty uchar flags\n"
          "property list " +
          countType + " " + indexType +
          " vertex_indices\nproperty list uchar float texcoord\n"
          "element trailer 1\nproperty int nothing\nend_header\n");
  for (int m = 0; m < 2; ++m) b.put<uint8_t>(1).put<uint8_t>(2).put<int16_t>(-1).put<int16_t>(7);
  for (const Point3& v : kVertices) {
    b.put<uint8_t>(200)
        .put<double>(v[0])
        .put<uint8_t>(1)
        .put<float>(9.5f)
        .put<float>(float(v[1]))
        .put<float>(float(v[2]));
  }
  for (const auto& p : kPolygons) {
    b.put<uint8_t>(3).put<Count>(Count(p.size()));
    for (uint32_t i : p) b.put<Index>(Index(i));
    b.put<uint8_t>(2).put<float>(0.5f).put<float>(0.25f);
  }
  b.put<int32_t>(42);
  return b.str();
}

std::string triangleOnlyPlyHeader(const std::string& format, int vertices, int faces) {
  return "ply\nformat " + format + " 1.0\nelement vertex " + std::to_string(vertices) +
         "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
         std::to_string(faces) + "\nproperty list uchar int vertex_indices\nend_header\n";
}

}  // namespace

TEST(PlyReader, AsciiRoundTrips) {
  const std::string path = writeFile("ascii.ply", asciiPly());
  EXPECT_EQ(flat(streamAll(path)), flat(referenceTriangles()));
  EXPECT_EQ(flat(trianglesOf(readMesh(path))), flat(referenceTriangles()));
}

TEST(PlyReader, BinaryVariantsRoundTrip) {
  const std::vector<std::pair<std::string, std::string>> files = {
      {"le-u8.ply", binaryPly<uint8_t, uint8_t>(false, "uchar", "uint8")},
      {"le-i16.ply", binaryPly<uint16_t, int16_t>(false, "ushort", "int16")},
      {"be-u32.ply", binaryPly<uint32_t, uint32_t>(true, "uint", "uint32")},
      {"be-i16.ply", binaryPly<int8_t, int16_t>(true, "char", "short")},
      {"le-float.ply", binaryPly<uint8_t, float>(false, "uchar", "float")},
  };
  for (const auto& [name, bytes] : files) {
    const std::string path = writeFile(name, bytes);
    EXPECT_EQ(flat(streamAll(path)), flat(referenceTriangles())) << name;
    EXPECT_EQ(flat(trianglesOf(readPly(path))), flat(referenceTriangles())) << name;
  }
}

TEST(PlyReader, UppercaseExtensionAndEmptyFaceElement) {
  const std::string path =
      writeFile("UPPER.PLY", triangleOnlyPlyHeader("ascii", 3, 0) + "0 0 0\n1 0 0\n0 1 0\n");
  EXPECT_TRUE(streamAll(path).empty());
  EXPECT_EQ(readMesh(path).vertices.size(), 3u);
}

TEST(PlyReader, IndexOutOfRangeNamesFaceAndCount) {
  std::string s =
      triangleOnlyPlyHeader("ascii", 3, 2) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 99999\n";
  const std::string path = writeFile("scan.ply", s);
  const std::string message = streamError(path);
  EXPECT_NE(message.find("scan.ply: face 1: vertex index 99999 out of range (3 vertices)"),
            std::string::npos)
      << message;
  EXPECT_EQ(readMeshError(path), message);
}

TEST(PlyReader, NanAndInfinityNameTheVertex) {
  const std::string ascii = writeFile(
      "nan-ascii.ply", triangleOnlyPlyHeader("ascii", 3, 1) + "0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n");
  EXPECT_NE(streamError(ascii).find("nan-ascii.ply: vertex 1: NaN or infinite coordinate"),
            std::string::npos)
      << streamError(ascii);
  const std::string inf = writeFile(
      "inf-ascii.ply", triangleOnlyPlyHeader("ascii", 3, 1) + "0 0 0\n1 0 0\n0 -inf 0\n3 0 1 2\n");
  EXPECT_NE(streamError(inf).find("inf-ascii.ply: vertex 2: NaN or infinite coordinate"),
            std::string::npos)
      << streamError(inf);

  Bytes b;
  b.text(triangleOnlyPlyHeader("binary_little_endian", 3, 1));
  for (float f : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, std::numeric_limits<float>::infinity(), 0.f})
    b.put(f);
  b.put<uint8_t>(3).put<int32_t>(0).put<int32_t>(1).put<int32_t>(2);
  const std::string binary = writeFile("inf-binary.ply", b.str());
  EXPECT_NE(streamError(binary).find("inf-binary.ply: vertex 2: NaN or infinite coordinate"),
            std::string::npos)
      << streamError(binary);
}

TEST(PlyReader, AWordThatIsNotANumber) {
  const std::string path = writeFile(
      "word.ply", triangleOnlyPlyHeader("ascii", 3, 1) + "0 0 0\n1 abc 0\n0 1 0\n3 0 1 2\n");
  EXPECT_NE(streamError(path).find("word.ply: vertex 1: 'abc' is not a number"), std::string::npos)
      << streamError(path);
}

TEST(PlyReader, TruncatedBinaryNamesTheByteAndTheRecord) {
  const std::string header = triangleOnlyPlyHeader("binary_little_endian", 3, 1);
  Bytes b;
  b.text(header);
  for (float f : {0.f, 0.f, 0.f, 1.f, 0.f}) b.put(f);  // the second vertex lacks its z
  const std::string path = writeFile("trunc.ply", b.str());
  const std::string expected = "trunc.ply: truncated at byte " +
                               std::to_string(header.size() + 12) + ": vertex 1 needs 12 bytes";
  EXPECT_NE(streamError(path).find(expected), std::string::npos) << streamError(path);

  Bytes faces;
  faces.text(header);
  for (int i = 0; i < 9; ++i) faces.put<float>(0);
  faces.put<uint8_t>(3).put<int32_t>(0);
  const std::string facePath = writeFile("trunc-face.ply", faces.str());
  const std::string faceExpected = "trunc-face.ply: truncated at byte " +
                                   std::to_string(header.size() + 36) + ": face 0 needs 13 bytes";
  EXPECT_NE(streamError(facePath).find(faceExpected), std::string::npos) << streamError(facePath);
  ReadOptions skip;
  skip.skipBad = true;
  EXPECT_NE(streamError(facePath, skip).find("truncated at byte"), std::string::npos)
      << "skipBad keeps structural errors";
}

TEST(PlyReader, FacesBeforeVerticesAreRejected) {
  const std::string path = writeFile(
      "faces-first.ply",
      "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\n"
      "element vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
      "3 0 1 2\n0 0 0\n1 0 0\n0 1 0\n");
  EXPECT_NE(
      streamError(path).find("faces-first.ply: the face element comes before the vertex element"),
      std::string::npos)
      << streamError(path);
}

TEST(PlyReader, HeaderErrorsNameTheLine) {
  const std::string path =
      writeFile("badheader.ply", "ply\nformat ascii 1.0\nelement vertex three\nend_header\n");
  EXPECT_NE(streamError(path).find("badheader.ply:3: expected 'element NAME COUNT'"),
            std::string::npos)
      << streamError(path);
  const std::string notPly = writeFile("notply.ply", "hello\n");
  EXPECT_NE(streamError(notPly).find("notply.ply:1: not a PLY file"), std::string::npos)
      << streamError(notPly);
}

TEST(PlyReader, AnElementWithoutPropertiesIsAHeaderError) {
  // Its records take no bytes, so nothing but the count would end a loop over them.
  const std::string rest =
      "element vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  for (const std::string format : {"ascii", "binary_little_endian"}) {
    const std::string name = "junk-" + format + ".ply";
    const std::string path = writeFile(
        name, "ply\nformat " + format + " 1.0\nelement junk 18446744073709551615\n" + rest);
    const std::string expected =
        name + ":3: element 'junk' has 18446744073709551615 records but no properties";
    EXPECT_NE(streamError(path).find(expected), std::string::npos) << streamError(path);
  }
  // With no records it is harmless.
  const std::string empty =
      writeFile("empty-element.ply",
                "ply\nformat ascii 1.0\nelement nothing 0\n" + rest + "0 0 0\n1 0 0\n0 1 0\n");
  EXPECT_EQ(streamError(empty), "");
}

TEST(PlyReader, AHugeVertexCountIsATruncationNotAnAllocation) {
  const uint64_t huge = uint64_t{1} << 60;
  Bytes b;
  b.text("ply\nformat binary_little_endian 1.0\nelement vertex " + std::to_string(huge) +
         "\nproperty float x\nproperty float y\nproperty float z\nend_header\n");
  for (int i = 0; i < 9; ++i) b.put<float>(1);
  const std::string path = writeFile("huge-count.ply", b.str());
  const std::string expected =
      "vertex 3 needs 12 bytes (the header declares " + std::to_string(huge) + " vertex records)";
  EXPECT_NE(streamError(path).find(expected), std::string::npos) << streamError(path);
  EXPECT_NE(readMeshError(path).find("vertex 3 needs 12 bytes"), std::string::npos)
      << readMeshError(path);
}

TEST(PlyReader, SkipBadDropsAndCounts) {
  // Vertex 4 is NaN; faces: a good quad (2 triangles), one using vertex 4,
  // one with index 9, one with 2 vertices, a good triangle.
  const std::string path =
      writeFile("skip.ply", triangleOnlyPlyHeader("ascii", 5, 5) +
                                "0 0 0\n1 0 0\n1 1 0\n0 1 0\nnan 0 0\n"
                                "4 0 1 2 3\n3 0 1 4\n3 0 1 9\n2 0 1\n3 1 2 3\n");
  ReadOptions options;
  options.skipBad = true;
  uint64_t skipped = 0;
  EXPECT_EQ(streamAll(path, options, &skipped).size(), 3u);
  EXPECT_EQ(skipped, 3u);
}

}  // namespace svodag

namespace svodag {

using namespace test;

TEST(PlyReader, LoneCrLineEndsRead) {
  // Rhinoceros 6 ends its lines with CR alone, in the header and in an ASCII body.
  const std::string ascii = writeFile("rhino.ply", withLineEnds(referencePly(), "\r"));
  EXPECT_EQ(flat(streamAll(ascii)), flat(referenceTriangles()));
  // A binary body after "end_header\r" whose first byte is '\n' (the float 0x0000000A...
  // little-endian).
  const std::string header =
      withLineEnds(triangleOnlyPlyHeader("binary_little_endian", 3, 1), "\r");
  Bytes body;
  body.put<uint8_t>(0x0A).put<uint8_t>(0).put<uint8_t>(0).put<uint8_t>(0);
  body.put<float>(0)
      .put<float>(0)
      .put<float>(1)
      .put<float>(0)
      .put<float>(0)
      .put<float>(0)
      .put<float>(1)
      .put<float>(0);
  body.put<uint8_t>(3).put<int32_t>(0).put<int32_t>(1).put<int32_t>(2);
  const auto triangles = streamAll(writeFile("rhino-binary.ply", header + body.str()));
  ASSERT_EQ(triangles.size(), 1u);
  EXPECT_EQ(triangles[0].v[1], (Point3{1, 0, 0}));
  EXPECT_GT(triangles[0].v[0][0], 0);  // the '\n' byte was the vertex's, not the header's
  // A binary body with NUL bytes before its first '\n' (Rhinoceros 6's Box.ply in Draco's
  // testdata): the header ends at "end_header\r", the NULs are the body's, not a header's.
  Bytes zeros;
  for (float c : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) zeros.put<float>(c);
  zeros.put<uint8_t>(3).put<int32_t>(0).put<int32_t>(1).put<int32_t>(2);
  const std::string nul = writeFile("rhino-zeros.ply", header + zeros.str());
  EXPECT_EQ(flat(streamAll(nul)), flat(std::vector<Triangle>{{{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}}}));
  // A NUL within a header of lone-CR lines is still binary data where text belongs.
  std::string badHeader = header;
  badHeader.insert(badHeader.find("element face"), std::string("\0", 1));
  EXPECT_NE(streamError(writeFile("rhino-nul.ply", badHeader + zeros.str())).find("a NUL byte"),
            std::string::npos);
  // CRLF headers, binary bodies that begin with '\n' included, read as before.
  const std::string crlf =
      withLineEnds(triangleOnlyPlyHeader("binary_little_endian", 3, 1), "\r\n");
  EXPECT_EQ(flat(streamAll(writeFile("crlf-binary.ply", crlf + body.str()))), flat(triangles));
}

TEST(PlyReader, FreeTextHeaderLinesAreWarnedAndSkipped) {
  std::string ply = referencePly();
  ply.insert(ply.find("element vertex"), "Created by Blender3D 247 - www.blender.org\n");
  const std::string path = writeFile("blender.ply", ply);
  EXPECT_EQ(flat(streamAll(path)), flat(referenceTriangles()));
  const auto warnings = streamWarnings(path);
  ASSERT_GE(warnings.size(), 1u);
  EXPECT_EQ(warnings[0],
            path + ":3: 'Created' is not a PLY header keyword; the line is taken as a comment");
}

TEST(PlyReader, TriangleStripsRead) {
  // Two strips, the second after a -1 restart: 0 1 2 3 gives (0 1 2) (2 1 3); 4 5 6 gives (4 5 6).
  std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 7\nproperty float x\nproperty float y\nproperty float "
      "z\n"
      "element tristrips 1\nproperty list int int vertex_indices\nend_header\n";
  for (int k = 0; k < 7; ++k) ply += std::to_string(k) + " " + std::to_string(k % 2) + " 0\n";
  ply += "8 0 1 2 3 -1 4 5 6\n";
  const std::string path = writeFile("strips.ply", ply);
  auto at = [](int k) { return Point3{double(k), double(k % 2), 0}; };
  const std::vector<Triangle> expected = {
      {{at(0), at(1), at(2)}}, {{at(2), at(1), at(3)}}, {{at(4), at(5), at(6)}}};
  EXPECT_EQ(flat(streamAll(path)), flat(expected));
  EXPECT_EQ(flat(trianglesOf(readMesh(path))), flat(expected));
  // Repeated indices join strips (3 3 4 4 keeps the parity); the triangles they make have no area
  // and are left out.
  std::string joined = ply;
  joined.replace(joined.find("8 0 1 2 3 -1 4 5 6"), 18, "9 0 1 2 3 3 4 4 5 6");
  EXPECT_EQ(flat(streamAll(writeFile("joined.ply", joined))), flat(expected));
  std::string bad = ply;
  bad.replace(bad.find("8 0 1 2 3 -1 4 5 6"), 18, "8 0 1 2 3 -1 4 5 7");
  EXPECT_NE(streamError(writeFile("bad-strip.ply", bad))
                .find("tristrips 0: vertex index 7 out of range (7 vertices)"),
            std::string::npos);
}

TEST(PlyReader, RecordsPastTheDeclaredCountsAreAnError) {
  // The header declares 4 faces of the 5 written, in ASCII and in binary.
  std::string ascii = referencePly();
  ascii.replace(ascii.find("element face 5"), 14, "element face 4");
  const std::string asciiPath = writeFile("short-ascii.ply", ascii);
  EXPECT_NE(streamError(asciiPath).find("short-ascii.ply: trailing data at byte " +
                                        std::to_string(ascii.rfind("3 3 0 4")) +
                                        ": 8 bytes after the records the header declares (the last "
                                        "element, 'face', has 4 records)"),
            std::string::npos)
      << streamError(asciiPath);
  EXPECT_NE(readMeshError(asciiPath).find("trailing data"), std::string::npos);
  Bytes b;
  b.text(triangleOnlyPlyHeader("binary_little_endian", 3, 1));
  for (int k = 0; k < 3; ++k) b.put<float>(float(k == 1)).put<float>(float(k == 2)).put<float>(0);
  for (int f = 0; f < 2; ++f) b.put<uint8_t>(3).put<int32_t>(0).put<int32_t>(1).put<int32_t>(2);
  const std::string binaryPath = writeFile("short-binary.ply", b.str());
  const size_t secondFace = b.str().size() - 13;
  EXPECT_NE(streamError(binaryPath)
                .find("short-binary.ply: trailing data at byte " + std::to_string(secondFace) +
                      ": 13 bytes"),
            std::string::npos)
      << streamError(binaryPath);
  // A vertex count too small: a vertex is read as a face, or the faces run past the end.
  std::string fewer = referencePly();
  fewer.replace(fewer.find("element vertex 5"), 16, "element vertex 4");
  EXPECT_NE(streamError(writeFile("fewer.ply", fewer)), "");
  // Blank lines at the end are not data.
  EXPECT_EQ(streamAll(writeFile("blank-end.ply", referencePly() + "\n\n  \n")).size(), 6u);
}

}  // namespace svodag

namespace svodag {

using namespace test;

TEST(PlyReader, ARecordThatBeginsMidLineSaysSo) {
  // trimesh's fuze_ascii.ply: the header declares 4 colour bytes after the texture
  // coordinates, the lines hold a list of 9; the next face is then read from that list.
  std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float "
      "z\n"
      "element face 2\nproperty list uchar int vertex_indices\nproperty uchar red\nproperty uchar "
      "green\n"
      "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 4 1 1 1 1\n3 0 1 2 4 1 1 1 1\n";
  const std::string path = writeFile("fuze.ply", ply);
  EXPECT_NE(streamError(path).find(
                "fuze.ply: face 1 (it begins mid-line: the line before holds more values than the "
                "header declares): 1 vertices, a face needs 3"),
            std::string::npos)
      << streamError(path);
}

}  // namespace svodag

namespace svodag {

using namespace test;

TEST(PlyReader, ASecondVertexOrFaceElementOrATwiceNamedPropertyIsAnError) {
  // Only one of each would be read: the other's records (or values) would be lost without a word.
  const std::string xyz = "property float x\nproperty float y\nproperty float z\n";
  const std::string list = "property list uchar int vertex_indices\n";
  const std::string vertices = "0 0 0\n1 0 0\n1 1 0\n0 1 0\n";
  const std::string twoFaces =
      writeFile("two-faces.ply", "ply\nformat ascii 1.0\nelement vertex 4\n" + xyz +
                                     "element face 1\n" + list + "element face 1\n" + list +
                                     "end_header\n" + vertices + "3 0 1 2\n3 0 2 3\n");
  EXPECT_NE(streamError(twoFaces).find(
                "two-faces.ply:9: a second 'face' element (the first is on line 7)"),
            std::string::npos)
      << streamError(twoFaces);
  const std::string twoVertices =
      writeFile("two-vertices.ply", "ply\nformat ascii 1.0\nelement vertex 3\n" + xyz +
                                        "element vertex 1\n" + xyz + "element face 1\n" + list +
                                        "end_header\n" + vertices + "4 0 1 2 3\n");
  EXPECT_NE(readMeshError(twoVertices).find("two-vertices.ply:7: a second 'vertex' element"),
            std::string::npos)
      << readMeshError(twoVertices);
  const std::string facesAndStrips =
      writeFile("faces-and-strips.ply",
                "ply\nformat ascii 1.0\nelement vertex 4\n" + xyz + "element face 1\n" + list +
                    "element tristrips 1\nproperty list int int vertex_indices\nend_header\n" +
                    vertices + "3 0 1 2\n4 0 1 3 2\n");
  EXPECT_NE(
      streamError(facesAndStrips)
          .find(
              "faces-and-strips.ply:9: a 'tristrips' element besides the 'face' element on line 7"),
      std::string::npos)
      << streamError(facesAndStrips);
  const std::string twoX =
      writeFile("two-x.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n" + xyz +
                                 "element face 1\n" + list +
                                 "end_header\n0 5 0 0\n1 6 0 0\n1 7 1 0\n3 0 1 2\n");
  EXPECT_NE(streamError(twoX).find("two-x.ply:3: element 'vertex' has more than one property 'x'"),
            std::string::npos)
      << streamError(twoX);
  const std::string twoLists = writeFile(
      "two-lists.ply", "ply\nformat ascii 1.0\nelement vertex 4\n" + xyz + "element face 1\n" +
                           list + "property list uchar int vertex_index\nend_header\n" + vertices +
                           "3 0 1 2 3 0 2 3\n");
  EXPECT_NE(streamError(twoLists).find(
                "two-lists.ply:7: element 'face' has more than one property 'vertex_indices' or "
                "'vertex_index'"),
            std::string::npos)
      << streamError(twoLists);
}

TEST(PlyReader, BinaryDataWhereTextBelongsIsRefusedAtOnce) {
  // A file of zeros (a sparse file, a disk error) has no line end: it must fail at its first bytes,
  // not after reading them all.
  const std::string zeros = writeFile("zeros.ply", std::string(size_t{1} << 20, '\0'));
  EXPECT_NE(streamError(zeros).find("zeros.ply:1: a NUL byte: binary data, not text"),
            std::string::npos)
      << streamError(zeros);
  const std::string inHeader =
      writeFile("nul-header.ply", "ply\nformat ascii 1.0\ncomment a\rcomment b\r" +
                                      std::string(1, '\0') + "\nend_header\n");
  EXPECT_NE(streamError(inHeader).find("nul-header.ply:5: a NUL byte"), std::string::npos)
      << streamError(inHeader);
}

}  // namespace svodag
