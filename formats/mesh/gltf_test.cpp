// glTF 2.0 through tinygltf: positions under node transforms, colours from
// baseColorFactor, COLOR_0 and baseColorTexture, and the faults.
#include <cmath>
#include <cstdlib>

#include "formats/mesh/mesh_test_support.h"

namespace svodag {

using namespace test;

namespace {

template <typename T>
void put(std::string& bytes, T value) {
  bytes.append(reinterpret_cast<const char*>(&value), sizeof value);
}

// One triangle, (0,0,0) (1,0,0) (0,1,0), with COLOR_0 of `colours` entries
// (float RGB), under a node translated by (10, 0, 0) and scaled by 2;
// `material` goes into the primitive, `more` into the top-level object.
std::string triangleGltf(int colours, const std::string& material, const std::string& more = "") {
  std::string buffer;
  for (float c : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) put(buffer, c);
  for (int i = 0; i < colours; ++i)
    for (float c : {0.25f * float(i), 0.5f, 1.0f}) put(buffer, c);
  const std::string colourAccessor = colours > 0
                                         ? R"(,{"bufferView":1,"componentType":5126,"count":)" +
                                               std::to_string(colours) + R"(,"type":"VEC3"})"
                                         : "";
  const std::string colourView = colours > 0 ? R"(,{"buffer":0,"byteOffset":36,"byteLength":)" +
                                                   std::to_string(12 * colours) + "}"
                                             : "";
  return R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],)"
         R"("nodes":[{"mesh":0,"translation":[10,0,0],"scale":[2,2,2]}],)"
         R"("meshes":[{"primitives":[{"attributes":{"POSITION":0)" +
         std::string(colours > 0 ? R"(,"COLOR_0":1)" : "") + "}" + material +
         "}]}],"
         R"("accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]})" +
         colourAccessor + "]," + R"("bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":36})" +
         colourView + "]," + R"("buffers":[{"byteLength":)" + std::to_string(buffer.size()) +
         R"(,"uri":"data:application/octet-stream;base64,)" + base64(buffer) + R"("}])" + more +
         "}";
}

ReadOptions withColour() {
  ReadOptions options;
  options.colour = true;
  return options;
}

std::vector<SurfaceColour> coloursOf(const std::string& path,
                                     std::vector<Triangle>* triangles = nullptr) {
  auto stream = openTriangleStream(path, withColour());
  std::vector<Triangle> part;
  std::vector<SurfaceColour> colours;
  while (stream->next(part, 64) > 0) {
    if (triangles) triangles->insert(triangles->end(), part.begin(), part.end());
    if (stream->colours())
      colours.insert(colours.end(), stream->colours()->begin(), stream->colours()->end());
  }
  return colours;
}

}  // namespace

TEST(GltfReader, NodeTransformsAndVertexColoursTimesTheBaseColourFactor) {
  const std::string path = writeFile(
      "tri.gltf",
      triangleGltf(3, R"(,"material":0)",
                   R"(,"materials":[{"pbrMetallicRoughness":{"baseColorFactor":[0.5,1,1,1]}}])"));
  std::vector<Triangle> triangles;
  const std::vector<SurfaceColour> colours = coloursOf(path, &triangles);
  ASSERT_EQ(triangles.size(), 1u);
  EXPECT_EQ(triangles[0].v[1], (Point3{12, 0, 0}));
  EXPECT_EQ(triangles[0].v[2], (Point3{10, 2, 0}));
  ASSERT_EQ(colours.size(), 1u);
  EXPECT_TRUE(colours[0].coloured);
  EXPECT_EQ(colours[0].corner[2],
            (LinearRgb{0.25f, 0.5f, 1.0f}));  // COLOR_0 is linear, times the factor
  EXPECT_EQ(colours[0].texture, -1);
}

TEST(GltfReader, WithoutColourTheStreamHasNoneAndAColourCountMustMatch) {
  EXPECT_TRUE(coloursOf(writeFile("plain.gltf", triangleGltf(0, ""))).empty());
  const std::string bad = writeFile("bad.gltf", triangleGltf(2, ""));
  EXPECT_EQ(streamError(bad, withColour()),
            bad + ": mesh 0 primitive 0: COLOR_0 has 2 colours for 3 vertices");
  const std::string junk = writeFile("junk.glb", "glTF but not really");
  EXPECT_EQ(streamError(junk).rfind(junk + ": ", 0), 0u) << streamError(junk);
}

TEST(GltfReader, ARequiredExtensionItDoesNotApplyIsRefused) {
  const auto requiring = [](const std::string& name, const std::string& extensions) {
    return writeFile(name, triangleGltf(0, "", R"(,"extensionsRequired":[)" + extensions + "]"));
  };
  // Meshopt-compressed buffers would read as garbage geometry.
  const std::string meshopt = requiring("meshopt.gltf", R"("EXT_meshopt_compression")");
  EXPECT_EQ(streamError(meshopt),
            meshopt +
                ": extensionsRequired: EXT_meshopt_compression is not supported (this reader "
                "applies KHR_draco_mesh_compression, KHR_mesh_quantization, KHR_texture_transform "
                "and the KHR_materials_ extensions)");
  // A texture container matters only where colour is read.
  const std::string basisu = requiring("basisu.gltf", R"("KHR_texture_basisu")");
  EXPECT_NE(streamError(basisu, withColour()).find("KHR_texture_basisu is not supported"),
            std::string::npos);
  EXPECT_TRUE(
      coloursOf(requiring("ok.gltf", R"("KHR_mesh_quantization","KHR_materials_unlit")")).empty());
  auto plain = openTriangleStream(basisu);
  std::vector<Triangle> part;
  EXPECT_EQ(plain->next(part, 8), 1u);
}

