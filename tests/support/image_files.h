#pragma once
// Image files for the texture tests, written through OpenImageIO (the format
// from the name's extension): the one way a test makes a texture file.
#include <OpenImageIO/imageio.h>

#include <string>

namespace svodag::testing {

// Writes `texels` (spec.format values, rows top first) as the image `path`; false on failure.
inline bool writeImage(const std::string& path, const OIIO::ImageSpec& spec, const void* texels) {
  auto out = OIIO::ImageOutput::create(path);
  return out && out->open(path, spec) && out->write_image(spec.format, texels) && out->close();
}

// An 8-bit image of `channels` channels.
inline bool writeImage8(const std::string& path, int width, int height, int channels,
                        const void* texels) {
  return writeImage(path, OIIO::ImageSpec(width, height, channels, OIIO::TypeDesc::UINT8), texels);
}

}  // namespace svodag::testing
