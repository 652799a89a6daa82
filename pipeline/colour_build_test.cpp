// Colour through the tiled build (docs/colour.md): each level's colour file
// equals octreeColours of the whole mesh in memory, split into levels in
// Morton order, byte for byte, for every tiling, thread count, --memory
// and triangle order; --no-colour builds the bytes of a build without it.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <random>

#include "core/error.h"
#include "core/octree_index.h"
#include "core/reduce.h"
#include "core/svo.h"
#include "formats/mesh/triangle_stream.h"
#include "pipeline/build.h"
#include "pipeline/cell_colours.h"
#include "pipeline/octree_colours.h"
#include "pipeline/texture.h"
#include "pipeline/voxelize.h"
#include "pipeline/workdir.h"
#include "tests/support/image_files.h"
#include "tests/support/scratch_dir.h"

namespace svodag {

namespace {

namespace fs = std::filesystem;
using Levels = std::vector<std::vector<uint8_t>>;

const std::string kData = std::string(SVODAG_SOURCE_DIR) + "/data/colour/lee-perry-smith/";

std::vector<uint8_t> bytesOf(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

void writeBytes(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

// The pre-order colours of octreeColours, each appended to its level: the
// pre-order walk meets each level's nodes in Morton order.
void splitByLevel(const DagView& dag, int level, uint64_t ref, const std::vector<Srgb8>& pre,
                  uint64_t& node, Levels& out) {
  auto put = [&](int l) {
    const Srgb8& c = pre.at(node++);
    out[size_t(l)].insert(out[size_t(l)].end(), c.begin(), c.end());
  };
  put(level);
  if (level == dag.levelCount() - 1) {
    const uint64_t mask = dag.leaves[ref];
    for (int octant = 0; octant < 8; ++octant) {
      const uint64_t byte = mask >> (8 * octant) & 0xff;
      if (!byte) continue;
      put(level + 1);
      for (int v = std::popcount(byte); v > 0; --v) put(level + 2);
    }
    return;
  }
  const auto words = dag.interior[size_t(level)];
  const int children = std::popcount(childMaskOf(words[ref]));
  for (int c = 0; c < children; ++c)
    splitByLevel(dag, level + 1, words[ref + 1 + size_t(c)], pre, node, out);
}

// The whole mesh voxelized and coloured in memory, as the build grids it.
Levels inCoreLevels(const std::vector<std::string>& meshes, int depth) {
  ReadOptions read;
  read.colour = true;
  std::vector<Triangle> triangles, batch;
  std::vector<SurfaceColour> colours;
  std::vector<TextureRef> refs;
  for (const std::string& mesh : meshes) {
    auto stream = openTriangleStream(mesh, read);
    const int32_t base = int32_t(refs.size());
    while (stream->next(batch, 4096) > 0) {
      triangles.insert(triangles.end(), batch.begin(), batch.end());
      for (size_t i = 0; i < batch.size(); ++i) {
        SurfaceColour c = stream->colours() ? (*stream->colours())[i] : SurfaceColour{};
        if (c.texture >= 0) c.texture += base;
        colours.push_back(c);
      }
    }
    for (const TextureRef& r : stream->textures()) refs.push_back(r);
  }
  const std::vector<Texture> textures = readTextures(refs, SVODAG_TEXTURE_READER);
  Bounds bounds{triangles[0].v[0], triangles[0].v[0]};
  for (const Triangle& t : triangles)
    for (const Point3& v : t.v)
      for (int a = 0; a < 3; ++a)
        bounds.min[a] = std::min(bounds.min[a], v[a]),
        bounds.max[a] = std::max(bounds.max[a], v[a]);
  Voxelizer voxelizer(fitGrid(bounds, depth, meshes[0]), depth, VoxelMode::Conservative);
  voxelizer.enableColour(textures);
  voxelizer.add(triangles, colours);
  const VoxelSet voxels = voxelizer.finish();
  const VoxelLinearColours voxelColours = voxelColoursOf(voxels, voxelizer.takeColourSums());
  const Dag dag = reduceToDag(buildSvo(voxels));
  const OctreeNodeCounts counts = countOctreeNodes(dag.view());
  const std::vector<Srgb8> pre = octreeColours(dag.view(), counts, voxelColours);
  Levels levels(size_t(depth) + 1);
  uint64_t node = 0;
  splitByLevel(dag.view(), 0, 0, pre, node, levels);
  EXPECT_EQ(node, pre.size());
  return levels;
}

Levels inCoreLevels(const std::string& mesh, int depth) {
  return inCoreLevels(std::vector<std::string>{mesh}, depth);
}

// A tiled build that keeps its work directory; its colour level files.
// Until the writer writes colour it refuses them, after the merge.
Levels tiledLevels(BuildOptions o) {
  o.keepWork = true;
  o.textureReader = SVODAG_TEXTURE_READER;
  try {
    build(o);
  } catch (const Error& e) {
    if (std::string(e.what()).find("colour attributes are not written yet") == std::string::npos)
      throw;
  }
  const WorkLayout work(o.workDir);
  Levels levels;
  for (int g = 0; g <= o.depth; ++g) levels.push_back(bytesOf(work.colourLevel(g)));
  return levels;
}

BuildOptions optionsFor(const std::string& input, const testing::ScratchDir& dir,
                        const std::string& name, int depth) {
  BuildOptions o;
  o.inputs = {input};
  o.output = dir.file(name + ".svdag");
  o.workDir = dir.file(name + ".work");
  o.depth = depth;
  o.threads = 2;
  o.force = true;
  return o;
}

// The PLY with its faces in another order (binary: 13 bytes a triangle).
std::string shuffledPly(const testing::ScratchDir& dir) {
  const std::vector<uint8_t> bytes = bytesOf(kData + "LeePerrySmith.ply");
  const std::string text(bytes.begin(), bytes.end());
  const size_t body = text.find("end_header\n") + 11;
  const size_t faces = 17684, vertices = 9279, faceBytes = 13;
  const size_t faceStart = body + vertices * 15;
  EXPECT_EQ(faceStart + faces * faceBytes, text.size());
  std::vector<std::string> records;
  for (size_t f = 0; f < faces; ++f) records.push_back(text.substr(faceStart + f * faceBytes, 13));
  std::shuffle(records.begin(), records.end(), std::mt19937(19));
  std::string out = text.substr(0, faceStart);
  for (const std::string& r : records) out += r;
  const std::string path = dir.file("shuffled.ply");
  writeBytes(path, out);
  return path;
}

// The OBJ with its faces in another order, beside its MTL and texture.
std::string shuffledObj(const testing::ScratchDir& dir) {
  std::ifstream in(kData + "LeePerrySmith.obj");
  std::string head, line;
  std::vector<std::string> faces;
  while (std::getline(in, line))
    (line.rfind("f ", 0) == 0 ? faces.push_back(line + "\n") : void(head += line + "\n"));
  std::shuffle(faces.begin(), faces.end(), std::mt19937(19));
  for (const std::string& f : faces) head += f;
  writeBytes(dir.file("shuffled.obj"), head);
  fs::copy_file(kData + "LeePerrySmith.mtl", dir.file("LeePerrySmith.mtl"));
  fs::copy_file(kData + "Map-COL.jpg", dir.file("Map-COL.jpg"));
  return dir.file("shuffled.obj");
}

// The message of the error `run` throws (of kind `kind`); "no error" when none.
template <class Run>
std::string errorOf(Run run, ErrorKind kind) {
  try {
    run();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), kind) << e.what();
    return e.what();
  }
  return "no error";
}

void expectLevels(const Levels& want, const Levels& got, const std::string& what) {
  ASSERT_EQ(want.size(), got.size()) << what;
  for (size_t g = 0; g < want.size(); ++g) {
    ASSERT_EQ(want[g].size(), got[g].size()) << what << ": level " << g;
    EXPECT_TRUE(want[g] == got[g]) << what << ": level " << g << " differs";
  }
}

void expectTilingsGiveTheOctreeColours(const std::string& mesh, const std::string& shuffled,
                                       const testing::ScratchDir& dir, const char* smallMemory) {
  const int depth = 7;
  const Levels want = inCoreLevels(mesh, depth);
  ASSERT_EQ(want.back().size() % 3, 0u);
  EXPECT_GT(want.back().size() / 3, 10000u);  // the voxels
  struct Case {
    std::string name;
    int tileDepth, threads;
    bool shuffled;
    std::string memory;
  };
  const std::vector<Case> cases = {{"tiles3-threads1", 3, 1, false, ""},
                                   {"tiles4-threads2", 4, 2, false, ""},
                                   {"one-tile", depth, 2, false, ""},
                                   {"small-memory", 0, 2, false, smallMemory},
                                   {"shuffled", 4, 2, true, ""}};
  for (const Case& c : cases) {
    BuildOptions o = optionsFor(c.shuffled ? shuffled : mesh, dir, c.name, depth);
    o.tileDepth = c.tileDepth;
    o.threads = c.threads;
    if (!c.memory.empty()) o.memoryBudget = parseMemoryBudget(c.memory, "--memory");
    expectLevels(want, tiledLevels(o), mesh + ", " + c.name);
  }
}

}  // namespace

// A cell's mean is the rounded quotient of its sums, whatever path meanOf
// takes (one voxel, an octant's few by reciprocals, 32 or 64 bits).
TEST(ColourBuild, TheMeanOfACellIsItsRoundedQuotient) {
  const auto expectMean = [](uint64_t sum, uint64_t known) {
    const CellColourSum cell{.key = 0, .rgb = {sum, sum / 2, sum / 3}, .known = known};
    const Linear16 mean = meanOf(cell);
    for (int k = 0; k < 3; ++k)
      ASSERT_EQ(mean[size_t(k)], uint16_t((cell.rgb[k] + known / 2) / known))
          << cell.rgb[k] << " / " << known;
  };
  for (uint64_t known = 1; known <= 8; ++known)
    for (uint64_t sum = 0; sum <= known * 65535; ++sum) expectMean(sum, known);
  for (uint64_t known : {9u, 100u, 65536u, 70000u, 1u << 30})
    for (uint64_t sum : {uint64_t{0}, known * 65535 / 3, known * 65535}) expectMean(sum, known);
}

TEST(ColourBuild, VertexColoursOfEveryTilingAreTheOctreeColours) {
  const testing::ScratchDir dir("svodag-colour-build");
  expectTilingsGiveTheOctreeColours(kData + "LeePerrySmith.ply", shuffledPly(dir), dir, "64M");
}

TEST(ColourBuild, TextureColoursOfEveryTilingAreTheOctreeColours) {
  const testing::ScratchDir dir("svodag-colour-build");
  // 64M, the smallest: the 1024^2 texture's pyramid fits the textures' quarter, 16 MiB.
  expectTilingsGiveTheOctreeColours(kData + "LeePerrySmith.obj", shuffledObj(dir), dir, "64M");
}

// An uncoloured input beside a coloured one: its tiles have no known voxel
// and take the colour from above them, as octreeColours hands it down.
TEST(ColourBuild, UncolouredTilesTakeTheColourFromAbove) {
  const testing::ScratchDir dir("svodag-colour-build");
  const std::string head = kData + "LeePerrySmith.ply";
  auto stream = openTriangleStream(head);
  std::vector<Triangle> batch;
  double top[3] = {-1e30, -1e30, -1e30};
  while (stream->next(batch, 4096) > 0)
    for (const Triangle& t : batch)
      for (const Point3& v : t.v)
        for (int a = 0; a < 3; ++a) top[a] = std::max(top[a], v[a]);
  // A plane beyond the head's far corner, with no colour (an OBJ without MTL).
  std::string obj;
  for (const auto& v : {std::array<double, 3>{top[0] + 0.05, top[1], top[2]},
                        {top[0] + 0.25, top[1] + 0.2, top[2]},
                        {top[0] + 0.05, top[1] + 0.2, top[2] + 0.2}})
    obj += "v " + std::to_string(v[0]) + " " + std::to_string(v[1]) + " " + std::to_string(v[2]) +
           "\n";
  writeBytes(dir.file("plane.obj"), obj + "f 1 2 3\n");
  const Levels want = inCoreLevels({head, dir.file("plane.obj")}, 7);
  for (int tileDepth : {3, 5}) {
    BuildOptions o = optionsFor(head, dir, "two" + std::to_string(tileDepth), 7);
    o.inputs.push_back(dir.file("plane.obj"));
    o.tileDepth = tileDepth;
    expectLevels(want, tiledLevels(o), "head and plane, tile depth " + std::to_string(tileDepth));
  }
}

// The colour levels of a build planned, then built in two shards, then merged.
Levels plannedColourLevels(BuildOptions o) {
  o.planOnly = true;
  build(o);
  for (int shard = 0; shard < 2; ++shard) {
    ShardOptions s;
    s.workDir = o.workDir, s.shard = shard, s.shards = 2, s.threads = 1;
    buildShard(s);
  }
  MergePlanOptions merge;
  merge.workDir = o.workDir, merge.output = o.output, merge.keepWork = true;
  try {
    mergePlanned(merge);
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("colour attributes are not written yet"),
              std::string::npos)
        << e.what();
  }
  Levels got;
  for (int g = 0; g <= o.depth; ++g) got.push_back(bytesOf(WorkLayout(o.workDir).colourLevel(g)));
  return got;
}

