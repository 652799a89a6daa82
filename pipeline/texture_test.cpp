// Textures read through the module under hostile images: values that are no
// colour are the image's fault, named with the texel.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <OpenImageIO/imageio.h>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/error.h"
#include "pipeline/texture.h"
#include "tests/support/image_files.h"
#include "tests/support/scratch_dir.h"

namespace svodag {

namespace {

// A DDS of width x height 32-bit texels (each "\0\0\xff\xff": red, alpha 1), `slices` deep
// (a volume above 0), `faces` images of them (six: a cube map, with caps2's cube bits), the
// blue channel's mask `blueMask` (its usual 0xff; 0 sent OpenImageIO's reader into a loop).
std::string rgbaDds(uint32_t width, uint32_t height, uint32_t slices, uint32_t faces,
                    uint32_t blueMask = 0x000000ff) {
  auto u32 = [](std::string& s, uint32_t v) {
    for (int i = 0; i < 4; ++i) s.push_back(char((v >> (8 * i)) & 0xff));
  };
  std::string bytes = "DDS ";
  u32(bytes, 124);                                                 // header size
  u32(bytes, 0x1 | 0x2 | 0x4 | 0x1000 | (slices ? 0x800000 : 0));  // caps, height, width, format
  u32(bytes, height), u32(bytes, width), u32(bytes, width * 4), u32(bytes, slices), u32(bytes, 1);
  bytes.append(44, '\0');
  u32(bytes, 32), u32(bytes, 0x40 | 0x1), u32(bytes, 0), u32(bytes, 32);  // RGB with alpha
  u32(bytes, 0x00ff0000), u32(bytes, 0x0000ff00), u32(bytes, blueMask), u32(bytes, 0xff000000);
  const bool complex = slices || faces > 1;
  u32(bytes, 0x1000 | (complex ? 0x8 : 0));
  u32(bytes, slices ? 0x200000 : faces == 6 ? 0x200 | 0xfc00 : 0);
  u32(bytes, 0), u32(bytes, 0), u32(bytes, 0);
  for (uint32_t t = 0; t < width * height * std::max(slices, 1u) * faces; ++t)
    bytes += std::string("\0\0\xff\xff", 4);
  return bytes;
}

// The Error(Input) of reading `path` as the texture of "m.mtl:4", or "no error".
std::string inputError(const std::string& path, const TextureBudget& budget = {}) {
  try {
    readTextures({TextureRef{path, "m.mtl:4"}}, SVODAG_TEXTURE_READER, "", budget);
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Input);
    return e.what();
  }
  return "no error";
}

}  // namespace

TEST(TextureAttack, ANaNOrInfiniteTexelIsAnErrorNamingIt) {
  const std::string dir =
      (std::filesystem::temp_directory_path() / ("svodag-texnan-" + std::to_string(::getpid())))
          .string();
  std::filesystem::create_directories(dir);
  for (const float bad : {std::nanf(""), INFINITY}) {
    const std::string exr = dir + "/t.exr";
    float texels[2 * 2 * 3] = {0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f,
                               0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f};
    texels[(1 * 2 + 0) * 3 + 1] = bad;  // texel (0, 1), green
    ASSERT_TRUE(testing::writeImage(exr, OIIO::ImageSpec(2, 2, 3, OIIO::TypeDesc::FLOAT), texels));
    EXPECT_EQ(inputError(exr), "m.mtl:4: texture " + exr + ": texel (0, 1) is NaN or infinite");
  }
  std::filesystem::remove_all(dir);
}

// Two channels are a grey and its alpha; an EXR of R and G is refused (it
// was read as grey: the red alone).
TEST(TextureAttack, TwoChannelsAreGreyAndAlphaOrRefused) {
  const testing::ScratchDir dir("svodag-tex2");
  const std::string exr = dir.file("t.exr");
  const float texels[2 * 2 * 2] = {0.25f, 1, 0.25f, 1, 0.25f, 1, 0.25f, 1};
  auto write = [&](const std::vector<std::string>& names, int alpha) {
    OIIO::ImageSpec spec(2, 2, 2, OIIO::TypeDesc::FLOAT);
    spec.channelnames = names;
    spec.alpha_channel = alpha;
    ASSERT_TRUE(testing::writeImage(exr, spec, texels));
  };
  write({"R", "G"}, -1);
  EXPECT_EQ(inputError(exr), "m.mtl:4: texture " + exr +
                                 ": its 2 channels (R, G) are not a grey and its alpha: which "
                                 "colour they are is not known");
  write({"Y", "A"}, 1);
  const std::vector<Texture> grey =
      readTextures({TextureRef{exr, "m.mtl:4"}}, SVODAG_TEXTURE_READER);
  ASSERT_EQ(grey.size(), 1u);
  EXPECT_EQ(grey[0].sample(0.5, 0.5, 0), (LinearRgb{0.25f, 0.25f, 0.25f}));
}

