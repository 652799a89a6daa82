// The texture reader module: a file in, RGB floats out, through OpenImageIO.
#include "formats/texture_reader.h"

#include "formats/mesh/surface_colour.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <new>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

namespace {

// OpenImageIO gives one line per fault it met (a TIFF cut short: one per strip); an error is
// one line, so they are joined by "; " and the last newline dropped.
std::string oneLine(std::string message) {
  while (!message.empty() && message.back() == '\n') message.pop_back();
  for (size_t at = message.find('\n'); at != std::string::npos; at = message.find('\n', at))
    message.replace(at, 1, "; ");
  return message;
}

int fail(char* error, size_t errorSize, const std::string& message) {
  std::snprintf(error, errorSize, "%s", oneLine(message).c_str());
  return 1;
}

// The formats a texture may be in, told by the file's first bytes: OpenImageIO's own choice
// tries every reader it has on a file whose name tells it nothing (the /proc/self/fd path the
// module is given), each reader's probe opening the file: a Photoshop file hung for ever
// (its thumbnail read through the image cache while the probe held OpenImageIO's lock), and
// the probes run parsers a texture never needs (FFmpeg, camera raw, DICOM, ...). PNG, JPEG,
// TIFF and OpenEXR are decoded by their own well-kept libraries (libpng, libjpeg-turbo,
// libtiff, OpenEXR); TGA, BMP and DDS are OpenImageIO's own small readers, kept because mesh
// textures are often in them (game assets; docs/colour.md, "Texture formats").
struct Format {
  const char* name;   // OpenImageIO's
  const char* magic;  // the file's first bytes
  size_t magicSize;
};
constexpr Format kFormats[] = {
    {"png", "\x89PNG\r\n\x1a\n", 8},
    {"jpeg", "\xff\xd8\xff", 3},
    {"tiff", "II*\0", 4},
    {"tiff", "MM\0*", 4},
    {"tiff", "II+\0", 4},
    {"tiff", "MM\0+", 4},  // BigTIFF
    {"openexr", "v/1\x01", 4},
    {"bmp", "BM", 2},
    {"dds", "DDS ", 4},
};

// TGA has no magic: its header's colour map type (0 or 1), image type (colour mapped, true
// colour or grey, raw or run-length) and bits per texel (8, 15, 16, 24 or 32) are checked.
bool looksLikeTga(const unsigned char* head, size_t n) {
  if (n < 18) return false;
  const unsigned type = head[2], bits = head[16];
  return head[1] <= 1 &&
         (type == 1 || type == 2 || type == 3 || type == 9 || type == 10 || type == 11) &&
         (bits == 8 || bits == 15 || bits == 16 || bits == 24 || bits == 32);
}

// OpenImageIO's name of the file's format, or "" when it is none of those above.
std::string formatOf(const char* path) {
  unsigned char head[18] = {};
  size_t n = 0;
  if (FILE* f = std::fopen(path, "rb")) {
    n = std::fread(head, 1, sizeof head, f);
    std::fclose(f);
  }
  for (const Format& format : kFormats)
    if (n >= format.magicSize && std::memcmp(head, format.magic, format.magicSize) == 0)
      return format.name;
  return looksLikeTga(head, n) ? "targa" : "";
}

}  // namespace

