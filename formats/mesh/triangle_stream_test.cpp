#include "formats/mesh/triangle_stream.h"

#include <chrono>

#include "formats/mesh/mesh_test_support.h"
#include "formats/mesh/readers.h"

namespace svodag {

using namespace test;

namespace {

std::string referenceObj() { return objOf(kVertices, kPolygons); }

std::string referenceOff() {
  return "OFF\n" + std::to_string(kVertices.size()) + " " + std::to_string(kPolygons.size()) +
         " 0\n" + referenceBody();
}

}  // namespace

TEST(TriangleStream, UnknownExtensionIsAUsageErrorListingTheFormats) {
  for (const std::string name : {"mesh.xyz", "noextension"}) {
    try {
      openTriangleStream(writeFile(name, "data"));
      FAIL() << name;
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Usage);
      EXPECT_NE(std::string(e.what()).find("supported: .ply, .obj, .stl, .off, .drc"),
                std::string::npos)
          << e.what();
    }
  }
}

TEST(TriangleStream, AMissingFileIsAnIoError) {
  try {
    openTriangleStream(tempPath("does-not-exist.obj"));
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Io);
    EXPECT_NE(std::string(e.what()).find("does-not-exist.obj: cannot open for reading"),
              std::string::npos)
        << e.what();
  }
}

TEST(TriangleStream, ATinyVertexBudgetSpillsAndGivesTheSameTriangles) {
  const std::vector<std::pair<std::string, std::string>> files = {
      {"spill.ply", referencePly()}, {"spill.obj", referenceObj()}, {"spill.off", referenceOff()}};
  ReadOptions tiny;
  tiny.vertexMemoryBudget = 64;
  ReadOptions nowhere = tiny;
  nowhere.temporaryDirectory = tempPath("no-such-dir");
  for (const auto& [name, text] : files) {
    const std::string path = writeFile(name, text);
    EXPECT_EQ(flat(streamAll(path, tiny)), flat(referenceTriangles())) << name;
    // Proof that the vertices did go to a file: with nowhere to put it, it fails.
    EXPECT_NE(streamError(path, nowhere).find("cannot create a temporary vertex file"),
              std::string::npos)
        << name;
  }
}

TEST(TriangleStream, BytesInMemoryReadAsTheFileWould) {
  // openMeshStream with the bytes (the fuzzer's way in) against the file on disk.
  const std::vector<std::pair<std::string, std::string>> files = {{"memory.ply", referencePly()},
                                                                  {"memory.obj", referenceObj()},
                                                                  {"memory.off", referenceOff()}};
  for (const auto& [name, text] : files) {
    auto stream = openMeshStream(MeshSource{"in-memory-" + name, text}, ReadOptions{});
    std::vector<Triangle> batch, all;
    while (stream->next(batch, 3) > 0) all.insert(all.end(), batch.begin(), batch.end());
    EXPECT_EQ(flat(all), flat(streamAll(writeFile(name, text)))) << name;
    EXPECT_EQ(stream->path(), "in-memory-" + name);
  }
  try {
    const std::string text = "v 0 0 0\nf 1 2 3\n";
    std::vector<Triangle> batch;
    openMeshStream(MeshSource{"bad.obj", text}, ReadOptions{})->next(batch, 8);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(
        std::string(e.what()).find("bad.obj:2: face 0: vertex index 2 out of range (1 vertices)"),
        std::string::npos)
        << e.what();
  }
}

