// The colour readers under hostile input (glTF, OBJ + MTL): counts and
// offsets that overflow, node graphs that are no forest, values that are no
// colour, images that are no files or too large. Each case an error naming
// the file and the place, never a crash, a hang or a wrong read.
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>

#include "formats/file_mapping.h"
#include "formats/mesh/mesh_test_support.h"

#define STB_IMAGE_WRITE_IMPLEMENTATION
#define STB_IMAGE_WRITE_STATIC
#include <stb/stb_image_write.h>

namespace svodag {

using namespace test;

namespace {

ReadOptions withColour() {
  ReadOptions options;
  options.colour = true;
  return options;
}

std::string floats(std::initializer_list<float> values) {
  std::string s;
  for (float v : values) s.append(reinterpret_cast<const char*>(&v), sizeof v);
  return s;
}

// The triangle (0,0,0) (1,0,0) (0,1,0) as 36 bytes of floats.
const std::string kTriangle = floats({0, 0, 0, 1, 0, 0, 0, 1, 0});

std::string dataUri(const std::string& bytes) {
  return "data:application/octet-stream;base64," + base64(bytes);
}

// A buffer view's JSON object: `length` bytes of `buffer` from `offset`.
std::string bufferView(uint64_t offset, uint64_t length, int buffer = 0) {
  return R"({"buffer":)" + std::to_string(buffer) + R"(,"byteOffset":)" + std::to_string(offset) +
         R"(,"byteLength":)" + std::to_string(length) + "}";
}

// An accessor of three floats of `type` ("VEC3", "VEC2") in buffer view `view`.
std::string floatAccessor(int view, const std::string& type) {
  return R"({"bufferView":)" + std::to_string(view) +
         R"(,"componentType":5126,"count":3,"type":")" + type + R"("})";
}

// A glTF's JSON, member by member: each array field holds the text of its
// elements, and an empty one leaves the member out. By default the scene of
// node 0 draws mesh 0, one triangle at accessor 0 (buffer view 0, the first
// 36 bytes of buffer 0); buffer 0 is `bytes` as a data URI unless `buffers`
// says otherwise. Every field has an initializer (`{}` too), so a designated
// initializer may leave any out without -Wmissing-field-initializers.
struct Gltf {
  std::string bytes = kTriangle;
  std::string members{};  // other top-level members, each followed by a comma
  std::string scenes = R"({"nodes":[0]})";
  std::string nodes = R"({"mesh":0})";
  std::string meshes = R"({"primitives":[{"attributes":{"POSITION":0}}]})";
  std::string accessors = floatAccessor(0, "VEC3");
  std::string views = bufferView(0, 36);
  std::string buffers{};

  std::string json() const {
    std::string text = R"({"asset":{"version":"2.0"},)" + members;
    const std::string buffer = buffers.empty()
                                   ? R"({"byteLength":)" + std::to_string(bytes.size()) +
                                         R"(,"uri":")" + dataUri(bytes) + R"("})"
                                   : buffers;
    for (const auto& [name, elements] : {std::pair<std::string, std::string>{"scenes", scenes},
                                         {"nodes", nodes},
                                         {"meshes", meshes},
                                         {"accessors", accessors},
                                         {"bufferViews", views},
                                         {"buffers", buffer}})
      if (!elements.empty()) text += "\"" + name + "\":[" + elements + "],";
    text.back() = '}';
    return text;
  }
};

// A buffer of `length` bytes in the file `name` beside the glTF.
std::string bufferFile(uint64_t length, const std::string& name) {
  return R"({"byteLength":)" + std::to_string(length) + R"(,"uri":")" + tempPrefix() + name +
         R"("})";
}

std::string error(const std::string& name, const std::string& text) {
  return streamError(writeFile(name, text), withColour());
}

}  // namespace

TEST(GltfAttack, AGltfOfVersionOneOrOfMembersOfAnotherKindIsRefusedByName) {
  // assimp's glTF 1.0 files (TwoBoxes.gltf: objects in dictionaries) and glTF2/wrongTypes: read
  // through tinygltf they were "no triangles", or drawn with their base colour lost.
  const std::string v2 = R"("version":"2.0")";
  const std::string good = Gltf{}.json();
  const std::string reads =
      " (asset.version; this reader reads glTF 2: convert the file, e.g. "
      "with glTF-Pipeline or Blender)";
  for (const auto& [version, named] : {std::pair<std::string, std::string>{R"("1.0")", "1.0"},
                                       {"1", "1"},
                                       {R"("20.0")", "20.0"}}) {
    std::string text = good;
    text.replace(text.find(v2), v2.size(), R"("version":)" + version);
    const std::string path = writeFile("v1.gltf", text);
    EXPECT_EQ(streamError(path), path + ": glTF version " + named + reads);
  }
  const std::string material =
      R"("materials":[{"pbrMetallicRoughness":{"baseColorTexture":{"index":-1}}}],)";
  const std::string drawn = R"({"primitives":[{"attributes":{"POSITION":0},"material":0}]})";
  for (const auto& [gltf, fault] : std::vector<std::pair<Gltf, std::string>>{
           {Gltf{.meshes = R"({"primitives":{"attributes":{"POSITION":0}}})"},
            "mesh 0: primitives is not a JSON array"},
           {Gltf{.meshes = R"({"primitives":[{"attributes":[0]}]})"},
            "mesh 0 primitive 0: attributes is not a JSON object"},
           {Gltf{.meshes = R"({"primitives":[{"attributes":{"POSITION":"0"}}]})"},
            "mesh 0 primitive 0: attribute POSITION is not an index (a whole number from 0)"},
           {Gltf{.nodes = R"({"mesh":"0"})"},
            "node 0: mesh is not an index (a whole number from 0)"},
           {Gltf{.scenes = R"({"nodes":[-1]})"},
            "scene 0: nodes 0 is not an index (a whole number from 0)"},
           {Gltf{.members = material, .meshes = drawn},
            "material 0: pbrMetallicRoughness: baseColorTexture: index is not an index (a whole "
            "number from 0)"},
           {Gltf{.members = R"("materials":[{"pbrMetallicRoughness":["x"]}],)", .meshes = drawn},
            "material 0: pbrMetallicRoughness is not a JSON object"}}) {
    const std::string path = writeFile("kinds.gltf", gltf.json());
    EXPECT_EQ(streamError(path, withColour()), path + ": " + fault);
  }
  // Without colour no material is read, so none is checked: the shape reads as before.
  EXPECT_EQ(streamAll(writeFile("nocolour.gltf", Gltf{.members = material, .meshes = drawn}.json()))
                .size(),
            1u);
}

TEST(GltfAttack, AnAccessorWhoseSizeOverflowsIsRefused) {
  // 3 * 2^62 + 1 elements of 12 bytes: the byte count wraps to 12.
  const std::string e =
      error("count.gltf",
            Gltf{.accessors = R"({"bufferView":0,"componentType":5126,"count":4611686018427387905,)"
                              R"("type":"VEC3"})"}
                .json());
  EXPECT_NE(e.find("count.gltf: mesh 0 primitive 0 POSITION: accessor 0: 4611686018427387905 "
                   "elements do not fit"),
            std::string::npos)
      << e;
}

