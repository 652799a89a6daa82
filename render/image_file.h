#pragma once
// Images to files through OpenImageIO, in a target of its own
// (svodag::image): only the commands that write pictures load OpenImageIO
// and the libraries it brings (docs/memory.md).
#include <string>

#include "render/image.h"

namespace svodag {

// By the extension, through OpenImageIO: .exr gets float R, G, B, A, Z and
// N.x, N.y, N.z; other formats 8-bit RGB. Written to a temporary name and
// renamed, like every output.
void writeImage(const Image& image, const std::string& path);

}  // namespace svodag