// A few bytes of PNG can declare a huge picture: textures are held to the
// memory given (--memory's share) from each image's header, before a texel
// is decoded (they were decoded whole, 1.7 GB for a 216 KB PNG under
// --memory 128M, and refused after).
TEST(TextureAttack, ImagesPastTheMemoryGivenAreRefusedFromTheirHeader) {
  const std::string dir =
      (std::filesystem::temp_directory_path() / ("svodag-texmem-" + std::to_string(::getpid())))
          .string();
  std::filesystem::create_directories(dir);
  const std::string png = dir + "/t.png";
  std::vector<uint8_t> texels(64 * 32 * 3, 200);
  ASSERT_TRUE(testing::writeImage8(png, 64, 32, 3, texels.data()));
  const uint64_t one = textureBytes(64, 32);
  EXPECT_EQ(one, (64 * 32 + 32 * 16 + 16 * 8 + 8 * 4 + 4 * 2 + 2 * 1 + 1 * 1) * 12u);
  // Another file of the same image: one file named twice is read (and charged) once.
  const std::string png2 = dir + "/t2.png";
  std::filesystem::copy_file(png, png2);
  const TextureRef a{png, "m.mtl:2"}, b{png2, "m.mtl:5"};
  const std::vector<Texture> fits = readTextures({a}, SVODAG_TEXTURE_READER, "", {one, ""});
  ASSERT_EQ(fits.size(), 1u);
  EXPECT_EQ(fits[0].bytes(), one);
  // The one image past the budget; the second of two past what the first left.
  auto refusal = [&](const std::vector<TextureRef>& refs, uint64_t bytes) -> std::string {
    try {
      readTextures(refs, SVODAG_TEXTURE_READER, "", {bytes, "the share"});
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Usage);
      return e.what();
    }
    return "no error";
  };
  const std::string words =
      ": texture " + png + ": an image of 64 x 32 texels takes 0 MiB with its pyramid";
  EXPECT_EQ(refusal({a}, one - 1), "m.mtl:2" + words + ", more than the share");
  EXPECT_EQ(refusal({a, b}, 2 * one - 1),
            "m.mtl:5: texture " + png2 +
                ": an image of 64 x 32 texels takes 0 MiB with its pyramid, after 0 MiB of "
                "textures before it, more than the share");
  // Texels a mesh's reader decoded (glTF's) are held to the same budget: they were copied in
  // whatever their size.
  TextureRef decoded{"m.glb", "m.glb: texture 0 (image 0)"};
  decoded.decoded = std::make_shared<const std::vector<float>>(64 * 32 * 3, 0.5f);
  decoded.width = 64, decoded.height = 32;
  EXPECT_EQ(refusal({decoded}, one - 1),
            "m.glb: texture 0 (image 0): texture m.glb: an image of 64 x 32 texels takes 0 MiB "
            "with its pyramid, more than the share");
  EXPECT_EQ(readTextures({decoded}, SVODAG_TEXTURE_READER, "", {one, ""}).size(), 1u);
  std::filesystem::remove_all(dir);
}

// A DDS volume texture of 4 x 4 x 64 texels (a 3D image): OpenImageIO reads all 64 slices,
// which were written past the one slice's texels allocated (a heap overflow, a crash).
TEST(TextureAttack, AVolumeIsRefusedNotReadPastItsTexels) {
  const testing::ScratchDir dir("svodag-texvol");
  const std::string dds = dir.file("t.dds");
  const std::string bytes = rgbaDds(4, 4, 64, 1);
  std::ofstream(dds, std::ios::binary) << bytes;
  EXPECT_EQ(inputError(dds), "m.mtl:4: texture " + dds +
                                 ": a volume of 4 x 4 x 64 texels is not a texture this reader "
                                 "takes");
}