// A glTF's texture, decoded by its reader, travels through the work
// directory (bins/texture-0.rgb32f) to the tiles: plan, two shards, merge.
TEST(ColourBuild, DecodedTexturesReachTheTilesOfAPlan) {
  const testing::ScratchDir dir("svodag-colour-build");
  const std::string glb = kData + "LeePerrySmith_plain.glb";
  BuildOptions o = optionsFor(glb, dir, "glb", 6);
  o.tileDepth = 3;
  const Levels got = plannedColourLevels(o);
  EXPECT_TRUE(fs::exists(WorkLayout(o.workDir).decodedTexture(0)));
  expectLevels(inCoreLevels(glb, 6), got, "plan, shards, merge");
}

// One image under two samplers (Clamp and Repeat) is two textures of one image's texels: the
// work directory holds its texels once, the second texture names the first's
// ("texels_of"), and the tiles sample each with its own wrap mode. They were written (and
// read back, and held) once per texture.
TEST(ColourBuild, OneImageOfTwoSamplersTravelsToTheTilesOnce) {
  const testing::ScratchDir dir("svodag-colour-samplers");
  const std::string png = dir.file("t.png");
  const uint8_t texels[2 * 1 * 3] = {255, 0, 0, 0, 0, 255};
  ASSERT_TRUE(testing::writeImage8(png, 2, 1, 3, texels));
  // Two triangles (z = 0 and z = 1), each its own material and texture; UVs past [0, 1].
  std::string bin;
  auto put = [&](std::initializer_list<float> values) {
    for (float v : values) bin.append(reinterpret_cast<const char*>(&v), sizeof v);
  };
  put({0, 0, 0, 1, 0, 0, 0, 1, 0});
  put({0, 0, 1, 1, 0, 1, 0, 1, 1});
  put({-1, 0.5, 2, 0.5, 0.5, 0.5});
  writeBytes(dir.file("m.bin"), bin);
  auto view = [](int offset, int length) {
    return R"({"buffer":0,"byteOffset":)" + std::to_string(offset) + R"(,"byteLength":)" +
           std::to_string(length) + "}";
  };
  auto positions = [](int view, int z) {
    return R"({"bufferView":)" + std::to_string(view) +
           R"(,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,)" + std::to_string(z) +
           R"(],"max":[1,1,)" + std::to_string(z) + "]}";
  };
  const std::string gltf = dir.file("m.gltf");
  writeBytes(
      gltf,
      R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],)"
      R"("buffers":[{"uri":"m.bin","byteLength":96}],"bufferViews":[)" +
          view(0, 36) + "," + view(36, 36) + "," + view(72, 24) + R"(],"accessors":[)" +
          positions(0, 0) + "," + positions(1, 1) +
          R"(,{"bufferView":2,"componentType":5126,"count":3,"type":"VEC2"}],)"
          R"("meshes":[{"primitives":[{"attributes":{"POSITION":0,"TEXCOORD_0":2},"material":0},)"
          R"({"attributes":{"POSITION":1,"TEXCOORD_0":2},"material":1}]}],)"
          R"("materials":[{"pbrMetallicRoughness":{"baseColorTexture":{"index":0}}},)"
          R"({"pbrMetallicRoughness":{"baseColorTexture":{"index":1}}}],)"
          R"("samplers":[{"wrapS":33071,"wrapT":33071},{"wrapS":10497,"wrapT":10497}],)"
          R"("textures":[{"source":0,"sampler":0},{"source":0,"sampler":1}],)"
          R"("images":[{"uri":"t.png"}]})");
  BuildOptions o = optionsFor(gltf, dir, "samplers", 6);
  o.tileDepth = 3;
  const Levels got = plannedColourLevels(o);
  const WorkLayout work(o.workDir);
  EXPECT_TRUE(fs::exists(work.decodedTexture(0)));
  EXPECT_FALSE(fs::exists(work.decodedTexture(1)));
  const std::vector<uint8_t> list = bytesOf(work.textures());
  EXPECT_NE(std::string(list.begin(), list.end()).find(R"("texels_of": 0)"), std::string::npos);
  expectLevels(inCoreLevels({gltf}, 6), got, "plan, shards, merge");
}