extern "C" int svodag_read_texture_v2(const char* path, uint64_t maxBytes,
                                      SvodagTextureImage* image, char* error,
                                      size_t errorSize) try {
  *image = {};
  // The texels as the file stores them: OpenImageIO multiplies a PNG's or a TGA's colour by its
  // alpha by default, and alpha is no part of a texture's colour (a transparent red was black).
  OIIO::ImageSpec config;
  config.attribute("oiio:UnassociatedAlpha", 1);
  const std::string format = formatOf(path);
  if (format.empty())
    return fail(error, errorSize,
                "not an image of a format this reader takes (PNG, JPEG, TIFF, OpenEXR, TGA, BMP "
                "or DDS, told by its first bytes)");
  // The reader of that format alone, never the others' probes.
  auto in = OIIO::ImageInput::create(format, false, &config);
  OIIO::ImageSpec opened;
  if (!in || !in->open(path, opened, config)) {
    const std::string why = in ? in->geterror() : OIIO::geterror();
    return fail(error, errorSize, why.empty() ? "not a readable " + format + " file" : why);
  }
  const OIIO::ImageSpec& spec = in->spec();
  const int channels = spec.nchannels;
  // A volume (a DDS volume texture, an OpenVDB grid) has `depth` slices that read_image writes
  // whole, past the one slice's texels allocated here (a heap overflow); a deep image has no
  // one value a texel.
  if (spec.depth != 1 || spec.deep)
    return fail(error, errorSize,
                std::string(spec.deep ? "a deep image" : "a volume") + " of " +
                    std::to_string(spec.width) + " x " + std::to_string(spec.height) + " x " +
                    std::to_string(spec.depth) + " texels is not a texture this reader takes");
  // A cube map is six faces stacked into one image, and a file of several images (a multi-page
  // TIFF, a multi-part EXR) holds more than one picture: read as one texture,
  // the mesh would silently get a face or a page that was not meant for it.
  if (spec.get_string_attribute("textureformat") == "CubeFace Environment")
    return fail(error, errorSize,
                "a cube map (six faces of an environment) is not a texture this reader takes");
  if (in->seek_subimage(1, 0))
    return fail(error, errorSize,
                "the file holds several images (pages, parts or frames): which one is the "
                "texture is not known; give a file of one image");
  (void)in->geterror();  // a reader may note the missing second image as an error
  if (!in->seek_subimage(0, 0)) return fail(error, errorSize, in->geterror());
  // A picture a mesh can use: at most 65536 texels a side and 2^30 in all.
  if (!svodag::isTextureSize(spec.width, spec.height) || channels <= 0)
    return fail(error, errorSize,
                "an image of " + std::to_string(spec.width) + " x " + std::to_string(spec.height) +
                    " texels and " + std::to_string(channels) +
                    " channels is not a texture this reader takes");
  // Two channels are a grey and its alpha (a PNG's Y, A); others (an EXR's R, G) are no colour
  // this reader can tell: read as grey they were silently the red alone.
  if (channels == 2 && spec.alpha_channel != 1)
    return fail(error, errorSize,
                "its 2 channels (" + spec.channelnames[0] + ", " + spec.channelnames[1] +
                    ") are not a grey and its alpha: which colour they are is not known");
  const size_t texels = size_t(spec.width) * size_t(spec.height);
  if (svodag::textureBytes(spec.width, spec.height) > maxBytes) {
    fail(error, errorSize, svodag::textureSizeWords(spec.width, spec.height));
    return 2;
  }
  float* rgb = static_cast<float*>(std::malloc(texels * 3 * sizeof(float)));
  if (!rgb) return fail(error, errorSize, "out of memory for the texels");
  // Only the channels used, straight into the texels (R, G, B; or the grey into each texel's
  // first): every channel read (a layered EXR, a TIFF of 64) took 4 bytes a channel a texel
  // more than the texture is charged (a 2048 x 2048 TIFF of 64 channels: 1 GB).
  const int used = channels >= 3 ? 3 : 1;
  if (!in->read_image(0, 0, 0, used, OIIO::TypeDesc::FLOAT, rgb, 3 * sizeof(float))) {
    std::free(rgb);
    return fail(error, errorSize, in->geterror());
  }
  // A decoder that met a fault it could fill in (a JPEG cut short: its missing rows grey) says so
  // as an error yet reads the image: the texels would be silently wrong.
  if (in->has_error()) {
    std::free(rgb);
    return fail(error, errorSize, in->geterror());
  }
  // Grey (and grey with alpha) is the same value in R, G and B; alpha is not used.
  for (size_t t = 0; t < texels; ++t)
    for (size_t k = 0; k < 3; ++k) {
      const float value = rgb[t * 3 + (channels >= 3 ? k : 0)];
      if (!std::isfinite(value)) {  // std::clamp would pass a NaN on as the colour
        std::free(rgb);
        return fail(error, errorSize,
                    "texel (" + std::to_string(t % size_t(spec.width)) + ", " +
                        std::to_string(t / size_t(spec.width)) + ") is NaN or infinite");
      }
      rgb[t * 3 + k] = std::clamp(value, 0.0f, 1.0f);
    }
  image->width = spec.width;
  image->height = spec.height;
  image->encodedSrgb = spec.format.is_floating_point() ? 0 : 1;
  image->rgb = rgb;
  return 0;
} catch (const std::bad_alloc&) {
  // The reader process's address space is bounded by the budget (pipeline/texture.cpp): a
  // decoder that asks for more was told so by a corrupt size (a TIFF tile of 32768 x 32768
  // over 16 x 16 texels asked for 24 GB).
  return fail(error, errorSize,
              "decoding it asks for more memory than the texture reader may take: a corrupt size "
              "in the file, or an image larger than the textures' budget");
} catch (const std::exception& e) {
  return fail(error, errorSize, e.what());
}

extern "C" void svodag_free_texture_v1(SvodagTextureImage* image) {
  std::free(image->rgb);
  image->rgb = nullptr;
}