// Alpha is no part of a texture's colour: OpenImageIO multiplied a PNG's colour by its alpha
// (a transparent red texel was black, a half transparent one half as bright).
TEST(TextureAttack, AlphaDoesNotDarkenTheColour) {
  const testing::ScratchDir dir("svodag-texalpha");
  const std::string png = dir.file("t.png");
  const uint8_t texels[2 * 1 * 4] = {255, 0, 0, 0, 0, 255, 0, 128};  // red, alpha 0; green, 1/2
  OIIO::ImageSpec spec(2, 1, 4, OIIO::TypeDesc::UINT8);
  spec.attribute("oiio:UnassociatedAlpha", 1);  // the values as given, as exporters write them
  ASSERT_TRUE(testing::writeImage(png, spec, texels));
  const std::vector<Texture> t = readTextures({TextureRef{png, "m.mtl:4"}}, SVODAG_TEXTURE_READER);
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].sample(0.25, 0.5, 0), (LinearRgb{1, 0, 0}));
  EXPECT_EQ(t[0].sample(0.75, 0.5, 0), (LinearRgb{0, 1, 0}));
}

// A JPEG cut short decodes, its missing rows filled in grey by libjpeg, which OpenImageIO
// reports as an error of a read that succeeded: the texture was silently wrong.
TEST(TextureAttack, AJpegCutShortIsAnErrorNotGrey) {
  const testing::ScratchDir dir("svodag-texcut");
  const std::string jpg = dir.file("t.jpg");
  std::vector<uint8_t> texels(64 * 64 * 3);
  for (size_t i = 0; i < texels.size(); ++i) texels[i] = uint8_t(i * 7919 % 251);  // no run
  ASSERT_TRUE(testing::writeImage8(jpg, 64, 64, 3, texels.data()));
  ASSERT_EQ(readTextures({TextureRef{jpg, "m.mtl:4"}}, SVODAG_TEXTURE_READER).size(), 1u);
  std::filesystem::resize_file(jpg, std::filesystem::file_size(jpg) / 2);
  EXPECT_EQ(inputError(jpg), "m.mtl:4: texture " + jpg +
                                 ": JPEG error: Premature end of JPEG file (\"" + jpg + "\")");
}

// A cube map's six faces come out of OpenImageIO as one image stacked 1 x 6, and a multi-page
// TIFF as its first page: either was built as a texture with nothing said.
TEST(TextureAttack, ACubeMapOrAFileOfSeveralImagesIsRefused) {
  const testing::ScratchDir dir("svodag-texcube");
  const std::string dds = dir.file("t.dds");
  const std::string bytes = rgbaDds(4, 4, 0, 6);
  std::ofstream(dds, std::ios::binary) << bytes;
  EXPECT_EQ(inputError(dds), "m.mtl:4: texture " + dds +
                                 ": a cube map (six faces of an environment) is not a texture "
                                 "this reader takes");

  const std::string tif = dir.file("pages.tif");
  const uint8_t page[2 * 2 * 3] = {255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255};
  const OIIO::ImageSpec specs[2] = {OIIO::ImageSpec(2, 2, 3, OIIO::TypeDesc::UINT8),
                                    OIIO::ImageSpec(2, 2, 3, OIIO::TypeDesc::UINT8)};
  auto out = OIIO::ImageOutput::create(tif);
  ASSERT_TRUE(out && out->open(tif, 2, specs) && out->write_image(OIIO::TypeDesc::UINT8, page) &&
              out->open(tif, specs[1], OIIO::ImageOutput::AppendSubimage) &&
              out->write_image(OIIO::TypeDesc::UINT8, page) && out->close());
  EXPECT_EQ(inputError(tif), "m.mtl:4: texture " + tif +
                                 ": the file holds several images (pages, parts or frames): "
                                 "which one is the texture is not known; give a file of one "
                                 "image");
  // The same page alone is a texture.
  const std::string one = dir.file("one.tif");
  ASSERT_TRUE(testing::writeImage(one, specs[0], page));
  EXPECT_EQ(inputError(one), "no error");
}

