#include "render/image_file.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "core/error.h"
#include "formats/file_io.h"

namespace svodag {

void writeImage(const Image& image, const std::string& path) {
  const std::filesystem::path target(path);
  std::string extension = target.extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return char(std::tolower(c)); });
  // Encoded in memory, then written by AtomicFileWriter: OpenImageIO's PNG writer let a full
  // disk pass (a preview cached as an empty file, served with 200), and says no errno.
  std::vector<unsigned char> encoded;
  OIIO::Filesystem::IOVecOutput memory(encoded);
  auto out = OIIO::ImageOutput::create(path, &memory);
  if (!out)
    throw Error(ErrorKind::Usage,
                path + ": cannot write images of this kind (" + OIIO::geterror() + ")");
  if (!out->supports("ioproxy"))
    throw Error(ErrorKind::Usage, path + ": cannot write images of this kind into memory");
  const size_t pixels = size_t(image.width) * size_t(image.height);
  bool ok;
  if (extension == ".exr") {
    OIIO::ImageSpec spec(image.width, image.height, 8, OIIO::TypeDesc::FLOAT);
    spec.channelnames = {"R", "G", "B", "A", "Z", "N.x", "N.y", "N.z"};
    spec.alpha_channel = 3;
    spec.z_channel = 4;
    std::vector<float> channels(pixels * 8);
    for (size_t p = 0; p < pixels; ++p) {
      float* c = &channels[p * 8];
      // OpenEXR's colour is premultiplied by alpha: the samples' colour
      // without the background they missed onto (0 where nothing was hit).
      for (size_t k = 0; k < 3; ++k)
        c[k] = image.rgb[p * 3 + k] - (1 - image.alpha[p]) * kBackground[k],
        c[5 + k] = image.normal[p * 3 + k];
      c[3] = image.alpha[p];
      c[4] = image.depth[p];
    }
    ok = out->open(path, spec) && out->write_image(OIIO::TypeDesc::FLOAT, channels.data());
  } else {
    const OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::UINT8);
    std::vector<uint8_t> rgb(pixels * 3);
    for (size_t i = 0; i < rgb.size(); ++i)
      rgb[i] = uint8_t(std::lround(std::clamp(image.rgb[i], 0.0f, 1.0f) * 255));
    ok = out->open(path, spec) && out->write_image(OIIO::TypeDesc::UINT8, rgb.data());
  }
  if (!ok || !out->close())
    throw Error(ErrorKind::Io, path + ": cannot write the image: " + out->geterror());
  // A full disk is an IoError of ENOSPC naming the file (and the CLI's disk-full line).
  AtomicFileWriter file(path);
  file.write(encoded.data(), encoded.size());
  file.commit();
}

}  // namespace svodag