TEST(GltfAttack, ABufferViewOffsetThatWrapsIsRefused) {
  // The view's offset is 2^64 - 36: offset + length wraps to 0.
  const std::string wraps = bufferView(18446744073709551580u, 36);
  const std::string e = error("offset.gltf", Gltf{.views = wraps}.json());
  EXPECT_NE(e.find("offset.gltf: "), std::string::npos) << e;
  EXPECT_NE(e.find("buffer view 0"), std::string::npos) << e;
  const std::string draco = error(
      "draco-offset.gltf",
      Gltf{.meshes =
               R"({"primitives":[{"attributes":{"POSITION":0},"extensions":)"
               R"({"KHR_draco_mesh_compression":{"bufferView":0,"attributes":{"POSITION":0}}}}]})",
           .accessors = R"({"componentType":5126,"count":3,"type":"VEC3"})",
           .views = wraps}
          .json());
  EXPECT_NE(draco.find("draco-offset.gltf: mesh 0 primitive 0: KHR_draco_mesh_compression: buffer "
                       "view 0 lies outside its buffer"),
            std::string::npos)
      << draco;
}

TEST(GltfAttack, IndicesMustBeUnsignedIntegerScalars) {
  // Float indices (NaN, -1): a conversion to an index that C++ leaves undefined.
  const std::string bytes = kTriangle + floats({0, -1, std::nanf("")});
  for (const std::string& accessor :
       {std::string(R"({"bufferView":1,"componentType":5126,"count":3,"type":"SCALAR"})"),
        std::string(R"({"bufferView":1,"componentType":5125,"count":1,"type":"VEC3"})"),
        std::string(R"({"bufferView":1,"componentType":5122,"count":3,"type":"SCALAR"})")}) {
    const std::string e =
        error("indices.gltf",
              Gltf{.bytes = bytes,
                   .meshes = R"({"primitives":[{"attributes":{"POSITION":0},"indices":1}]})",
                   .accessors = floatAccessor(0, "VEC3") + "," + accessor,
                   .views = bufferView(0, 36) + "," + bufferView(36, 12)}
                  .json());
    EXPECT_NE(e.find("indices.gltf: mesh 0 primitive 0 indices: accessor 1: indices must be "
                     "SCALAR unsigned bytes, shorts or ints"),
              std::string::npos)
        << e;
  }
}

TEST(GltfAttack, NodesOfManyParentsAreInstancesCountedAndCyclesRefused) {
  // A node of four parents (Draco's CubeScaledInstances): drawn under each.
  const std::string shared =
      writeFile("shared.gltf", Gltf{.nodes = R"({"children":[1,2]},{"children":[3]},)"
                                             R"({"children":[3],"translation":[0,0,5]},{"mesh":0})"}
                                   .json());
  const std::vector<Triangle> triangles = streamAll(shared, withColour());
  ASSERT_EQ(triangles.size(), 2u);
  EXPECT_EQ(triangles[1].v[0], (Point3{0, 0, 5}));
  // 20 nodes, each the two children of the one above: 2^20 paths to the last, counted, refused.
  std::string nodes;
  for (int n = 0; n < 20; ++n)
    nodes += R"({"children":[)" + std::to_string(n + 1) + "," + std::to_string(n + 1) + "]},";
  nodes += R"({"mesh":0})";
  const std::string e = error("diamond.gltf", Gltf{.nodes = nodes}.json());
  EXPECT_NE(e.find("diamond.gltf: "), std::string::npos) << e;
  EXPECT_NE(e.find(": more than 1048576 node and primitive instances (nodes shared by several "
                   "parents multiply)"),
            std::string::npos)
      << e;
  const std::string cycle =
      error("cycle.gltf", Gltf{.nodes = R"({"children":[1]},{"children":[0],"mesh":0})"}.json());
  EXPECT_EQ(cycle, tempPath("cycle.gltf") + ": node 0 lies on a cycle");
  // Without scenes, nodes that are all someone's child are a cycle too.
  const std::string rootless =
      error("rootless.gltf",
            Gltf{.scenes = "", .nodes = R"({"children":[1]},{"children":[0],"mesh":0})"}.json());
  EXPECT_EQ(rootless, tempPath("rootless.gltf") + ": node 0 lies on a cycle");
}

