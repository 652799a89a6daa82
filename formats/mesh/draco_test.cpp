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

}  // namespace

TEST(DracoReader, RoundTripsTheSameTriangles) {
  if (!haveDracoEncoder()) GTEST_SKIP() << "draco_encoder is not on PATH";
  const std::string path = encode("reference.drc", "");
  EXPECT_EQ(canonical(streamAll(path)), canonical(referenceTriangles()));
  EXPECT_EQ(canonical(trianglesOf(readMesh(path))), canonical(referenceTriangles()));
}

TEST(DracoReader, APointCloudIsNotAMesh) {
  if (!haveDracoEncoder()) GTEST_SKIP() << "draco_encoder is not on PATH";
  const std::string path = encode("cloud.drc", "-point_cloud");
  EXPECT_NE(streamError(path).find("cloud.drc: a Draco point cloud, not a mesh"), std::string::npos)
      << streamError(path);
  EXPECT_NE(readMeshError(path).find("cloud.drc: a Draco point cloud, not a mesh"),
            std::string::npos);
}

TEST(DracoReader, NotADracoFile) {
  const std::string path = writeFile("garbage.drc", "this is not draco at all");
  EXPECT_NE(streamError(path).find("garbage.drc: not a Draco file"), std::string::npos)
      << streamError(path);
}

}  // namespace svodag