TEST(GltfReader, TheTexturedSamplesMatchTheirObjForms) {
  const std::string root = std::string(SVODAG_SOURCE_DIR) + "/data/colour/";
  // The avocado's glTF turns it 180 degrees about y in a node; its OBJ has that baked in.
  std::vector<Triangle> gltf, obj;
  const std::vector<SurfaceColour> colours = coloursOf(root + "avocado/Avocado_lite.gltf", &gltf);
  coloursOf(root + "avocado/Avocado_lite.obj", &obj);
  ASSERT_EQ(gltf.size(), obj.size());
  double worst = 0;
  for (size_t t = 0; t < gltf.size(); ++t)
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a)
        worst = std::max(worst, std::abs(gltf[t].v[k][a] - obj[t].v[k][a]));
  EXPECT_LT(worst, 1e-6);
  ASSERT_EQ(colours.size(), gltf.size());
  EXPECT_EQ(colours[0].texture, 0);
  auto glb = openTriangleStream(root + "lee-perry-smith/LeePerrySmith_plain.glb", withColour());
  std::vector<Triangle> part;
  uint64_t count = 0;
  while (glb->next(part, 4096) > 0) count += part.size();
  EXPECT_EQ(count, 17684u);
  const std::vector<TextureRef> textures = glb->textures();
  ASSERT_EQ(textures.size(), 1u);
  ASSERT_TRUE(textures[0].decoded);
  EXPECT_EQ(textures[0].width, 1024);
}

}  // namespace svodag

namespace svodag {

using namespace test;

TEST(GltfReader, DracoCompressedPrimitivesDecodeWithTheirColours) {
  if (std::system("command -v draco_encoder >/dev/null 2>&1") != 0)
    FAIL() << "draco_encoder (Debian's draco, deploy/install-deps.sh) is not on PATH";
  const std::string ply =
      writeFile("dc.ply",
                "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
                "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                "0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 0 0 255\n3 0 1 2\n");
  const std::string drc = tempPath("dc.drc");
  ASSERT_EQ(std::system(
                ("draco_encoder -i '" + ply + "' -o '" + drc + "' -qp 0 >/dev/null 2>&1").c_str()),
            0);
  std::ifstream in(drc, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string gltf =
      R"({"asset":{"version":"2.0"},"extensionsUsed":["KHR_draco_mesh_compression"],)"
      R"("extensionsRequired":["KHR_draco_mesh_compression"],"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],)"
      R"("meshes":[{"primitives":[{"attributes":{"POSITION":0,"COLOR_0":1},"extensions":)"
      R"({"KHR_draco_mesh_compression":{"bufferView":0,"attributes":{"POSITION":0,"COLOR_0":1}}}}]}],)"
      R"("accessors":[{"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]},)"
      R"({"componentType":5121,"normalized":true,"count":3,"type":"VEC3"}],)"
      R"("bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":)" +
      std::to_string(bytes.size()) + R"(}],"buffers":[{"byteLength":)" +
      std::to_string(bytes.size()) + R"(,"uri":"data:application/octet-stream;base64,)" +
      base64(bytes) + R"("}]})";
  std::vector<Triangle> triangles;
  const std::vector<SurfaceColour> colours = coloursOf(writeFile("dc.gltf", gltf), &triangles);
  ASSERT_EQ(triangles.size(), 1u);
  EXPECT_EQ(canonical(triangles), canonical({Triangle{{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}}}));
  ASSERT_EQ(colours.size(), 1u);
  // Whatever order Draco gives the corners, each keeps its colour: red at the origin.
  for (int k = 0; k < 3; ++k)
    if (triangles[0].v[size_t(k)] == Point3{0, 0, 0}) {
      EXPECT_EQ(colours[0].corner[size_t(k)], (LinearRgb{1, 0, 0}));
    }
  // What Draco's encoder writes (its Box_Draco.glb): an indices accessor without a buffer view,
  // which tinygltf 2.8 refuses alone.
  std::string indexed = gltf;
  const std::string attributes = R"("COLOR_0":1},"extensions")";
  indexed.replace(indexed.find(attributes), attributes.size(),
                  R"("COLOR_0":1},"indices":2,"extensions")");
  const std::string lastAccessor = R"("type":"VEC3"}])";
  indexed.replace(indexed.find(lastAccessor), lastAccessor.size(),
                  R"("type":"VEC3"},{"componentType":5125,"count":3,"type":"SCALAR"}])");
  const std::string indexedPath = writeFile("dci.gltf", indexed);
  EXPECT_EQ(streamError(indexedPath), "");
  triangles.clear();
  EXPECT_EQ(coloursOf(indexedPath, &triangles), colours);
  EXPECT_EQ(canonical(triangles), canonical({Triangle{{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}}}));
  // The same as a .glb of one JSON chunk (the JSON is rewritten inside its chunk).
  std::string json = indexed;
  json.resize((json.size() + 3) / 4 * 4, ' ');
  std::string glb = "glTF";
  put(glb, uint32_t(2));
  put(glb, uint32_t(20 + json.size()));
  put(glb, uint32_t(json.size()));
  put(glb, uint32_t(0x4E4F534A));  // "JSON"
  glb += json;
  triangles.clear();
  EXPECT_EQ(coloursOf(writeFile("dci.glb", glb), &triangles), colours);
  EXPECT_EQ(triangles.size(), 1u);
}

}  // namespace svodag