TEST(GltfAttack, JsonNestedTooDeepIsRefusedBeforeItOverflowsTheStack) {
  // 200 000 nested arrays in extras: tinygltf's recursion overflowed the stack (a crash, colour
  // or not).
  const std::string deep = std::string(200000, '[') + std::string(200000, ']');
  const std::string path =
      writeFile("deep.gltf",
                R"({"asset":{"version":"2.0","extras":{"brackets":"[[[[[[[[","v":)" + deep + "}}}");
  const std::string e = streamError(path);
  EXPECT_EQ(e, path + ": JSON byte 123: nested deeper than 64 arrays and objects");
  // 64 deep, strings with brackets and escaped quotes, reads.
  const std::string ok = std::string(61, '[') + R"("\"[[[[")" + std::string(61, ']');
  EXPECT_EQ(streamError(writeFile("ok.gltf", Gltf{.members = R"("extras":)" + ok + ","}.json())),
            "");
  // The same in a .glb's JSON chunk.
  std::string json = R"({"asset":{"version":"2.0","extras":)" + deep + "}}";
  json.resize((json.size() + 3) / 4 * 4, ' ');
  std::string glb = "glTF";
  for (uint32_t word : {2u, uint32_t(20 + json.size()), uint32_t(json.size()), 0x4E4F534Au})
    glb.append(reinterpret_cast<const char*>(&word), 4);
  const std::string glbPath = writeFile("deep.glb", glb + json);
  EXPECT_EQ(streamError(glbPath),
            glbPath + ": JSON chunk byte 97: nested deeper than 64 arrays and objects");
}

namespace {

// kTriangle's positions under a sparse accessor that moves vertex `index` to (0, 0, 7);
// `accessor` adds to (or overrides) its members, `base` false drops its buffer view (zeros).
std::string sparseGltf(const std::string& index, const std::string& accessor, bool base = true) {
  const std::string bytes = kTriangle + std::string("\2\0\0\0", 4) + floats({0, 0, 7});
  return Gltf{.bytes = bytes,
              .accessors = "{" + std::string(base ? R"("bufferView":0,)" : "") +
                           R"("componentType":5126,"count":3,"type":"VEC3",)" + accessor +
                           R"("sparse":{"count":1,"indices":{"bufferView":1,"componentType":)" +
                           index + R"(},"values":{"bufferView":2}}})",
              .views = bufferView(0, 36) + "," + bufferView(36, 4) + "," + bufferView(40, 12)}
      .json();
}

}  // namespace

TEST(GltfAttack, SparseAccessorsAreReadAndTheirIndicesChecked) {
  // Khronos' SimpleSparseAccessor: a base, some elements replaced.
  const std::vector<Triangle> moved =
      streamAll(writeFile("sparse.gltf", sparseGltf("5125", "")), withColour());
  ASSERT_EQ(moved.size(), 1u);
  EXPECT_EQ(moved[0].v[0], (Point3{0, 0, 0}));
  EXPECT_EQ(moved[0].v[2], (Point3{0, 0, 7}));
  // Without a buffer view the base is zeros.
  const std::vector<Triangle> zeros =
      streamAll(writeFile("sparse-zeros.gltf", sparseGltf("5125", "", false)), withColour());
  ASSERT_EQ(zeros.size(), 1u);
  EXPECT_EQ(zeros[0].v[1], (Point3{0, 0, 0}));
  EXPECT_EQ(zeros[0].v[2], (Point3{0, 0, 7}));
  // An index past the elements (2 of 2), a float index type, a count of more values than are
  // decoded (a few bytes would declare gigabytes of zeros).
  const std::string where = ": mesh 0 primitive 0 POSITION: accessor 0";
  // The accessor's own "count":3 made 2.
  std::string past = sparseGltf("5125", "");
  past.replace(past.find(R"("count":3,)"), 10, R"("count":2,)");
  std::string path = writeFile("sparse-past.gltf", past);
  EXPECT_NE(streamError(path, withColour()).find(": sparse index 0 is 2, past its 2 elements"),
            std::string::npos)
      << streamError(path, withColour());
  path = writeFile("sparse-float.gltf", sparseGltf("5126", ""));
  EXPECT_EQ(streamError(path, withColour()),
            path + where + ": sparse indices must be unsigned bytes, shorts or ints");
  std::string huge = sparseGltf("5125", "", false);
  huge.replace(huge.find(R"("count":3,)"), 10, R"("count":100000000,)");
  path = writeFile("sparse-huge.gltf", huge);
  EXPECT_EQ(streamError(path, withColour()),
            path + where +
                ": a sparse accessor of 100000000 elements without a buffer view (at most "
                "67108864 values of zeros)");
}

TEST(GltfAttack, WithoutAScenesEveryRootNodeIsDrawnOnce) {
  // A child is drawn under its parent, not once more on its own.
  const std::string path = writeFile(
      "noscene.gltf",
      Gltf{.scenes = "", .nodes = R"({"children":[1],"translation":[5,0,0]},{"mesh":0})"}.json());
  const std::vector<Triangle> triangles = streamAll(path, withColour());
  ASSERT_EQ(triangles.size(), 1u);
  EXPECT_EQ(triangles[0].v[1], (Point3{6, 0, 0}));
}

TEST(GltfAttack, ColoursAndTextureCoordinatesThatAreNoNumbersAreErrors) {
  // The error of a triangle whose COLOR_0 is `rgb`.
  const auto colouredBy = [&](const std::string& name, std::initializer_list<float> rgb) {
    return error(name,
                 Gltf{.bytes = kTriangle + floats(rgb),
                      .meshes = R"({"primitives":[{"attributes":{"POSITION":0,"COLOR_0":1}}]})",
                      .accessors = floatAccessor(0, "VEC3") + "," + floatAccessor(1, "VEC3"),
                      .views = bufferView(0, 36) + "," + bufferView(36, 36)}
                     .json());
  };
  // Vertex 1's green is NaN.
  EXPECT_EQ(
      colouredBy("nan-colour.gltf", {1, 0, 0, 0, std::nanf(""), 0, 0, 0, 1}),
      tempPath("nan-colour.gltf") + ": mesh 0 primitive 0: vertex 1: COLOR_0 is NaN or infinite");
  // Floats past [0, 1] (0..255 written as floats, a negative) were clamped: refused.
  EXPECT_EQ(colouredBy("wide-colour.gltf", {1, 0, 0, 0, 128, 0, 0, 0, 1}),
            tempPath("wide-colour.gltf") +
                ": mesh 0 primitive 0: vertex 1: COLOR_0 is 128, outside [0, 1]");
  EXPECT_EQ(colouredBy("negative-colour.gltf", {-0.5f, 0, 0, 0, 1, 0, 0, 0, 1}),
            tempPath("negative-colour.gltf") +
                ": mesh 0 primitive 0: vertex 0: COLOR_0 is -0.5, outside [0, 1]");
}

TEST(GltfAttack, ABaseColorFactorOutsideZeroToOneIsAnErrorNamingTheMaterial) {
  // The spec bounds baseColorFactor to [0, 1]: 1e300 and -5 were clamped without a word.
  const auto factored = [&](const std::string& factor) {
    return Gltf{.members = R"("materials":[{},{"pbrMetallicRoughness":{"baseColorFactor":)" +
                           factor + "}}],",
                .meshes = R"({"primitives":[{"attributes":{"POSITION":0},"material":1}]})"}
        .json();
  };
  EXPECT_EQ(error("huge-factor.gltf", factored("[1e300,0.5,0.5,1]")),
            tempPath("huge-factor.gltf") +
                ": mesh 0 primitive 0: material 1: baseColorFactor[0] is 1e+300, outside [0, 1]");
  EXPECT_EQ(error("negative-factor.gltf", factored("[0.5,-5,0.5,1]")),
            tempPath("negative-factor.gltf") +
                ": mesh 0 primitive 0: material 1: baseColorFactor[1] is -5, outside [0, 1]");
  // Within the slack of an exporter's rounding: read, as 1.
  const std::string path = writeFile("round-factor.gltf", factored("[0.5,0.5,1.0000005,1]"));
  auto stream = openTriangleStream(path, withColour());
  std::vector<Triangle> part;
  ASSERT_EQ(stream->next(part, 4), 1u);
  EXPECT_EQ(stream->colours()->at(0).corner[0], (LinearRgb{0.5f, 0.5f, 1}));
  // Without colour the shape reads.
  EXPECT_EQ(streamAll(tempPath("huge-factor.gltf")).size(), 1u);
}

namespace {

// A PNG of `width` x `height` texels, `rgb` three bytes each.
std::string pngOf(int width, int height, const uint8_t* rgb) {
  std::string png;
  stbi_write_png_to_func(
      [](void* context, void* data, int size) {
        static_cast<std::string*>(context)->append(static_cast<const char*>(data), size_t(size));
      },
      &png, width, height, 3, rgb, width * 3);
  return png;
}

// kTriangle with texture coordinates, textured by `image` (a JSON object); `views` adds buffer
// views after the two of its accessors.
std::string texturedTriangle(const std::string& image, const std::string& views) {
  return Gltf{
      .bytes = kTriangle + floats({0, 0, 1, 0, 0, 1}),
      .members = R"("materials":[{"pbrMetallicRoughness":{"baseColorTexture":{"index":0}}}],)"
                 R"("textures":[{"source":0}],"images":[)" +
                 image + "],",
      .meshes = R"({"primitives":[{"attributes":{"POSITION":0,"TEXCOORD_0":1},"material":0}]})",
      .accessors = floatAccessor(0, "VEC3") + "," + floatAccessor(1, "VEC2"),
      .views = bufferView(0, 36) + "," + bufferView(36, 24) + views}
      .json();
}

}  // namespace

TEST(GltfAttack, AnImageLargerThanATextureIsRefusedBeforeItIsDecoded) {
  // 70000 x 1 texels: stb_image would decode it; a texture has at most 65536 a side.
  const std::string png = pngOf(70000, 1, std::vector<uint8_t>(70000 * 3, 128).data());
  const std::string bytes = kTriangle + floats({0, 0, 1, 0, 0, 1});
  const std::string e =
      error("wide.gltf", texturedTriangle(R"({"uri":")" + dataUri(png) + R"("})", ""));
  EXPECT_NE(e.find("wide.gltf: "), std::string::npos) << e;
  EXPECT_NE(e.find("image 0"), std::string::npos) << e;
  EXPECT_NE(e.find("70000 x 1"), std::string::npos) << e;
}

// A glTF's images are decoded by its reader (stb_image), not by the texture module: they were
// held to no budget (a PNG of 800 KB declaring 16384 x 16384 texels took 4.2 GB under --memory
// 64M), and each texture of one image decoded it again (200 of an 8192 x 8192 one: 20 GB).
TEST(GltfAttack, ImagesAreHeldToTheTextureBudgetAndDecodedOncePerImage) {
  const std::vector<uint8_t> grey(64 * 32 * 3, 128);
  const std::string png = pngOf(64, 32, grey.data());
  const uint64_t one = textureBytes(64, 32);
  // Three materials, each its own texture, of one image (two samplers alike) or of two images.
  auto model = [&](const std::string& images, const std::string& textures) {
    std::string materials, primitives;
    for (int i = 0; i < 3; ++i) {
      materials += std::string(i ? "," : "") +
                   R"({"pbrMetallicRoughness":{"baseColorTexture":{"index":)" + std::to_string(i) +
                   "}}}";
      primitives += std::string(i ? "," : "") +
                    R"({"attributes":{"POSITION":0,"TEXCOORD_0":1},"material":)" +
                    std::to_string(i) + "}";
    }
    return Gltf{.bytes = kTriangle + floats({0, 0, 1, 0, 0, 1}),
                .members = R"("materials":[)" + materials + R"(],"textures":[)" + textures +
                           R"(],"samplers":[{},{}],"images":[)" + images + "],",
                .meshes = R"({"primitives":[)" + primitives + "]}",
                .accessors = floatAccessor(0, "VEC3") + "," + floatAccessor(1, "VEC2"),
                .views = bufferView(0, 36) + "," + bufferView(36, 24)}
        .json();
  };
  const std::string image = R"({"uri":")" + dataUri(png) + R"("})";
  const std::string oneImage =
      writeFile("one-image.gltf", model(image, R"({"source":0},{"source":0,"sampler":0},)"
                                               R"({"source":0,"sampler":1})"));
  const std::string twoImages = writeFile(
      "two-images.gltf", model(image + "," + image, R"({"source":0},{"source":1},{"source":0})"));
  ReadOptions options = withColour();
  options.textureBudget = {one, ""};
  auto stream = openTriangleStream(oneImage, options);
  std::vector<Triangle> part;
  while (stream->next(part, 8) > 0) {
  }
  ASSERT_EQ(stream->textures().size(), 1u);  // one image, one wrap mode: one texture
  EXPECT_EQ(stream->textures()[0].width, 64);
  const std::string size = ": an image of 64 x 32 texels takes 0 MiB with its pyramid";
  options.textureBudget = {one - 1, "the share"};
  EXPECT_EQ(streamError(oneImage, options),
            oneImage + ": texture 0 (image 0)" + size + ", more than the share");
  options.textureBudget = {2 * one - 1, "the share"};
  EXPECT_EQ(streamError(twoImages, options), twoImages + ": texture 1 (image 1)" + size +
                                                 ", after 0 MiB of textures before it, more "
                                                 "than the share");
  options.textureBudget = {2 * one, "the share"};
  EXPECT_EQ(streamError(twoImages, options), "");
}

TEST(GltfAttack, ATextureTransformMovesTheTextureCoordinates) {
  // KHR_texture_transform (Khronos' TextureTransformTest, SheenCloth): ignored, every colour
  // would be wrong. Offset (0.5, 0), rotation pi/2, scale (2, 1), on TEXCOORD_1 by the extension.
  const uint8_t red[3] = {255, 0, 0};
  const std::string png = pngOf(1, 1, red);
  const std::string path = writeFile(
      "transform.gltf",
      Gltf{
          .bytes = kTriangle + floats({9, 9, 9, 9, 9, 9}) + floats({0, 0, 1, 0, 0, 1}),
          .members =
              R"("materials":[{"pbrMetallicRoughness":{"baseColorTexture":{"index":0,)"
              R"("extensions":{"KHR_texture_transform":{"offset":[0.5,0],"rotation":1.5707963267948966,"scale":[2,1],"texCoord":1}}}}}],)"
              R"("textures":[{"source":0}],"images":[{"uri":")" +
              dataUri(png) + R"("}],)",
          .meshes =
              R"({"primitives":[{"attributes":{"POSITION":0,"TEXCOORD_0":1,"TEXCOORD_1":2},"material":0}]})",
          .accessors = floatAccessor(0, "VEC3") + "," + floatAccessor(1, "VEC2") + "," +
                       floatAccessor(2, "VEC2"),
          .views = bufferView(0, 36) + "," + bufferView(36, 24) + "," + bufferView(60, 24)}
          .json());
  auto stream = openTriangleStream(path, withColour());
  std::vector<Triangle> part;
  ASSERT_EQ(stream->next(part, 8), 1u);
  const SurfaceColour& s = stream->colours()->at(0);
  // (u, v) -> (2u cos r + v sin r + 0.5, -2u sin r + v cos r), then v flipped: (0, 0) -> (0.5,
  // 1), (1, 0) -> (0.5, 3), (0, 1) -> (1.5, 1).
  const std::array<std::array<float, 2>, 3> expected = {{{0.5f, 1}, {0.5f, 3}, {1.5f, 1}}};
  for (int k = 0; k < 3; ++k)
    for (int a = 0; a < 2; ++a)
      EXPECT_NEAR(s.uv[size_t(k)][size_t(a)], expected[size_t(k)][size_t(a)], 1e-6)
          << "corner " << k << " axis " << a;
}

TEST(GltfAttack, AnImageThatIsMissingIsNamedWithItsCause) {
  // Lantern.gltf without its Lantern_baseColor.png: "could not be decoded" named no file.
  const std::string e = error("missing.gltf", texturedTriangle(R"({"uri":"gone.png"})", ""));
  EXPECT_EQ(e.rfind(tempPath("missing.gltf") +
                        ": texture 0 (image 0) gone.png: the image could not be read or decoded (",
                    0),
            0u)
      << e;
  EXPECT_NE(e.find("gone.png"), e.rfind("gone.png")) << e;  // tinygltf's words name it too
}

TEST(GltfAttack, ABufferOrImageThatIsAFifoIsRefusedNotWaitedFor) {
  const std::string fifo = tempPath("buffer.fifo");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const std::string e = error("fifo.gltf", Gltf{.buffers = bufferFile(36, "buffer.fifo")}.json());
  EXPECT_NE(e.find("not a regular file"), std::string::npos) << e;
  EXPECT_NE(e.find("buffer.fifo"), std::string::npos) << e;
}

TEST(ObjAttack, ATextureCoordinateBeyondFloatIsAnError) {
  const std::string obj =
      writeFile("far-vt.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 1e39\nf 1 2 3\n");
  EXPECT_EQ(streamError(obj, withColour()),
            obj + ":4: vt: texture coordinate is NaN or infinite as a float");
}

TEST(ObjAttack, VertexColoursThatAreNotReadAreSaidOnce) {
  // trimesh's nancolor.obj, MeshLab's exports: "v x y z r g b".
  const std::string obj =
      writeFile("vc.obj", "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nv 0 0 1 1\nf 1 2 3\n");
  auto stream = openTriangleStream(obj, withColour());
  std::vector<Triangle> part;
  while (stream->next(part, 64) > 0) {
  }
  EXPECT_EQ(
      stream->warnings(),
      std::vector<std::string>{
          obj + ":1: vertex colours (v x y z r g b) are not read; the vertices are uncoloured"});
  EXPECT_TRUE(streamWarnings(obj).empty());  // without colour, nothing to say
}

TEST(MtlAttack, AMapThatIsAFifoIsRefusedNotWaitedFor) {
  const std::string fifo = tempPath("map.fifo");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const std::string mtl = writeFile("fifo.mtl", "newmtl m\nmap_Kd " + tempPrefix() + "map.fifo\n");
  const std::string obj = writeFile("fifo.obj", "mtllib " + tempPrefix() +
                                                    "fifo.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 "
                                                    "0\nusemtl m\nf 1/1 2/1 3/1\n");
  EXPECT_EQ(streamError(obj, withColour()),
            mtl + ":2: texture " + fifo + ": not a regular file (a FIFO)");
}

TEST(MtlAttack, AMapRangeOtherThanTheIdentityIsRefusedNotIgnored) {
  // -mm base gain maps each texel t to base + gain * t: ignored, every colour was wrong.
  writeFile("mm.png", "not read by this test");
  const auto objWith = [&](const std::string& name, const std::string& option) {
    writeFile(name + ".mtl", "newmtl m\nmap_Kd " + option + " " + tempPrefix() + "mm.png\n");
    return writeFile(name + ".obj", "mtllib " + tempPrefix() + name +
                                        ".mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nusemtl "
                                        "m\nf 1/1 2/1 3/1\n");
  };
  for (const std::string option : {"-mm 0.2 1", "-mm 0 0.5", "-mm -0.1 1"})
    EXPECT_EQ(streamError(objWith("mm", option), withColour()),
              tempPath("mm.mtl") + ":2: map_Kd option " + option +
                  " (a range other than 0 1 changes the colours) is not supported");
  EXPECT_EQ(streamError(objWith("mmx", "-mm 0 x"), withColour()),
            tempPath("mmx.mtl") + ":2: map_Kd option -mm: 'x' is not a number");
  auto stream = openTriangleStream(objWith("identity", "-mm 0 1.0"), withColour());
  std::vector<Triangle> part;
  EXPECT_EQ(stream->next(part, 4), 1u);
  ASSERT_EQ(stream->textures().size(), 1u);
}

TEST(MtlAttack, AnUnusedMaterialsTextureIsNeitherCheckedNorListed) {
  // Every map_Kd was checked and listed (so decoded): an unused material's missing texture
  // failed the build, its huge one cost its decoding.
  writeFile("used.png", "not read by this test");
  writeFile("huge.png", "not read by this test either");
  std::filesystem::remove(tempPath("gone.png"));
  const std::string mtl =
      writeFile("unused.mtl", "newmtl gone\nmap_Kd " + tempPrefix() + "gone.png\nnewmtl huge\n" +
                                  "map_Kd " + tempPrefix() + "huge.png\nnewmtl used\nKd 1 0 0\n" +
                                  "map_Kd " + tempPrefix() + "used.png\n");
  const auto objUsing = [&](const std::string& name, const std::string& material) {
    return writeFile(name, "mtllib " + tempPrefix() +
                               "unused.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nusemtl " + material +
                               "\nf 1/1 2/1 3/1\n");
  };
  auto stream = openTriangleStream(objUsing("uses-one.obj", "used"), withColour());
  std::vector<Triangle> part;
  ASSERT_EQ(stream->next(part, 4), 1u);
  EXPECT_EQ(stream->colours()->at(0).texture, 0);
  EXPECT_EQ(stream->next(part, 4), 0u);
  ASSERT_EQ(stream->textures().size(), 1u);
  EXPECT_EQ(stream->textures()[0].path, tempPath("used.png"));
  EXPECT_EQ(meshSideFiles(*stream), (std::vector<std::string>{mtl, tempPath("used.png")}));
  // A face of the material whose texture is missing: the .mtl line's error, as before.
  EXPECT_EQ(streamError(objUsing("uses-gone.obj", "gone"), withColour()),
            mtl + ":2: texture " + tempPath("gone.png") + ": No such file or directory");
}

TEST(MtlAttack, AKdOutsideZeroToOneIsAnErrorForTheFacesThatUseIt) {
  // 0..255 written as floats, a negative: they were clamped (white, black) without a word.
  writeFile("kd.mtl",
            "newmtl wide\nKd 1 255 0\nnewmtl negative\nKd -0.5 0 0\n"
            "newmtl round\nKd 1.0000005 0.5 0\nnewmtl unused\nKd 9 9 9\n");
  const auto objUsing = [&](const std::string& name, const std::string& material) {
    return writeFile(name, "mtllib " + tempPrefix() + "kd.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl " +
                               material + "\nf 1 2 3\n");
  };
  EXPECT_EQ(streamError(objUsing("kd-wide.obj", "wide"), withColour()),
            tempPath("kd.mtl") + ":2: Kd is 255, outside [0, 1]");
  EXPECT_EQ(streamError(objUsing("kd-negative.obj", "negative"), withColour()),
            tempPath("kd.mtl") + ":4: Kd is -0.5, outside [0, 1]");
  // Within the slack of an exporter's rounding: read, as 1; the unused material's Kd is no fault.
  auto stream = openTriangleStream(objUsing("kd-round.obj", "round"), withColour());
  std::vector<Triangle> part;
  ASSERT_EQ(stream->next(part, 4), 1u);
  EXPECT_EQ(stream->colours()->at(0).corner[0], (LinearRgb{1, 0.5f, 0}));
}

TEST(MtlAttack, AnImageNamedByManyMapsIsOneTexture) {
  // A million map_Kd lines of one image must not read it a million times.
  const std::string image = writeFile("one.png", "not read by this test");
  std::string mtl;
  for (int m = 0; m < 1000; ++m)
    mtl += "newmtl m" + std::to_string(m) + "\nmap_Kd " + tempPrefix() + "one.png\n";
  mtl += "newmtl clamped\nmap_Kd -clamp on " + tempPrefix() + "one.png\n";
  writeFile("many.mtl", mtl);
  const std::string obj = writeFile(
      "many.obj", "mtllib " + tempPrefix() +
                      "many.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nusemtl m7\nf 1/1 2/1 3/1\n"
                      "usemtl clamped\nf 1/1 2/1 3/1\n");
  auto stream = openTriangleStream(obj, withColour());
  std::vector<Triangle> part;
  std::vector<SurfaceColour> colours;
  while (stream->next(part, 64) > 0)
    colours.insert(colours.end(), stream->colours()->begin(), stream->colours()->end());
  const std::vector<TextureRef> textures = stream->textures();
  ASSERT_EQ(textures.size(), 2u);  // the image under Repeat, and under Clamp
  EXPECT_EQ(textures[0].path, image);
  EXPECT_EQ(textures[1].wrapU, WrapMode::Clamp);
  ASSERT_EQ(colours.size(), 2u);
  EXPECT_EQ(colours[0].texture, 0);
  EXPECT_EQ(colours[1].texture, 1);
}

TEST(MtlAttack, ALibraryOrImageSpelledManyWaysIsReadOnce) {
  // ./a.mtl, .//a.mtl, a symlink: one file, read once; each spelling read
  // whole would make an OBJ of N names cost N times the library (and N textures).
  const std::string folder = tempPath("spellings");
  std::filesystem::remove_all(folder);
  std::filesystem::create_directories(folder);
  writeFile("spellings/one.png", "not read by this test");
  std::filesystem::create_symlink("one.png", folder + "/link.png");
  writeFile("spellings/a.mtl",
            "newmtl m\nmap_Kd one.png\nnewmtl n\nmap_Kd ./one.png\nnewmtl o\nmap_Kd link.png\n");
  std::filesystem::create_symlink("a.mtl", folder + "/b.mtl");
  std::string obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n";
  std::string spelling = "a.mtl";
  for (int k = 0; k < 200; ++k, spelling = "./" + spelling) obj += "mtllib " + spelling + "\n";
  obj += "mtllib .//a.mtl b.mtl\nusemtl m\nf 1/1 2/1 3/1\nusemtl o\nf 1/1 2/1 3/1\n";
  const std::string path = writeFile("spellings/m.obj", obj);
  auto stream = openTriangleStream(path, withColour());
  std::vector<Triangle> part;
  std::vector<SurfaceColour> colours;
  while (stream->next(part, 64) > 0)
    colours.insert(colours.end(), stream->colours()->begin(), stream->colours()->end());
  EXPECT_EQ(stream->filesRead(), std::vector<std::string>{folder + "/a.mtl"});
  ASSERT_EQ(stream->textures().size(), 1u);
  EXPECT_EQ(stream->textures()[0].path, folder + "/one.png");
  ASSERT_EQ(colours.size(), 2u);
  EXPECT_EQ(colours[0].texture, 0);
  EXPECT_EQ(colours[1].texture, 0);
  std::filesystem::remove_all(folder);
}

}  // namespace svodag

namespace svodag {

using namespace test;

namespace {

// A .glb of `json` (padded, unless `pad` is false) and, unless `bin` is empty, a BIN chunk of
// `bin`.
std::string glbOf(std::string json, const std::string& bin, bool pad = true) {
  if (pad) json.resize((json.size() + 3) / 4 * 4, ' ');
  std::string chunks;
  auto word = [&](uint32_t w) { chunks.append(reinterpret_cast<const char*>(&w), 4); };
  word(uint32_t(json.size())), word(0x4E4F534Au), chunks += json;
  if (!bin.empty()) word(uint32_t(bin.size())), word(0x004E4942u), chunks += bin;
  std::string glb = "glTF";
  for (uint32_t w : {2u, uint32_t(12 + chunks.size())})
    glb.append(reinterpret_cast<const char*>(&w), 4);
  return glb + chunks;
}

// The default Gltf's JSON with its buffer in a GLB's BIN chunk.
std::string oneMeshGlbJson(size_t byteLength) {
  return Gltf{.buffers = R"({"byteLength":)" + std::to_string(byteLength) + "}"}.json();
}

// Bytes now resident in this process (/proc/self/statm), not its peak.
uint64_t residentBytes() {
  std::ifstream statm("/proc/self/statm");
  uint64_t size = 0, resident = 0;
  statm >> size >> resident;
  return resident * uint64_t(::sysconf(_SC_PAGESIZE));
}

}  // namespace

TEST(GltfAttack, AGlbWhoseLengthsLieIsRefusedByName) {
  const std::string good = glbOf(oneMeshGlbJson(36), kTriangle);
  EXPECT_EQ(streamAll(writeFile("good.glb", good)).size(), 1u);
  std::string longer = good;  // the header's length past the file
  const uint32_t huge = 1u << 30;
  std::memcpy(longer.data() + 8, &huge, 4);
  std::string path = writeFile("length.glb", longer);
  EXPECT_EQ(streamError(path), path +
                                   ": the GLB header's length 1073741824 is not that of the "
                                   "file (" +
                                   std::to_string(good.size()) + " bytes)");
  std::string json = good;  // the JSON chunk past the GLB
  std::memcpy(json.data() + 12, &huge, 4);
  path = writeFile("json.glb", json);
  EXPECT_EQ(streamError(path), path + ": the GLB's first chunk is no JSON chunk within its " +
                                   std::to_string(good.size()) + " bytes");
  std::string bin = good;  // the BIN chunk past the GLB
  const size_t binAt = good.size() - 36 - 8;
  std::memcpy(bin.data() + binAt, &huge, 4);
  path = writeFile("bin.glb", bin);
  EXPECT_EQ(streamError(path), path + ": the GLB's BIN chunk of 1073741824 bytes runs past its " +
                                   std::to_string(good.size()) + " bytes");
  // A buffer longer than the BIN chunk, and one with no BIN chunk at all.
  path = writeFile("buffer.glb", glbOf(oneMeshGlbJson(40), kTriangle));
  EXPECT_EQ(streamError(path), path +
                                   ": buffer 0: its byteLength 40 is more than the GLB's BIN "
                                   "chunk of 36 bytes");
  path = writeFile("nobin.glb", glbOf(oneMeshGlbJson(36), ""));
  EXPECT_EQ(streamError(path), path + ": buffer 0: no uri, and the GLB has no BIN chunk");
}

TEST(GltfAttack, AGlbWhoseJsonChunkIsNotPaddedReadsTheBinChunkAfterIt) {
  // trimesh's cube.glb and pins.glb: a JSON chunk of 962 bytes, the BIN chunk at byte 982. It
  // was "no uri, and the GLB has no BIN chunk".
  std::string json = oneMeshGlbJson(36);
  json.resize((json.size() + 3) / 4 * 4 + 1, ' ');  // one byte past a boundary
  const std::string path = writeFile("unpadded.glb", glbOf(json, kTriangle, false));
  const std::vector<Triangle> read = streamAll(path);
  const std::vector<Triangle> padded = streamAll(writeFile("padded.glb", glbOf(json, kTriangle)));
  ASSERT_EQ(read.size(), 1u);
  ASSERT_EQ(padded.size(), 1u);
  for (int c = 0; c < 3; ++c) EXPECT_EQ(read[0].v[c], padded[0].v[c]);
  EXPECT_EQ(streamWarnings(path),
            std::vector<std::string>{path + ": the GLB's BIN chunk starts at byte " +
                                     std::to_string(20 + json.size()) +
                                     ", not on a 4-byte boundary (its JSON chunk is not padded); "
                                     "read there"});
}

TEST(GltfAttack, AnImageBufferViewOutsideItsBufferIsRefused) {
  // tinygltf decoded an image's buffer view without checking it against its buffer: a read of
  // whatever lay past the buffer's end.
  const std::string e = error(
      "image-view.gltf", texturedTriangle(R"({"bufferView":2,"mimeType":"image/png"})",
                                          R"(,{"buffer":0,"byteOffset":40,"byteLength":100000})"));
  EXPECT_EQ(e, tempPath("image-view.gltf") +
                   ": texture 0 (image 0): buffer view 2 lies outside its buffer");
}

TEST(GltfAttack, AJsonLargerThanTheMemoryBudgetIsRefusedBeforeItIsParsed) {
  ReadOptions small;
  small.vertexMemoryBudget = 1;  // the floor: 1 MiB of JSON
  const std::string big =
      Gltf{.members = R"("extras":")" + std::string(1 << 20, 'x') + R"(",)"}.json();
  const std::string path = writeFile("big.gltf", big);
  EXPECT_EQ(streamError(path, small),
            path + ": its JSON is " + std::to_string(big.size()) +
                " bytes, more than the 1048576 a glTF's JSON may have under this memory budget (a "
                "quarter of --memory; buffers belong in .bin files or the GLB's BIN chunk, which "
                "are mapped)");
  EXPECT_EQ(streamError(path), "");  // under the default budget it reads
}

TEST(GltfAttack, AJsonOfManySmallValuesIsBoundedByWhatTheyTakeInMemory) {
  // Text under the limit that takes 50 to 700 times its size once parsed: 10 000 numbers in
  // extras (16 bytes and more each), 1 000 materials "{}" (tinygltf's Material: 2 KB).
  ReadOptions small = withColour();
  small.vertexMemoryBudget = 1;  // the floor: 1 MiB
  std::string numbers = "0";
  for (int i = 1; i < 10000; ++i) numbers += ",0";
  std::string path =
      writeFile("numbers.gltf", Gltf{.members = R"("extras":[)" + numbers + "],"}.json());
  EXPECT_EQ(streamError(path, small),
            path +
                ": its JSON holds more than 8192 values, which in memory (about 128 bytes "
                "each) would be more than the 1048576 bytes of this memory budget (a quarter "
                "of --memory)");
  std::string materials = "{}";
  for (int i = 1; i < 1000; ++i) materials += ",{}";
  path = writeFile("materials.gltf", Gltf{.members = R"("materials":[)" + materials + "],"}.json());
  const std::string e = streamError(path, small);
  EXPECT_EQ(e.rfind(path + ": its 1000 materials take ", 0), 0u) << e;
  EXPECT_NE(e.find(" bytes in memory, which with the rest of the model is more than the 1048576 "
                   "bytes of this memory budget"),
            std::string::npos)
      << e;
  EXPECT_EQ(streamError(path, withColour()), "");  // under the default budget they read
}

TEST(GltfAttack, ANodeSharedByEveryLevelCostsNoMemoryPerInstance) {
  // 19 levels, each node both children of the one above: 2^19 - 1 paths, each drawing the mesh.
  std::string nodes;
  for (int level = 0; level < 19; ++level)
    nodes += std::string(level ? "," : "") + R"({"mesh":0)" +
             (level < 18 ? R"(,"children":[)" + std::to_string(level + 1) + "," +
                               std::to_string(level + 1) + "]"
                         : "") +
             "}";
  const std::string path = writeFile("shared-levels.gltf", Gltf{.nodes = nodes}.json());
  const uint64_t before = residentBytes();
  auto stream = openTriangleStream(path);
  // Listed, the 524 287 instances held about 240 MB.
  EXPECT_LT(residentBytes() - std::min(before, residentBytes()), uint64_t{32} << 20);
  std::vector<Triangle> part;
  uint64_t triangles = 0;
  while (stream->next(part, 4096) > 0) triangles += part.size();
  EXPECT_EQ(triangles, (uint64_t{1} << 19) - 1);
}

namespace {

// Reading `stream` to its end fails as `changed` changed under it.
void expectChangedWhileRead(TriangleStream& stream, const std::string& changed) {
  std::vector<Triangle> part;
  try {
    while (stream.next(part, 4) > 0) {
    }
    ADD_FAILURE() << "read a file that shrank";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Io);
    EXPECT_EQ(std::string(e.what()), fileChangedMessage(changed));
  }
}

}  // namespace

TEST(GltfAttack, AGlbTruncatedWhileItIsReadIsAnIoError) {
  const std::string path = writeFile("shrinks.glb", glbOf(oneMeshGlbJson(36), kTriangle));
  auto stream = openTriangleStream(path);
  ASSERT_EQ(::truncate(path.c_str(), 20), 0);  // the BIN chunk gone
  expectChangedWhileRead(*stream, path);
}

TEST(GltfAttack, ABinTruncatedWhileItIsReadIsAnIoError) {
  const std::string bin = writeFile("shrinks.bin", kTriangle);
  const std::string path =
      writeFile("shrinks-bin.gltf", Gltf{.buffers = bufferFile(36, "shrinks.bin")}.json());
  auto stream = openTriangleStream(path);
  ASSERT_EQ(::truncate(bin.c_str(), 0), 0);
  expectChangedWhileRead(*stream, bin);
}

TEST(GltfAttack, BuffersOfOneFileMapItOnce) {
  // 17 000 buffers of one .bin: mapped each, they used up the 16 384 mappings a process may
  // hold (and a descriptor each).
  writeFile("one.bin", kTriangle);
  std::string buffers;
  for (int i = 0; i < 17000; ++i) buffers += std::string(i ? "," : "") + bufferFile(36, "one.bin");
  const std::string path = writeFile(
      "many-buffers.gltf", Gltf{.views = bufferView(0, 36, 16999), .buffers = buffers}.json());
  auto stream = openTriangleStream(path);
  std::vector<Triangle> part;
  ASSERT_EQ(stream->next(part, 4), 1u);
  EXPECT_EQ(part[0].v[1], (Point3{1, 0, 0}));
  EXPECT_EQ(stream->filesRead(), std::vector<std::string>{tempPath("one.bin")});
}

TEST(GltfAttack, ThousandsOfDistinctBufferFilesAreBoundedByName) {
  // 513 .bin files, one buffer each: each stays mapped with a descriptor while the glTF is
  // read, and a thousand ran out of descriptors (an I/O error under `ulimit -n 1024`). 512 are
  // read.
  const auto gltfOfFiles = [&](const std::string& name, int files) {
    std::string buffers;
    for (int i = 0; i < files; ++i) {
      const std::string bin = "b" + std::to_string(i) + ".bin";
      writeFile(bin, kTriangle);
      buffers += std::string(i ? "," : "") + bufferFile(36, bin);
    }
    return writeFile(name, Gltf{.views = bufferView(0, 36, files - 1), .buffers = buffers}.json());
  };
  const std::string most = gltfOfFiles("most-files.gltf", 512);
  auto stream = openTriangleStream(most);
  std::vector<Triangle> part;
  ASSERT_EQ(stream->next(part, 4), 1u);
  EXPECT_EQ(stream->filesRead().size(), 512u);
  const std::string path = gltfOfFiles("too-many-files.gltf", 513);
  EXPECT_EQ(streamError(path), path + ": buffer 512: side file " + tempPath("b512.bin") +
                                   ": more than 512 distinct buffer files (each is a mapping "
                                   "and a descriptor held while the glTF is read)");
}

TEST(GltfAttack, SparseIndicesThatDoNotIncreaseAreRefused) {
  // Two sparse elements, both index 1: the spec has them strictly increasing.
  const std::string bytes =
      kTriangle + std::string("\1\0\0\0\1\0\0\0", 8) + floats({0, 0, 7, 0, 0, 8});
  const std::string path = writeFile(
      "sparse-repeat.gltf",
      Gltf{.bytes = bytes,
           .accessors = R"({"bufferView":0,"componentType":5126,"count":3,"type":"VEC3",)"
                        R"("sparse":{"count":2,"indices":{"bufferView":1,"componentType":5125},)"
                        R"("values":{"bufferView":2}}})",
           .views = bufferView(0, 36) + "," + bufferView(36, 8) + "," + bufferView(44, 24)}
          .json());
  EXPECT_EQ(streamError(path), path +
                                   ": mesh 0 primitive 0 POSITION: accessor 0: sparse index 1 is "
                                   "1, not above the one before it");
}

// Scope: what a user's glTF may hold beyond triangles.

TEST(GltfScope, MorphTargetsApplyTheirWeights) {
  // One target moving every vertex by (0, 0, 1); the mesh's default weight 0.5, or the node's.
  const std::string bytes = kTriangle + floats({0, 0, 1, 0, 0, 1, 0, 0, 1});
  auto morphed = [&](const std::string& name, const std::string& node, const std::string& mesh) {
    return writeFile(name,
                     Gltf{.bytes = bytes,
                          .nodes = R"({"mesh":0)" + node + "}",
                          .meshes = R"({"primitives":[{"attributes":{"POSITION":0},)"
                                    R"("targets":[{"POSITION":1}]}])" +
                                    mesh + "}",
                          .accessors = floatAccessor(0, "VEC3") + "," + floatAccessor(1, "VEC3"),
                          .views = bufferView(0, 36) + "," + bufferView(36, 36)}
                         .json());
  };
  std::vector<Triangle> t = streamAll(morphed("morph.gltf", "", R"(,"weights":[0.5])"));
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].v[1], (Point3{1, 0, 0.5}));
  t = streamAll(morphed("morph-node.gltf", R"(,"weights":[2])", R"(,"weights":[0.5])"));
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].v[2], (Point3{0, 1, 2}));
  t = streamAll(morphed("morph-none.gltf", "", ""));  // no weights: all zero
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].v[2], (Point3{0, 1, 0}));
  const std::string path = morphed("morph-count.gltf", "", R"(,"weights":[0.5,1])");
  EXPECT_EQ(streamError(path), path + ": mesh 0 primitive 0: 2 morph weights for 1 morph targets");
}