// OpenImageIO reports a TIFF cut short with a line per strip it could not read: the error is
// one line, its faults joined.
TEST(TextureAttack, AnErrorOfSeveralLinesIsOneLine) {
  const testing::ScratchDir dir("svodag-texlines");
  const std::string tif = dir.file("t.tif");
  std::vector<uint8_t> texels(64 * 64 * 3);
  for (size_t i = 0; i < texels.size(); ++i) texels[i] = uint8_t(i * 7919 % 251);
  OIIO::ImageSpec spec(64, 64, 3, OIIO::TypeDesc::UINT8);
  spec.attribute("tiff:RowsPerStrip", 8);
  ASSERT_TRUE(testing::writeImage(tif, spec, texels.data()));
  std::filesystem::resize_file(tif, std::filesystem::file_size(tif) / 2);
  const std::string error = inputError(tif);
  EXPECT_EQ(error.find('\n'), std::string::npos) << error;
  EXPECT_NE(error.find("; "), std::string::npos) << error;
  EXPECT_EQ(error.rfind("m.mtl:4: texture " + tif + ": ", 0), 0u) << error;
}

// One image named with several wrap modes (glTF samplers, or one map_Kd file in two
// materials): its texels are held once and charged once, each texture sampling with its own
// wraps. They were copied and charged per wrap mode: two fitted a budget of one no longer.
// The format is told by the file's first bytes from a short list (docs/colour.md, "Texture
// formats"): OpenImageIO's own choice ran every reader's probe on a file whose name tells
// nothing (a Photoshop file with a thumbnail hung for ever in the probe) and read formats no
// texture needs. A PNM or an SGI image OpenImageIO reads is refused, naming the line; a PNG,
// a TGA (no magic: told by its header) and an OpenEXR still read.
TEST(TextureAttack, OnlyTheListedFormatsAreReadToldByTheirFirstBytes) {
  const testing::ScratchDir dir("svodag-texformats");
  const uint8_t texels[2 * 1 * 3] = {255, 0, 0, 0, 0, 255};
  const std::string refusal =
      ": not an image of a format this reader takes (PNG, JPEG, TIFF, OpenEXR, TGA, BMP or DDS, "
      "told by its first bytes)";
  for (const char* name : {"t.ppm", "t.sgi", "t.png", "t.tga", "t.exr"}) {
    const std::string path = dir.file(name);
    ASSERT_TRUE(testing::writeImage8(path, 2, 1, 3, texels)) << name;
    // Under a name that tells nothing, as an upload may have it.
    const std::string bare = dir.file(std::string(name) + ".bin");
    std::filesystem::rename(path, bare);
    const bool listed = std::string(name) == "t.png" || std::string(name) == "t.tga" ||
                        std::string(name) == "t.exr";
    if (listed) {
      const std::vector<Texture> t =
          readTextures({TextureRef{bare, "m.mtl:4"}}, SVODAG_TEXTURE_READER);
      ASSERT_EQ(t.size(), 1u) << name;
      EXPECT_EQ(t[0].sample(0.25, 0.5, 0), (LinearRgb{1, 0, 0})) << name;
      EXPECT_EQ(t[0].sample(0.75, 0.5, 0), (LinearRgb{0, 0, 1})) << name;
    } else {
      EXPECT_EQ(inputError(bare), "m.mtl:4: texture " + bare + refusal) << name;
    }
  }
  // Bytes of no format at all, and an empty file.
  const std::string text = dir.file("t.txt");
  std::ofstream(text) << "newmtl not an image\n";
  EXPECT_EQ(inputError(text), "m.mtl:4: texture " + text + refusal);
  const std::string empty = dir.file("empty.png");
  std::ofstream(empty).close();
  EXPECT_EQ(inputError(empty), "m.mtl:4: texture " + empty + refusal);
}

namespace {

// The process's resident peak since `resetPeakResident` (VmHWM), in bytes.
uint64_t peakResident() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stoull(line.substr(6)) * 1024;
  return 0;
}
bool resetPeakResident() { return bool(std::ofstream("/proc/self/clear_refs") << "5"); }

}  // namespace

