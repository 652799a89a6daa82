#include <draco/compression/encode.h>
#include <draco/mesh/triangle_soup_mesh_builder.h>

#include <cstdlib>

#include "formats/mesh/mesh_test_support.h"

namespace svodag {

using namespace test;

namespace {

bool haveDracoEncoder() { return std::system("command -v draco_encoder >/dev/null 2>&1") == 0; }

// Encodes the reference mesh with the Draco CLI; positions unquantized, so exact.
std::string encode(const std::string& name, const std::string& extraFlags) {
  const std::string ply = writeFile(name + ".ply", referencePly());
  const std::string drc = tempPath(name);
  const std::string command =
      "draco_encoder -i '" + ply + "' -o '" + drc + "' -qp 0 " + extraFlags + " >/dev/null 2>&1";
  EXPECT_EQ(std::system(command.c_str()), 0) << command;
  return drc;
}

// A .drc of the triangle (0,0,0) (1,0,0) (0,1,0) whose corners have the float COLOR `rgb`
// (draco_encoder writes only 8-bit colours from a PLY), unquantized, so exact.
std::string floatColoured(const std::string& name, const std::array<float, 9>& rgb) {
  draco::TriangleSoupMeshBuilder builder;
  builder.Start(1);
  const int position =
      builder.AddAttribute(draco::GeometryAttribute::POSITION, 3, draco::DT_FLOAT32);
  const int colour = builder.AddAttribute(draco::GeometryAttribute::COLOR, 3, draco::DT_FLOAT32);
  const float corners[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  builder.SetAttributeValuesForFace(position, draco::FaceIndex(0), corners, corners + 3,
                                    corners + 6);
  builder.SetAttributeValuesForFace(colour, draco::FaceIndex(0), rgb.data(), rgb.data() + 3,
                                    rgb.data() + 6);
  const std::unique_ptr<draco::Mesh> mesh = builder.Finalize();
  EXPECT_TRUE(mesh);
  draco::Encoder encoder;
  encoder.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
  draco::EncoderBuffer buffer;
  EXPECT_TRUE(encoder.EncodeMeshToBuffer(*mesh, &buffer).ok());
  return writeFile(name, std::string(buffer.data(), buffer.size()));
}

}  // namespace

TEST(DracoReader, RoundTripsTheSameTriangles) {
  if (!haveDracoEncoder())
    FAIL() << "draco_encoder (Debian's draco, deploy/install-deps.sh) is not on PATH";
  const std::string path = encode("reference.drc", "");
  EXPECT_EQ(canonical(streamAll(path)), canonical(referenceTriangles()));
  EXPECT_EQ(canonical(trianglesOf(readMesh(path))), canonical(referenceTriangles()));
}

TEST(DracoReader, APointCloudIsNotAMesh) {
  if (!haveDracoEncoder())
    FAIL() << "draco_encoder (Debian's draco, deploy/install-deps.sh) is not on PATH";
  const std::string path = encode("cloud.drc", "-point_cloud");
  EXPECT_NE(streamError(path).find("cloud.drc: a Draco point cloud, not a mesh"), std::string::npos)
      << streamError(path);
  EXPECT_NE(readMeshError(path).find("cloud.drc: a Draco point cloud, not a mesh"),
            std::string::npos);
}

TEST(DracoReader, AColourAttributeColoursTheTriangles) {
  if (!haveDracoEncoder())
    FAIL() << "draco_encoder (Debian's draco, deploy/install-deps.sh) is not on PATH";
  const std::string ply =
      writeFile("dcol.ply",
                "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
                "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                "0 0 0 255 0 0\n1 0 0 0 128 0\n0 1 0 0 0 255\n3 0 1 2\n");
  const std::string drc = tempPath("dcol.drc");
  ASSERT_EQ(std::system(
                ("draco_encoder -i '" + ply + "' -o '" + drc + "' -qp 0 >/dev/null 2>&1").c_str()),
            0);
  ReadOptions colour;
  colour.colour = true;
  auto stream = openTriangleStream(drc, colour);
  std::vector<Triangle> part;
  ASSERT_EQ(stream->next(part, 8), 1u);
  ASSERT_TRUE(stream->colours());
  const SurfaceColour& c = stream->colours()->at(0);
  for (int k = 0; k < 3; ++k)
    if (part[0].v[size_t(k)] == Point3{1, 0, 0}) {
      EXPECT_EQ(c.corner[size_t(k)], (LinearRgb{0, srgb8ToLinear(128), 0}));
    }
  auto plain = openTriangleStream(drc);
  ASSERT_EQ(plain->next(part, 8), 1u);
  EXPECT_FALSE(plain->colours());
  // A mesh without a colour attribute has none.
  auto none = openTriangleStream(encode("nocolour.drc", ""), colour);
  none->next(part, 8);
  EXPECT_FALSE(none->colours());
}

TEST(DracoReader, AFloatColourOutsideZeroToOneIsAnErrorNamingTheVertex) {
  ReadOptions colour;
  colour.colour = true;
  // In [0, 1], and past 1 by the slack an exporter's rounding gives: read as sRGB.
  auto stream = openTriangleStream(
      floatColoured("fcol.drc", {1, 0, 0, 0, 0.5f, 0, 0, 0, 1.0000005f}), colour);
  std::vector<Triangle> part;
  ASSERT_EQ(stream->next(part, 8), 1u);
  ASSERT_TRUE(stream->colours());
  for (int k = 0; k < 3; ++k)
    if (part[0].v[size_t(k)] == Point3{1, 0, 0}) {
      EXPECT_EQ(stream->colours()->at(0).corner[size_t(k)], (LinearRgb{0, srgbToLinear(0.5f), 0}));
    }
  // 0..255 written as floats, a negative: they were clamped (white, black) in silence.
  EXPECT_EQ(streamError(floatColoured("wide.drc", {1, 0, 0, 0, 128, 0, 0, 0, 1}), colour),
            tempPath("wide.drc") + ": vertex 1: COLOR component 1 is 128, outside [0, 1]");
  EXPECT_EQ(streamError(floatColoured("negative.drc", {-0.5f, 0, 0, 0, 1, 0, 0, 0, 1}), colour),
            tempPath("negative.drc") + ": vertex 0: COLOR component 0 is -0.5, outside [0, 1]");
  // Without colour the shape reads.
  EXPECT_EQ(streamAll(tempPath("wide.drc")).size(), 1u);
}

TEST(DracoReader, NotADracoFile) {
  const std::string path = writeFile("garbage.drc", "this is not draco at all");
  EXPECT_NE(streamError(path).find("garbage.drc: not a Draco file"), std::string::npos)
      << streamError(path);
}

}  // namespace svodag