TEST(GltfScope, ASkinnedMeshIsDrawnInItsBindPose) {
  // The skinned mesh node's own translation is ignored (the spec's node rules); its joint
  // moves nothing.
  const std::string path =
      writeFile("skinned.gltf", Gltf{.members = R"("skins":[{"joints":[1]}],)",
                                     .scenes = R"({"nodes":[0,1]})",
                                     .nodes = R"({"mesh":0,"skin":0,"translation":[5,0,0]},)"
                                              R"({"translation":[0,3,0]})"}
                                    .json());
  const std::vector<Triangle> t = streamAll(path);
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].v[1], (Point3{1, 0, 0}));
  const std::string noSkin =
      writeFile("no-skin.gltf", Gltf{.nodes = R"({"mesh":0,"skin":3})"}.json());
  EXPECT_EQ(streamError(noSkin), noSkin + ": node 0: no skin 3");
}

TEST(GltfScope, CamerasAndLightsAreIgnored) {
  const std::string path = writeFile(
      "lit.gltf",
      Gltf{
          .members =
              R"("extensionsUsed":["KHR_lights_punctual"],"extensionsRequired":["KHR_lights_punctual"],)"
              R"("extensions":{"KHR_lights_punctual":{"lights":[{"type":"point"}]}},)"
              R"("cameras":[{"type":"perspective","perspective":{"yfov":1,"znear":0.1}}],)",
          .scenes = R"({"nodes":[0,1]})",
          .nodes = R"({"mesh":0,"camera":0},{"extensions":{"KHR_lights_punctual":{"light":0}}})"}
          .json());
  const std::vector<Triangle> t = streamAll(path, withColour());
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].v[1], (Point3{1, 0, 0}));
}