TEST(TriangleStream, BatchesOfSevenFromAHundredAcrossPolygons) {
  // 51 vertices in a strip and 50 quads: 100 triangles, batches cut quads in two.
  std::string s = "OFF\n102 50 0\n";
  for (int i = 0; i < 51; ++i) s += std::to_string(i) + " 0 0\n" + std::to_string(i) + " 1 0\n";
  for (int q = 0; q < 50; ++q)
    s += "4 " + std::to_string(2 * q) + " " + std::to_string(2 * q + 2) + " " +
         std::to_string(2 * q + 3) + " " + std::to_string(2 * q + 1) + "\n";
  const std::string path = writeFile("strip.off", s);
  auto stream = openTriangleStream(path);
  std::vector<Triangle> batch, all;
  std::vector<size_t> sizes;
  for (;;) {
    const size_t n = stream->next(batch, 7);
    sizes.push_back(n);
    EXPECT_EQ(batch.size(), n);
    all.insert(all.end(), batch.begin(), batch.end());
    if (n == 0) break;
  }
  std::vector<size_t> expected(14, 7);
  expected.push_back(2);
  expected.push_back(0);
  EXPECT_EQ(sizes, expected);
  EXPECT_EQ(flat(all), flat(trianglesOf(readMesh(path))));
  EXPECT_EQ(stream->next(batch, 7), 0u) << "stays at the end";
}

}  // namespace svodag

namespace svodag {

using namespace test;

TEST(TriangleStream, AFileThatGrowsWhileReadIsAnErrorInEveryFormat) {
  // The mapping holds the size at opening: lines appended later were lost
  // without a word by OBJ, OFF and PLY (STL and Draco checked already).
  const std::vector<std::pair<std::string, std::string>> files = {
      {"grow.obj", objOf(kVertices, kPolygons)},
      {"grow.off", "OFF\n" + std::to_string(kVertices.size()) + " " +
                       std::to_string(kPolygons.size()) + " 0\n" + referenceBody()},
      {"grow.ply", referencePly()},
      {"grow.stl",
       "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 "
       "0\nendloop\nendfacet\n"}};
  for (const auto& [name, text] : files) {
    const std::string path = writeFile(name, text);
    auto stream = openTriangleStream(path);
    std::vector<Triangle> part;
    ASSERT_EQ(stream->next(part, 1), 1u) << name;
    std::ofstream(path, std::ios::binary | std::ios::app) << "\n\n";
    // A modification time a second on, as a later write has on any file system.
    std::filesystem::last_write_time(
        path, std::filesystem::last_write_time(path) + std::chrono::seconds(1));
    try {
      while (stream->next(part, 64) > 0) {
      }
      ADD_FAILURE() << name << ": read to the end without an error";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Io) << name;
      EXPECT_NE(std::string(e.what()).find(name + ": the file changed"), std::string::npos)
          << e.what();
    }
  }
}

}  // namespace svodag

namespace svodag {

// The files a build's manifest checks (pipeline/resume.h): each file the
// colour reads besides the mesh, once read through, and none without colour.
TEST(TriangleStream, ColourSideFilesAreEveryFileTheColourReads) {
  const std::string avocado = std::string(SVODAG_SOURCE_DIR) + "/data/colour/avocado/";
  auto sideFiles = [&](const std::string& name, bool colour) {
    ReadOptions options;
    options.colour = colour;
    auto stream = openTriangleStream(avocado + name, options);
    std::vector<Triangle> batch;
    while (stream->next(batch, 4096) > 0) {
    }
    std::vector<std::string> names;
    for (const std::string& path : meshSideFiles(*stream))
      names.push_back(std::filesystem::path(path).filename().string());
    return names;
  };
  using Names = std::vector<std::string>;
  EXPECT_EQ(sideFiles("Avocado_lite.obj", true),
            (Names{"Avocado_baseColor_1024.png", "Avocado_lite.mtl"}));
  EXPECT_EQ(sideFiles("Avocado_lite.gltf", true),
            (Names{"Avocado.bin", "Avocado_baseColor_1024.png"}));
  EXPECT_EQ(sideFiles("Avocado_lite.ply", true), Names{});
  EXPECT_EQ(sideFiles("Avocado_lite.obj", false), Names{});
  // Without colour its triangles' buffer alone: no image is read.
  EXPECT_EQ(sideFiles("Avocado_lite.gltf", false), (Names{"Avocado.bin"}));
}

}  // namespace svodag