// A textures' list cut short by hand is an error naming the bins, not a
// texture read past the list.
TEST(ColourBuild, ATextureListCutShortIsRefused) {
  const testing::ScratchDir dir("svodag-colour-build");
  BuildOptions o = optionsFor(kData + "LeePerrySmith.obj", dir, "cut", 5);
  o.tileDepth = 3;
  o.planOnly = true;
  build(o);
  writeBytes(WorkLayout(o.workDir).textures(), "[]");
  ShardOptions s;
  s.workDir = o.workDir;
  const std::string message = errorOf([&] { buildShard(s); }, ErrorKind::Format);
  EXPECT_NE(message.find("triangles.bin: bin "), std::string::npos) << message;
  EXPECT_NE(message.find("the partition lists 0 textures"), std::string::npos) << message;
}

// The textures have their share of --memory: more is refused before any tile.
TEST(ColourBuild, TexturesOverTheirShareOfMemoryAreRefused) {
  const testing::ScratchDir dir("svodag-colour-build");
  // A TGA (true colour, 24 bits, rows top first) of 2048 x 2048 texels.
  std::string tga("\0\0\2\0\0\0\0\0\0\0\0\0\0\x08\0\x08\x18\x20", 18);
  for (int i = 0; i < 2048 * 2048; ++i) tga += {char(7), char(i >> 11 & 255), char(i & 255)};
  writeBytes(dir.file("big.tga"), tga);
  writeBytes(dir.file("m.mtl"), "newmtl a\nKd 1 1 1\nmap_Kd big.tga\n");
  writeBytes(dir.file("m.obj"),
             "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl a\n"
             "f 1/1 2/2 3/3\n");
  BuildOptions o = optionsFor(dir.file("m.obj"), dir, "m", 5);
  o.textureReader = SVODAG_TEXTURE_READER;
  o.memoryBudget = parseMemoryBudget("64M", "--memory");
  const std::string message = errorOf([&] { build(o); }, ErrorKind::Usage);
  EXPECT_NE(message.find("more than their 16 MiB of the 64 MiB --memory"), std::string::npos)
      << message;
  EXPECT_FALSE(fs::exists(o.output));
  // With room for it, the build goes on to the colour levels.
  o.memoryBudget = parseMemoryBudget("512M", "--memory");
  EXPECT_EQ(tiledLevels(o).back().size(), inCoreLevels(dir.file("m.obj"), 5).back().size());
}