TEST(MtlAttack, AFaultyLineOfAnUnusedMaterialIsNoFault) {
  // A map_Kd option not supported, a Kd that is no colour: they failed the mesh from the
  // MTL's read, where the unused material's missing texture did not.
  writeFile("lines.png", "not read by this test");
  const std::string mtl = writeFile(
      "lines.mtl", "newmtl used\nKd 0.25 0.5 1\nnewmtl scaled\nmap_Kd -s 2 2 2 " + tempPrefix() +
                       "lines.png\nnewmtl unknown\nmap_Kd -x 1 " + tempPrefix() +
                       "lines.png\nnewmtl spectral\nKd spectral x.rfl 1.0\nnewmtl two\nKd 1 0\n"
                       "newmtl nameless\nmap_Kd -clamp on\n");
  const auto objUsing = [&](const std::string& material) {
    return writeFile("lines-" + material + ".obj",
                     "mtllib " + tempPrefix() +
                         "lines.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nusemtl " + material +
                         "\nf 1/1 2/1 3/1\n");
  };
  auto stream = openTriangleStream(objUsing("used"), withColour());
  std::vector<Triangle> part;
  ASSERT_EQ(stream->next(part, 4), 1u);
  EXPECT_EQ(stream->colours()->at(0).corner[0], (LinearRgb{0.25f, 0.5f, 1}));
  EXPECT_TRUE(stream->textures().empty());
  // A face of each: its line's error, as before.
  EXPECT_EQ(streamError(objUsing("scaled"), withColour()),
            mtl + ":4: map_Kd option -s (a texture offset or scale) is not supported");
  EXPECT_EQ(streamError(objUsing("unknown"), withColour()),
            mtl + ":6: map_Kd option -x is not known");
  EXPECT_EQ(streamError(objUsing("spectral"), withColour()),
            mtl + ":8: Kd needs 1 or 3 finite numbers");
  EXPECT_EQ(streamError(objUsing("two"), withColour()),
            mtl + ":10: Kd needs 1 or 3 finite numbers");
  EXPECT_EQ(streamError(objUsing("nameless"), withColour()),
            mtl + ":12: map_Kd without a file name");
}

