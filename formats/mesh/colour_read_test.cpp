// The surface colours the mesh readers give (docs/colour.md): PLY vertex and
// face colours, OBJ + MTL flat colours and textures, and their errors.
#include <cstring>

#include "formats/mesh/mesh_test_support.h"

namespace svodag {

using namespace test;

namespace {

struct Coloured {
  std::vector<Triangle> triangles;
  std::vector<SurfaceColour> colours;
  bool hasColours = false;
  std::vector<TextureRef> textures;
};

ReadOptions withColour() {
  ReadOptions options;
  options.colour = true;
  return options;
}

Coloured streamColoured(const std::string& path, const ReadOptions& options = withColour()) {
  auto stream = openTriangleStream(path, options);
  Coloured out;
  std::vector<Triangle> part;
  while (stream->next(part, 2) > 0) {
    out.triangles.insert(out.triangles.end(), part.begin(), part.end());
    if (const auto* c = stream->colours()) {
      EXPECT_EQ(c->size(), part.size());
      out.colours.insert(out.colours.end(), c->begin(), c->end());
      out.hasColours = true;
    }
  }
  out.textures = stream->textures();
  return out;
}

std::string streamError(const ReadOptions& options, const std::string& path) {
  return test::streamError(path, options);
}

std::vector<std::string> streamWarningsWithColour(const std::string& path) {
  auto stream = openTriangleStream(path, withColour());
  std::vector<Triangle> part;
  while (stream->next(part, 64) > 0) {
  }
  return stream->warnings();
}

LinearRgb srgb8(uint8_t r, uint8_t g, uint8_t b) {
  return {srgb8ToLinear(r), srgb8ToLinear(g), srgb8ToLinear(b)};
}

const char* const kPlyHead =
    "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float "
    "z\n";

template <typename T>
void append(std::string& bytes, T value) {
  bytes.append(reinterpret_cast<const char*>(&value), sizeof value);
}

}  // namespace

TEST(ColourRead, SrgbRoundTripsEvery8BitCode) {
  for (int code = 0; code < 256; ++code)
    EXPECT_EQ(linearToSrgb8(srgb8ToLinear(uint8_t(code))), code);
  EXPECT_NEAR(srgb8ToLinear(128), 0.2158605, 1e-6);  // IEC 61966-2-1
}

TEST(ColourRead, PlyVertexColoursAsUcharAreDecodedPerCorner) {
  const std::string path =
      writeFile("vc.ply", std::string(kPlyHead) +
                              "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                              "property uchar alpha\nelement face 2\nproperty list uchar int "
                              "vertex_indices\nend_header\n"
                              "0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n1 1 0 0 0 255 255\n"
                              "0 1 0 128 128 128 0\n3 0 1 2\n3 0 2 3\n");
  const Coloured c = streamColoured(path);
  ASSERT_TRUE(c.hasColours);
  ASSERT_EQ(c.colours.size(), 2u);
  EXPECT_TRUE(c.colours[0].coloured);
  EXPECT_EQ(c.colours[0].texture, -1);
  EXPECT_EQ(c.colours[0].corner[0], srgb8(255, 0, 0));
  EXPECT_EQ(c.colours[0].corner[1], srgb8(0, 255, 0));
  EXPECT_EQ(c.colours[0].corner[2], srgb8(0, 0, 255));
  EXPECT_EQ(c.colours[1].corner[2], srgb8(128, 128, 128));
}

TEST(ColourRead, PlyBinaryUshortAndFloatAndDiffuseNames) {
  std::string bytes =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float "
      "y\nproperty float z\n"
      "property ushort diffuse_red\nproperty float diffuse_green\nproperty uchar diffuse_blue\n"
      "element face 1\nproperty list uchar uint vertex_indices\nend_header\n";
  const float xyz[3][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  for (int v = 0; v < 3; ++v) {
    for (float x : xyz[v]) append(bytes, x);
    append(bytes, uint16_t(v == 0 ? 65535 : 0));
    append(bytes, float(v == 1 ? 0.5f : 0.0f));
    append(bytes, uint8_t(v == 2 ? 51 : 0));
  }
  append(bytes, uint8_t(3));
  for (uint32_t i : {0u, 1u, 2u}) append(bytes, i);
  const Coloured c = streamColoured(writeFile("vcb.ply", bytes));
  ASSERT_EQ(c.colours.size(), 1u);
  EXPECT_EQ(c.colours[0].corner[0], (LinearRgb{1.0f, 0.0f, 0.0f}));
  EXPECT_EQ(c.colours[0].corner[1], (LinearRgb{0.0f, srgbToLinear(0.5f), 0.0f}));
  EXPECT_EQ(c.colours[0].corner[2], (LinearRgb{0.0f, 0.0f, srgb8ToLinear(51)}));
}

TEST(ColourRead, PlyFaceColourWinsOverVertexColour) {
  const std::string path = writeFile(
      "fc.ply", std::string(kPlyHead) +
                    "element face 2\nproperty list uchar int vertex_indices\n"
                    "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
                    "0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3 10 20 30\n3 0 2 3 0 0 0\n");
  const Coloured c = streamColoured(path);
  ASSERT_EQ(c.colours.size(), 3u);  // the quad's two triangles, then the triangle
  for (int k = 0; k < 3; ++k) EXPECT_EQ(c.colours[0].corner[size_t(k)], srgb8(10, 20, 30));
  EXPECT_EQ(c.colours[1].corner[0], srgb8(10, 20, 30));
  EXPECT_EQ(c.colours[2].corner[1], srgb8(0, 0, 0));
}

TEST(ColourRead, WithoutColourOrWithColourOffTheStreamHasNone) {
  const std::string plain = writeFile("plain.ply", referencePly());
  EXPECT_FALSE(streamColoured(plain).hasColours);
  const std::string coloured = writeFile(
      "vc2.ply", std::string(kPlyHead) +
                     "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                     "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                     "0 0 0 1 2 3\n1 0 0 1 2 3\n1 1 0 1 2 3\n0 1 0 1 2 3\n3 0 1 2\n");
  const Coloured none = streamColoured(coloured, ReadOptions{});
  EXPECT_FALSE(none.hasColours);
  EXPECT_EQ(flat(none.triangles), flat(streamColoured(coloured).triangles));
}

TEST(ColourRead, PlyColourFaultsNameTheFileAndThePlace) {
  // Colour properties that are not one colour leave the shape as it was, uncoloured.
  const std::string partial =
      writeFile("partial.ply", std::string(kPlyHead) +
                                   "property uchar red\nproperty uchar green\nelement face 1\n"
                                   "property list uchar int vertex_indices\nend_header\n"
                                   "0 0 0 1 1\n1 0 0 1 1\n1 1 0 1 1\n0 1 0 1 1\n3 0 1 2\n");
  EXPECT_FALSE(streamColoured(partial).hasColours);
  EXPECT_EQ(streamWarningsWithColour(partial),
            std::vector<std::string>{
                partial + ":3: element 'vertex': some of red, green and blue but not all three; "
                          "read without colour"});
  const std::string badType = writeFile(
      "badtype.ply", std::string(kPlyHead) +
                         "property int red\nproperty int green\nproperty int blue\n"
                         "element face 0\nproperty list uchar int vertex_indices\nend_header\n"
                         "0 0 0 1 1 1\n1 0 0 1 1 1\n1 1 0 1 1 1\n0 1 0 1 1 1\n");
  EXPECT_EQ(streamWarningsWithColour(badType),
            std::vector<std::string>{
                badType + ":3: element 'vertex': colour property 'blue' is neither uchar, ushort, "
                          "float nor double; read without colour"});
  const std::string nan = writeFile(
      "nan.ply", std::string(kPlyHead) +
                     "property float red\nproperty float green\nproperty float blue\n"
                     "element face 0\nproperty list uchar int vertex_indices\nend_header\n"
                     "0 0 0 1 1 1\n1 0 0 1 nan 1\n1 1 0 1 1 1\n0 1 0 1 1 1\n");
  EXPECT_EQ(streamError(withColour(), nan), nan + ": vertex 1: colour 'green' is NaN or infinite");
  // Float colours are fractions: 0..255 written as floats (or a negative) was clamped, white.
  const std::string wide = writeFile(
      "wide.ply", std::string(kPlyHead) +
                      "property float red\nproperty float green\nproperty double blue\n"
                      "element face 0\nproperty list uchar int vertex_indices\nend_header\n"
                      "0 0 0 1 1 1\n1 0 0 0 0 0\n1 1 0 0.5 0.5 128\n0 1 0 1 1 1\n");
  EXPECT_EQ(streamError(withColour(), wide),
            wide +
                ": vertex 2: colour 'blue' is 128, outside [0, 1] (a float colour is a "
                "fraction; 8- or 16-bit codes are uchar or ushort)");
  const std::string negative = writeFile(
      "negative.ply", std::string(kPlyHead) +
                          "property float red\nproperty float green\nproperty float blue\n"
                          "element face 0\nproperty list uchar int vertex_indices\nend_header\n"
                          "0 0 0 -0.25 1 1\n1 0 0 0 0 0\n1 1 0 0 0 0\n0 1 0 1 1 1\n");
  EXPECT_EQ(streamError(withColour(), negative),
            negative +
                ": vertex 0: colour 'red' is -0.25, outside [0, 1] (a float colour is a "
                "fraction; 8- or 16-bit codes are uchar or ushort)");
}

TEST(ColourRead, ObjFlatColoursTexturesAndWrapModes) {
  const std::string dir = tempPath("objdir");
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/tex.png") << "not read by the mesh reader";
  std::ofstream(dir + "/m.mtl")
      << "newmtl red\nKd 1 0 0\nnewmtl tex\nKd 0.5 0.5 0.5\nmap_Kd -clamp on tex.png\n"
         "newmtl wrap\nmap_Kd tex.png\n";
  std::ofstream(dir + "/m.obj")
      << "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0.25 2\n"
         "f 1 2 3\nusemtl red\nf 1 2 3\nusemtl tex\nf 1/1 2/2 3/3\nusemtl wrap\nf 3/3 1/1 2/-2\n";
  const Coloured c = streamColoured(dir + "/m.obj");
  ASSERT_EQ(c.colours.size(), 4u);
  EXPECT_FALSE(c.colours[0].coloured);  // before any usemtl
  EXPECT_TRUE(c.colours[1].coloured);
  EXPECT_EQ(c.colours[1].corner[2], (LinearRgb{1, 0, 0}));
  EXPECT_EQ(c.colours[1].texture, -1);
  EXPECT_EQ(c.colours[2].texture, 0);
  EXPECT_EQ(c.colours[2].corner[0], (LinearRgb{0.5f, 0.5f, 0.5f}));
  EXPECT_EQ(c.colours[2].uv[2], (std::array<float, 2>{0.25f, 2.0f}));
  EXPECT_EQ(c.colours[3].texture, 1);
  EXPECT_EQ(c.colours[3].corner[0], (LinearRgb{1, 1, 1}));
  EXPECT_EQ(c.colours[3].uv[0], (std::array<float, 2>{0.25f, 2.0f}));
  EXPECT_EQ(c.colours[3].uv[2], (std::array<float, 2>{1.0f, 0.0f}));
  ASSERT_EQ(c.textures.size(), 2u);
  EXPECT_EQ(c.textures[0].path, dir + "/tex.png");
  EXPECT_EQ(c.textures[0].place, dir + "/m.mtl:5");
  EXPECT_EQ(c.textures[0].wrapU, WrapMode::Clamp);
  EXPECT_EQ(c.textures[1].wrapV, WrapMode::Repeat);
  // Colour off reads neither the MTL nor the coordinates.
  EXPECT_FALSE(streamColoured(dir + "/m.obj", ReadOptions{}).hasColours);
}

// Found by the mesh fuzzer: "mtllib /" named a folder, and the read failed
// with an I/O error. A library that is no regular file is a missing one.
TEST(ColourRead, AMaterialLibraryThatIsNoFileIsWarnedAndUncoloured) {
  const std::string dir = tempPath("objfolder");
  std::filesystem::create_directories(dir + "/folder.mtl");
  const std::string path = dir + "/f.obj";
  std::ofstream(path) << "mtllib folder.mtl /\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
  EXPECT_EQ(streamError(withColour(), path), "");
  const std::vector<std::string> warnings = streamWarningsWithColour(path);
  ASSERT_EQ(warnings.size(), 2u);
  EXPECT_NE(warnings[0].find("folder.mtl: not a regular file"), std::string::npos) << warnings[0];
}

TEST(ColourRead, ObjColourFaultsNameTheFileAndThePlace) {
  const std::string dir = tempPath("objbad");
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/t.png") << "x";
  std::ofstream(dir + "/missing.mtl") << "newmtl a\n\nmap_Kd gone.png\n";
  std::ofstream(dir + "/ok.mtl") << "newmtl a\nmap_Kd t.png\n";
  auto obj = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + "/" + name) << text;
    return dir + "/" + name;
  };
  // A face of the material: a texture no face uses is not looked for.
  EXPECT_EQ(streamError(withColour(), obj("a.obj",
                                          "mtllib missing.mtl\nv 0 0 0\nv 1 0 0\n"
                                          "v 0 1 0\nvt 0 0\nusemtl a\nf 1/1 2/1 3/1\n")),
            dir + "/missing.mtl:3: texture " + dir + "/gone.png: " + std::strerror(ENOENT));
  EXPECT_EQ(streamError(withColour(), obj("b.obj", "mtllib ok.mtl\nv 0 0 0\nvt nan 0\n")),
            dir + "/b.obj:3: vt: texture coordinate is NaN or infinite");
  EXPECT_EQ(
      streamError(withColour(),
                  obj("c.obj", "mtllib ok.mtl\nusemtl a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")),
      dir +
          "/c.obj:6: face 0: corner '1' has no texture coordinate, and its material 'a' has a "
          "texture (" +
          dir + "/ok.mtl:2)");
  EXPECT_EQ(
      streamError(
          withColour(),
          obj("d.obj",
              "mtllib ok.mtl\nusemtl a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/2 3/1\n")),
      dir +
          "/d.obj:7: face 0: corner '2/2': texture coordinate index 2 out of range (1 texture "
          "coordinates)");
  std::ofstream(dir + "/opt.mtl") << "newmtl a\nmap_Kd -s 2 2 1 t.png\n";
  // A face of the material: an unused material's option is no fault.
  EXPECT_EQ(streamError(withColour(), obj("e.obj",
                                          "mtllib opt.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n"
                                          "usemtl a\nf 1/1 2/1 3/1\n")),
            dir + "/opt.mtl:2: map_Kd option -s (a texture offset or scale) is not supported");
  // An MTL that is not there: the shape is read, uncoloured, with a warning.
  const std::string lone =
      obj("f.obj", "mtllib nowhere.mtl\nusemtl a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  const Coloured c = streamColoured(lone);
  ASSERT_EQ(c.colours.size(), 1u);
  EXPECT_FALSE(c.colours[0].coloured);
  const std::vector<std::string> warnings = streamWarningsWithColour(lone);
  ASSERT_EQ(warnings.size(), 2u);
  EXPECT_EQ(warnings[0], lone + ":1: material library " + dir + "/nowhere.mtl: " +
                             std::strerror(ENOENT) + "; its materials are uncoloured");
}

TEST(ColourRead, EveryCorpusMeshReadsAlikeWithColourOnAndOff) {
  // The readers' hostile corpus: colour on gives the same triangles, or the same error.
  for (const auto& entry :
       std::filesystem::directory_iterator(std::string(SVODAG_SOURCE_DIR) + "/tests/corpus/mesh")) {
    const std::string path = entry.path().string();
    std::string off, on;
    std::vector<Triangle> plain, coloured;
    try {
      plain = streamAll(path);
    } catch (const std::exception& e) {
      off = e.what();
    }
    try {
      coloured = streamAll(path, withColour());
    } catch (const std::exception& e) {
      on = e.what();
    }
    EXPECT_EQ(on, off) << path;
    EXPECT_EQ(flat(coloured), flat(plain)) << path;
  }
}

TEST(ColourRead, TheSampleScansReadWithAColourPerTriangle) {
  const std::string root = std::string(SVODAG_SOURCE_DIR) + "/data/colour/";
  for (const std::string name : {"avocado/Avocado_lite", "lee-perry-smith/LeePerrySmith"}) {
    const Coloured ply = streamColoured(root + name + ".ply");
    const Coloured obj = streamColoured(root + name + ".obj");
    EXPECT_EQ(ply.colours.size(), ply.triangles.size());
    EXPECT_EQ(obj.colours.size(), obj.triangles.size());
    EXPECT_EQ(obj.textures.size(), 1u);
    EXPECT_TRUE(ply.colours.front().coloured);
    EXPECT_EQ(obj.colours.back().texture, 0);
  }
}

}  // namespace svodag
