#pragma once
// The C interface of the texture reader module (libsvodag_texture_reader.so,
// texture_reader.cpp): OpenImageIO behind a dlopen'ed library, so that
// `svodag build` loads OpenImageIO only for a mesh with a texture
// (docs/colour.md, docs/memory.md). Plain C types: the two sides are built
// together but meet only through dlsym.
#include <cstddef>
#include <cstdint>

extern "C" {

struct SvodagTextureImage {
  int width;
  int height;
  int encodedSrgb;  // 1: the values are sRGB codes (8- and 16-bit files), 0: linear (float files)
  float*
      rgb;  // width * height * 3 values in [0, 1], rows top first; freed by svodag_free_texture_v1
};

// 0 on success; otherwise a message (at most errorSize bytes) in `error`:
// 2 when the image's texture would take more than maxBytes (textureBytes,
// surface_colour.h), told from its header before a texel is decoded (a
// small file can declare a huge picture), 1 for any other failure.
int svodag_read_texture_v2(const char* path, uint64_t maxBytes, SvodagTextureImage* image,
                           char* error, size_t errorSize);
void svodag_free_texture_v1(SvodagTextureImage* image);
}
