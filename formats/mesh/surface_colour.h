#pragma once
// The colour of a mesh's surface, per triangle, as the readers give it
// (docs/colour.md): a linear-light colour at each corner, optionally times a
// texture looked up at the corners' texture coordinates. Colours on disk are
// sRGB (PLY, MTL, glTF's COLOR_0 aside): the readers decode them once, here.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/units.h"

namespace svodag {

using LinearRgb = std::array<float, 3>;  // linear light, each channel in [0, 1]
using Srgb8 = std::array<uint8_t, 3>;    // 8-bit sRGB codes: how colours are stored and shown

// The sRGB transfer function and its inverse (IEC 61966-2-1), on [0, 1].
float srgbToLinear(float encoded);
float linearToSrgb(float linear);
// The nearest 8-bit sRGB code of a linear value (clamped to [0, 1]).
uint8_t linearToSrgb8(float linear);
// An 8-bit sRGB code decoded, from a table.
float srgb8ToLinear(uint8_t code);

// Whether a float colour channel read from a file is a fraction: [0, 1], and
// past 1 by an exporter's rounding at most (0..255 written as floats, or a
// negative, would be clamped to a silently wrong colour). NaN is not.
inline constexpr double kColourSlack = 1e-6;
inline bool isColourFraction(double value) { return value >= 0 && value <= 1 + kColourSlack; }

// The largest image a mesh may use as a texture, for every reader of images.
inline constexpr int64_t kMaxTextureSide = 65536;
inline constexpr int64_t kMaxTextureTexels = int64_t{1} << 30;
inline bool isTextureSize(int64_t width, int64_t height) {
  return width > 0 && height > 0 && width <= kMaxTextureSide && height <= kMaxTextureSide &&
         width * height <= kMaxTextureTexels;
}
// The bytes a texture of width x height texels takes with its pyramid
// (pipeline's Texture::bytes()): 3 floats a texel, each level half the one
// below (at least 1) down to 1 x 1; known from an image's header.
inline uint64_t textureBytes(int64_t width, int64_t height) {
  uint64_t texels = 0;
  for (;;) {
    texels += uint64_t(width) * uint64_t(height);
    if (width <= 1 && height <= 1) return texels * 3 * sizeof(float);
    width = width > 1 ? width / 2 : 1, height = height > 1 ? height / 2 : 1;
  }
}

// "an image of W x H texels takes N MiB with its pyramid": what a texture past its budget is,
// told from the image's header (the texture reader module's words and the glTF reader's).
inline std::string textureSizeWords(int64_t width, int64_t height) {
  return "an image of " + std::to_string(width) + " x " + std::to_string(height) +
         " texels takes " + mibText(textureBytes(width, height)) + " with its pyramid";
}

// The bytes the textures of a build may take with their pyramids (its share of --memory), and
// what they are for a refusal ("their 16 MiB of the 64 MiB --memory ..."; "": "N MiB").
struct TextureBudget {
  uint64_t bytes = UINT64_MAX;
  std::string words;
};
// The Error(Usage) of a texture past what the `used` bytes of textures before it left of the
// budget: "WHAT: SIZE_WORDS, after M MiB of textures before it, more than WORDS".
[[noreturn]] void throwTexturePastBudget(const std::string& what, const std::string& sizeWords,
                                         uint64_t used, const TextureBudget& budget);

// How texture coordinates outside [0, 1] are taken (MTL's -clamp, glTF's samplers).
enum class WrapMode : uint8_t { Repeat, Clamp, Mirror };

// A texture image a mesh names: read when the colours are computed, so a
// reader of the shape alone never opens it.
struct TextureRef {
  std::string path;   // as resolved against the file that names it
  std::string place;  // where it is named, for messages: "head.mtl:7"
  WrapMode wrapU = WrapMode::Repeat, wrapV = WrapMode::Repeat;
  // Texels the mesh's reader decoded itself (glTF's images, by tinygltf):
  // linear RGB floats, rows top first, width * height * 3; null: read `path`.
  std::shared_ptr<const std::vector<float>> decoded = {};
  int width = 0, height = 0;
};

struct SurfaceColour {
  // Whether the triangle has a colour at all (an OBJ face before any usemtl has none).
  bool coloured = false;
  // texture: an index into the stream's textures(), or -1.
  int32_t texture = -1;
  std::array<LinearRgb, 3> corner{};         // the colour (or the texture's factor) at each corner
  std::array<std::array<float, 2>, 3> uv{};  // texture coordinates at each corner, with a texture
  friend bool operator==(const SurfaceColour&, const SurfaceColour&) = default;
};

}  // namespace svodag
