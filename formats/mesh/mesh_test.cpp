#include "formats/mesh/mesh.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "core/error.h"

namespace svodag {

namespace {

std::string writeFile(const std::string& name, const std::string& text) {
  const auto path = std::filesystem::temp_directory_path() /
                    ("svodag-test-" + std::to_string(::getpid()) + "-" + name);
  std::ofstream(path, std::ios::binary) << text;
  return path.string();
}

std::string errorOf(const std::string& path) {
  try {
    readMesh(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Mesh, OffWithAQuadIsFanTriangulated) {
  const std::string path =
      writeFile("quad.off", "OFF\n# a comment\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n");
  const TriangleMesh mesh = readMesh(path);
  EXPECT_EQ(mesh.vertices.size(), 4u);
  ASSERT_EQ(mesh.triangles.size(), 2u);
  EXPECT_EQ(mesh.triangles[1], (std::array<uint32_t, 3>{0, 2, 3}));
}

TEST(Mesh, BinaryPlyRoundTrips) {
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0.5}};
  mesh.triangles = {{0, 1, 2}};
  const std::string path = writeFile("tri.ply", "");
  writeBinaryPly(mesh, path);
  const TriangleMesh back = readMesh(path);
  EXPECT_EQ(back.vertices, mesh.vertices);
  EXPECT_EQ(back.triangles, mesh.triangles);
}

TEST(Mesh, AsciiPlyWithExtraPropertiesAndBigEndianBinary) {
  const std::string ascii =
      writeFile("extra.ply",
                "ply\nformat ascii 1.0\nelement vertex 3\nproperty float nx\nproperty double x\n"
                "property float y\nproperty float z\nelement face 1\nproperty uchar flags\n"
                "property list uint short vertex_indices\nend_header\n"
                "9 0 0 0\n9 1 0 0\n9 0 1 0\n7 3 0 1 2\n");
  const TriangleMesh a = readMesh(ascii);
  EXPECT_EQ(a.vertices[1], (std::array<double, 3>{1, 0, 0}));
  EXPECT_EQ(a.triangles.size(), 1u);

  std::string big =
      "ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\nproperty float "
      "y\nproperty float z\n"
      "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
  auto putBig = [&](const void* p, size_t n) {
    for (size_t i = 0; i < n; ++i) big.push_back(static_cast<const char*>(p)[n - 1 - i]);
  };
  const float coords[9] = {0, 0, 0, 2, 0, 0, 0, 2, 0};
  for (float f : coords) putBig(&f, 4);
  big.push_back(3);
  for (int32_t i : {0, 1, 2}) putBig(&i, 4);
  const TriangleMesh b = readMesh(writeFile("big.ply", big));
  EXPECT_EQ(b.vertices[2], (std::array<double, 3>{0, 2, 0}));
}

TEST(Mesh, ErrorsNameTheFileAndThePlace) {
  const std::string range = writeFile("range.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n");
  EXPECT_NE(errorOf(range).find("range.off:6: face 0: vertex index 7 out of range (3 vertices)"),
            std::string::npos)
      << errorOf(range);
  const std::string nan = writeFile("nan.off", "OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n");
  EXPECT_NE(errorOf(nan).find("nan.off:4: vertex 1: NaN or infinite coordinate"), std::string::npos)
      << errorOf(nan);
  const std::string shortLine = writeFile("short.off", "OFF\n3 1 0\n0 0\n");
  EXPECT_NE(errorOf(shortLine).find("short.off:3: vertex 0: expected 3 numbers"), std::string::npos)
      << errorOf(shortLine);
  const std::string truncated =
      writeFile("trunc.ply",
                "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
                "property float y\nproperty float z\nend_header\nabcdefgh");
  EXPECT_NE(errorOf(truncated).find("trunc.ply: truncated at byte"), std::string::npos)
      << errorOf(truncated);
  EXPECT_NE(errorOf(truncated).find(": vertex 0 needs 12 bytes"), std::string::npos)
      << errorOf(truncated);
  EXPECT_NE(errorOf(writeFile("x.xyz", "solid")).find("unknown mesh format"), std::string::npos);
}

}  // namespace svodag

namespace svodag {

TEST(Mesh, ACoordinatePastFloatRangeIsRefusedNotWrittenAsInfinity) {
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, -1e308, 0}};
  mesh.triangles = {{0, 1, 2}};
  const std::string path = writeFile("past-float.ply", "");
  std::filesystem::remove(path);
  try {
    writeBinaryPly(mesh, path);
    FAIL() << "written";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Input);
    EXPECT_NE(std::string(e.what()).find(
                  "past-float.ply: vertex 2: coordinate -1e+308 is past the range of float32"),
              std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(std::filesystem::exists(path));
}

}  // namespace svodag