TEST(MtlAttack, AKdOfOneNumberIsThatGrey) {
  // The MTL spec: "Kd r g b ... if only r is specified, g and b are assumed equal to r" (it
  // was refused, "Kd needs 3 finite numbers").
  writeFile("grey.mtl", "newmtl grey\nKd 0.5\nnewmtl noted\nKd 0.25 # a comment\n");
  for (const auto& [material, value] :
       std::vector<std::pair<std::string, float>>{{"grey", 0.5f}, {"noted", 0.25f}}) {
    auto stream = openTriangleStream(
        writeFile("grey.obj", "mtllib " + tempPrefix() +
                                  "grey.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl " + material +
                                  "\nf 1 2 3\n"),
        withColour());
    std::vector<Triangle> part;
    ASSERT_EQ(stream->next(part, 4), 1u);
    EXPECT_EQ(stream->colours()->at(0).corner[0], (LinearRgb{value, value, value})) << material;
  }
}

TEST(MtlAttack, AFaceDroppedUnderSkipBadDoesNotUseItsMaterial) {
  // --skip-bad drops a face of a NaN vertex or of two corners: its material's missing
  // texture or bad Kd failed the build, and its texture was listed (so decoded), though no
  // triangle used it.
  writeFile("dropped.png", "not read by this test");
  std::filesystem::remove(tempPath("dropped-gone.png"));
  writeFile("dropped.mtl", "newmtl ok\nKd 0.25 0.5 1\nnewmtl gone\nmap_Kd " + tempPrefix() +
                               "dropped-gone.png\nnewmtl wide\nKd 255 0 0\nnewmtl listed\n"
                               "map_Kd " +
                               tempPrefix() + "dropped.png\n");
  const std::string obj = writeFile(
      "dropped.obj", "mtllib " + tempPrefix() +
                         "dropped.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv nan 0 0\nvt 0 0\n"
                         "usemtl ok\nf 1 2 3\nusemtl gone\nf 1/1 2/1 4/1\nusemtl wide\nf 1 2\n"
                         "usemtl listed\nf 1/1 4/1 2/1\n");
  ReadOptions skip = withColour();
  skip.skipBad = true;
  auto stream = openTriangleStream(obj, skip);
  std::vector<Triangle> part;
  ASSERT_EQ(stream->next(part, 8), 1u);
  EXPECT_EQ(stream->colours()->at(0).corner[0], (LinearRgb{0.25f, 0.5f, 1}));
  EXPECT_EQ(stream->next(part, 8), 0u);
  EXPECT_EQ(stream->skippedTriangles(), 3u);
  EXPECT_TRUE(stream->textures().empty());
  EXPECT_EQ(meshSideFiles(*stream), std::vector<std::string>{tempPath("dropped.mtl")});
}

TEST(ObjAttack, AUsemtlBeforeItsLibraryColoursItsFacesWithoutAWarning) {
  // The faces after the mtllib take the material (it was so), but the usemtl was warned
  // "its faces are uncoloured"; a material no library has is warned at its first face.
  writeFile("late.mtl", "newmtl a\nKd 0.25 0.5 1\n");
  const std::string late =
      writeFile("late.obj", "usemtl a\nmtllib " + tempPrefix() +
                                "late.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nusemtl nowhere\n"
                                "f 1 2 3\n");
  auto stream = openTriangleStream(late, withColour());
  std::vector<Triangle> part;
  ASSERT_EQ(stream->next(part, 8), 2u);
  EXPECT_EQ(stream->colours()->at(0).corner[0], (LinearRgb{0.25f, 0.5f, 1}));
  EXPECT_FALSE(stream->colours()->at(1).coloured);
  EXPECT_EQ(
      stream->warnings(),
      std::vector<std::string>{late + ":8: usemtl 'nowhere': no such material in the libraries "
                                      "read before this face; its faces are uncoloured (the first "
                                      "such face)"});
}

}  // namespace svodag