TEST(ColourBuild, NoColourBuildsTheBytesOfABuildWithoutColour) {
  const testing::ScratchDir dir("svodag-colour-build");
  BuildOptions off = optionsFor(kData + "LeePerrySmith.ply", dir, "off", 7);
  off.colour = false;
  off.tileDepth = 4;
  off.keepWork = true;
  const BuildReport report = build(off);
  EXPECT_FALSE(report.coloured);
  BuildOptions memory = optionsFor(kData + "LeePerrySmith.ply", dir, "memory", 7);
  buildInMemory(memory);  // reads no colour
  EXPECT_EQ(bytesOf(off.output), bytesOf(memory.output));
  EXPECT_FALSE(fs::exists(WorkLayout(off.workDir).colourLevel(0)));
}

TEST(ColourBuild, AMissingTextureFailsNamingItsLineAndKeepsTheFinishedTiles) {
  const testing::ScratchDir dir("svodag-colour-build");
  fs::copy_file(kData + "LeePerrySmith.obj", dir.file("head.obj"));
  fs::copy_file(kData + "LeePerrySmith.mtl", dir.file("LeePerrySmith.mtl"));
  BuildOptions o = optionsFor(dir.file("head.obj"), dir, "head", 6);
  o.tileDepth = 3;
  o.textureReader = SVODAG_TEXTURE_READER;
  auto failure = [&](ErrorKind kind) { return errorOf([&] { build(o); }, kind); };
  // Missing from the start: the reader names the .mtl line.
  std::string message = failure(ErrorKind::Input);
  EXPECT_NE(message.find("LeePerrySmith.mtl:6: texture"), std::string::npos) << message;
  EXPECT_NE(message.find("Map-COL.jpg"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(o.output));
  // Gone after some tiles were built (stopped by --max-voxels): the tiles
  // stage names it, and keeps the tiles.
  fs::copy_file(kData + "Map-COL.jpg", dir.file("Map-COL.jpg"));
  o.force = false;
  o.maxVoxels = 3000;
  failure(ErrorKind::Limit);
  // Each tile colour file and when it was written: a reused tile is not written again.
  const auto tiles = [&] {
    std::map<std::string, fs::file_time_type> written;
    for (const auto& e : fs::directory_iterator(WorkLayout(o.workDir).tilesFolder()))
      if (e.path().extension() == ".colour") written[e.path()] = fs::last_write_time(e.path());
    return written;
  };
  const auto kept = tiles();
  EXPECT_GT(kept.size(), 0u);
  fs::remove(dir.file("Map-COL.jpg"));
  o.maxVoxels = 0;
  message = failure(ErrorKind::Input);
  EXPECT_NE(message.find("LeePerrySmith.mtl:6: texture"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(o.output));
  EXPECT_EQ(tiles(), kept);
  // Back again: the rerun reuses them and gives the same colours.
  fs::copy_file(kData + "Map-COL.jpg", dir.file("Map-COL.jpg"));
  expectLevels(inCoreLevels(dir.file("head.obj"), 6), tiledLevels(o), "resumed");
  const auto after = tiles();
  EXPECT_GT(after.size(), kept.size());
  for (const auto& [path, time] : kept) EXPECT_EQ(after.at(path), time) << path;
}

TEST(ColourBuild, NanTextureCoordinatesFailNamingTheLine) {
  const testing::ScratchDir dir("svodag-colour-build");
  writeBytes(dir.file("m.mtl"), "newmtl a\nKd 1 1 1\n");
  writeBytes(dir.file("m.obj"),
             "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt nan 0\nvt 0 1\nusemtl a\n"
             "f 1/1 2/2 3/3\n");
  BuildOptions o = optionsFor(dir.file("m.obj"), dir, "m", 5);
  const std::string message = errorOf([&] { build(o); }, ErrorKind::Input);
  EXPECT_NE(message.find("m.obj:6: vt"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(o.output));
  // --no-colour reads the shape alone.
  o.colour = false;
  EXPECT_NO_THROW(build(o));
}

}  // namespace svodag