// A decoder may allocate what a corrupt header says before the image's size is known: an
// OpenEXR attribute that says it is 2 GiB long took 2.1 GB resident in the build's own process
// (a 16 MiB texture budget). The reader runs in a process of its own, bounded in memory by the
// budget: the allocation fails there, the texture is an error naming its line, and this
// process does not grow.
TEST(TextureAttack, ADecoderAllocatingWhatAHeaderSaysIsBoundedInItsOwnProcess) {
  const testing::ScratchDir dir("svodag-texbomb");
  const std::string exr = dir.file("t.exr");
  OIIO::ImageSpec spec(2, 1, 3, OIIO::TypeDesc::FLOAT);
  spec.attribute("svodag:pad", "x");
  const float texels[2 * 3] = {1, 0, 0, 0, 0, 1};
  ASSERT_TRUE(testing::writeImage(exr, spec, texels));
  std::string bytes;
  {
    std::ifstream in(exr, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  const std::string attribute("svodag:pad\0string\0\x01\0\0\0", 22);
  const size_t at = bytes.find(attribute);
  ASSERT_NE(at, std::string::npos);
  bytes.replace(at + 18, 4, std::string("\xf0\xff\xff\x7f", 4));  // 2 GiB less 16 bytes
  std::ofstream(exr, std::ios::binary | std::ios::trunc) << bytes;
  ASSERT_TRUE(resetPeakResident());
  const uint64_t before = peakResident();
  const std::string error = inputError(exr, TextureBudget{uint64_t{16} << 20, ""});
  EXPECT_EQ(error.rfind("m.mtl:4: texture " + exr + ": ", 0), 0u) << error;
  EXPECT_LT(peakResident() - std::min(before, peakResident()), uint64_t{256} << 20);
}

// A TIFF's tile size is its header's word: a tile of 32768 x 32768 over 16 x 16 texels made
// libtiff ask for 24 GB (the build was killed). In the reader process the allocation is refused,
// and the error says what it was.
TEST(TextureAttack, ATileLargerThanTheImageIsRefusedItsMemoryBounded) {
  const testing::ScratchDir dir("svodag-textile");
  const std::string tif = dir.file("t.tif");
  OIIO::ImageSpec spec(16, 16, 3, OIIO::TypeDesc::UINT8);
  spec.tile_width = spec.tile_height = 16;
  const std::vector<uint8_t> texels(16 * 16 * 3, 200);
  ASSERT_TRUE(testing::writeImage(tif, spec, texels.data()));
  ASSERT_EQ(inputError(tif), "no error");
  std::string bytes;
  {
    std::ifstream in(tif, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  ASSERT_EQ(bytes.substr(0, 4), std::string("II*\0", 4));
  auto u16 = [&](size_t at) {
    return unsigned(uint8_t(bytes[at])) | unsigned(uint8_t(bytes[at + 1])) << 8;
  };
  const size_t directory = u16(4) | size_t(u16(6)) << 16;
  int patched = 0;
  for (unsigned e = 0; e < u16(directory); ++e) {
    const size_t entry = directory + 2 + 12 * e;
    if (u16(entry) != 322 && u16(entry) != 323) continue;            // TileWidth, TileLength
    bytes[entry + 8] = 0, bytes[entry + 9] = char(0x80), ++patched;  // 32768, short or long
    if (u16(entry + 2) == 4) bytes[entry + 10] = bytes[entry + 11] = 0;
  }
  ASSERT_EQ(patched, 2);
  std::ofstream(tif, std::ios::binary | std::ios::trunc) << bytes;
  EXPECT_EQ(inputError(tif, TextureBudget{uint64_t{16} << 20, ""}),
            "m.mtl:4: texture " + tif +
                ": decoding it asks for more memory than the texture reader may take: a corrupt "
                "size in the file, or an image larger than the textures' budget");
}

// OpenImageIO's DDS reader never ends on a colour mask of 0 (a mutation of its own test image
// ran 23 s of CPU in 30 s, and on): the build hung. In the reader process its CPU time is
// bounded (the floor set to 1 s here), and the texture is an error naming its line.
TEST(TextureAttack, ADecoderThatLoopsIsEndedByItsCpuTime) {
  const testing::ScratchDir dir("svodag-texloop");
  const std::string dds = dir.file("t.dds");
  const std::string bytes = rgbaDds(4, 4, 0, 1, /*blueMask=*/0);
  std::ofstream(dds, std::ios::binary) << bytes;
  ::setenv("SVODAG_TEXTURE_CPU_SECONDS", "1", 1);
  // A 16 MiB budget: 1 s more of CPU.
  const std::string error = inputError(dds, TextureBudget{uint64_t{16} << 20, ""});
  ::unsetenv("SVODAG_TEXTURE_CPU_SECONDS");
  EXPECT_EQ(error, "m.mtl:4: texture " + dds +
                       ": the reader ran past its CPU time limit of 2 s to read it: a loop in a "
                       "corrupt file");
}

// The same loop read by a thread that blocks SIGXCPU and SIGALRM (a program that takes its
// signals by signalfd), in a process that ignores SIGCHLD (as whoever started it may have,
// across exec): the reader inherited the mask across fork and exec, its CPU and wall limits
// never came, and it spun for ever; and its end, reaped by the kernel, read "exit status 0".
TEST(TextureAttack, ADecoderThatLoopsIsEndedWhateverSignalStateTheBuildHas) {
  const testing::ScratchDir dir("svodag-texmask");
  const std::string dds = dir.file("t.dds");
  std::ofstream(dds, std::ios::binary) << rgbaDds(4, 4, 0, 1, /*blueMask=*/0);
  sigset_t limits, before;
  sigemptyset(&limits);
  sigaddset(&limits, SIGXCPU);
  sigaddset(&limits, SIGALRM);
  ASSERT_EQ(::pthread_sigmask(SIG_BLOCK, &limits, &before), 0);
  struct sigaction ignore {
  }, child{};
  ignore.sa_handler = SIG_IGN;
  ASSERT_EQ(::sigaction(SIGCHLD, &ignore, &child), 0);
  ::setenv("SVODAG_TEXTURE_CPU_SECONDS", "1", 1);
  std::string error = "no error";
  try {
    readTextures({TextureRef{dds, "m.mtl:4"}}, SVODAG_TEXTURE_READER, "",
                 TextureBudget{uint64_t{16} << 20, ""});
  } catch (const Error& e) {
    error = e.what();
  }
  ::unsetenv("SVODAG_TEXTURE_CPU_SECONDS");
  ::pthread_sigmask(SIG_SETMASK, &before, nullptr);
  ::sigaction(SIGCHLD, &child, nullptr);
  EXPECT_EQ(error, "m.mtl:4: texture " + dds +
                       ": the reader ran past its CPU time limit of 2 s to read it: a loop in a "
                       "corrupt file");
}

TEST(Texture, RefsOfOneImageShareItsTexelsUnderTheirOwnWraps) {
  const std::vector<float> redBlue = {1, 0, 0, 0, 0, 1};  // 2 x 1 texels, linear
  TextureRef repeat{"m.glb", "m.glb: texture 0 (image 0)"};
  repeat.decoded = std::make_shared<const std::vector<float>>(redBlue);
  repeat.width = 2, repeat.height = 1;
  TextureRef clamp = repeat;
  clamp.place = "m.glb: texture 1 (image 0)", clamp.wrapU = WrapMode::Clamp;
  const uint64_t one = textureBytes(2, 1);
  const std::vector<Texture> t =
      readTextures({repeat, clamp}, SVODAG_TEXTURE_READER, "", {one, "one image"});
  ASSERT_EQ(t.size(), 2u);
  EXPECT_TRUE(t[0].sharesTexelsWith(t[1]));
  EXPECT_EQ(t[0].sample(1.25, 0.5, 0), (LinearRgb{1, 0, 0}));  // 0.25 again: red
  EXPECT_EQ(t[1].sample(1.25, 0.5, 0), (LinearRgb{0, 0, 1}));  // the last texel: blue
  // Other texels are another image, even of the same size and values.
  TextureRef other = clamp;
  other.decoded = std::make_shared<const std::vector<float>>(redBlue);
  EXPECT_FALSE(readTextures({repeat, other}, SVODAG_TEXTURE_READER)[0].sharesTexelsWith(
      readTextures({repeat, other}, SVODAG_TEXTURE_READER)[1]));

  // A file named twice is read once.
  const testing::ScratchDir dir("svodag-texshare");
  const std::string png = dir.file("t.png");
  const uint8_t texels[2 * 1 * 3] = {255, 0, 0, 0, 0, 255};
  ASSERT_TRUE(testing::writeImage8(png, 2, 1, 3, texels));
  TextureRef first{png, "m.mtl:4"}, second{png, "m.mtl:9"};
  second.wrapU = WrapMode::Clamp;
  const std::vector<Texture> read =
      readTextures({first, second}, SVODAG_TEXTURE_READER, "", {one, "one image"});
  ASSERT_EQ(read.size(), 2u);
  EXPECT_TRUE(read[0].sharesTexelsWith(read[1]));
  EXPECT_EQ(read[0].sample(1.25, 0.5, 0), (LinearRgb{1, 0, 0}));
  EXPECT_EQ(read[1].sample(1.25, 0.5, 0), (LinearRgb{0, 0, 1}));
}

}  // namespace svodag
