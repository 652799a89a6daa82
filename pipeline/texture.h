#pragma once
// Textures for the voxel colours (docs/colour.md): texels in linear light
// with a pyramid of 2x2 box-filtered levels, looked up bilinearly on any
// level so that a sample stands for the texels of the footprint it covers.
// Read through the texture reader module (formats/texture_reader.h),
// dlopen'ed on first use: a build without a texture never loads it.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/interrupter.h"
#include "formats/mesh/surface_colour.h"

namespace svodag {

class Texture {
 public:
  // Texels rows top first, linear light, 3 floats each.
  Texture(int width, int height, std::vector<float> rgb, WrapMode wrapU, WrapMode wrapV);
  // The texels and pyramid of `texels`, shared (not copied), under other wrap modes: one image
  // a mesh samples with several (glTF samplers) is held once.
  Texture(const Texture& texels, WrapMode wrapU, WrapMode wrapV);

  int width() const { return (*levels_)[0].width; }
  int height() const { return (*levels_)[0].height; }
  int levelCount() const { return int(levels_->size()); }

  // The colour at (u, v) (v up: v = 1 is the image's top row) on `level`
  // (0 = the texels; fractional levels blend the two nearest).
  LinearRgb sample(double u, double v, double level) const;
  // Bytes held, all levels (shared ones too).
  uint64_t bytes() const;
  // Whether `other` holds these very texels (the constructor that shares them).
  bool sharesTexelsWith(const Texture& other) const { return levels_ == other.levels_; }

 private:
  struct Level {
    int width, height;
    std::vector<float> rgb;
  };
  LinearRgb bilinear(const Level& level, double u, double v) const;
  std::shared_ptr<const std::vector<Level>> levels_;
  WrapMode wrapU_, wrapV_;
};

// The module's path: libsvodag_texture_reader.so in the folder of the running executable, or
// in ../lib from it (bin/ and lib/ of an install) when it is not there.
std::string defaultTextureReaderPath();

// Reads every texture (Error Input naming the texture's place - the .mtl
// line - and the file when one cannot be read; Error Usage when the module
// cannot be loaded from `readerPath`). Each file is opened by
// openSideFile (confined under `sideFilesUnder` unless it is empty) and read
// through that descriptor: the scan's check of a texture does not hold for
// the tiles, which read it later. Their Texture::bytes() stay within
// budget.bytes (TextureBudget, surface_colour.h): an image that would pass
// it is refused (throwTexturePastBudget) from its header, before it is
// decoded; one a mesh's reader decoded (glTF's) before it is copied. `stop`
// interrupted while an image is decoded (SIGTERM, Ctrl-C) ends the reader
// process and throws Error Cancelled naming the texture.
std::vector<Texture> readTextures(const std::vector<TextureRef>& refs,
                                  const std::string& readerPath = defaultTextureReaderPath(),
                                  const std::string& sideFilesUnder = "",
                                  const TextureBudget& budget = {},
                                  const Interrupter& stop = Interrupter::never());

}  // namespace svodag
