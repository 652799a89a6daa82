#include "render/image_file.h"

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
  const std::string temporary =
      (target.parent_path() /
       ("." + target.stem().string() + temporarySuffix() + target.extension().string()))
          .string();
  auto out = OIIO::ImageOutput::create(path);
  if (!out)
    throw Error(ErrorKind::Usage,
                path + ": cannot write images of this kind (" + OIIO::geterror() + ")");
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
    ok = out->open(temporary, spec) && out->write_image(OIIO::TypeDesc::FLOAT, channels.data());
  } else {
    const OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::UINT8);
    std::vector<uint8_t> rgb(pixels * 3);
    for (size_t i = 0; i < rgb.size(); ++i)
      rgb[i] = uint8_t(std::lround(std::clamp(image.rgb[i], 0.0f, 1.0f) * 255));
    ok = out->open(temporary, spec) && out->write_image(OIIO::TypeDesc::UINT8, rgb.data());
  }
  if (!ok || !out->close()) {
    const std::string why = out->geterror();
    std::error_code ignored;
    std::filesystem::remove(temporary, ignored);
    throw Error(ErrorKind::Io, path + ": cannot write the image: " + why);
  }
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error) {
    std::error_code ignored;
    std::filesystem::remove(temporary, ignored);
    throwIoError(path, "cannot rename the image into place", error);
  }
}

}  // namespace svodag
