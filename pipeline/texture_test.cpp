// Textures read through the module under hostile images: values that are no
// colour are the image's fault, named with the texel.
#include <gtest/gtest.h>
#include <unistd.h>

#include <OpenImageIO/imageio.h>
#include <cmath>
#include <filesystem>

#include "core/error.h"
#include "pipeline/texture.h"

namespace svodag {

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
    auto out = OIIO::ImageOutput::create(exr);
    ASSERT_TRUE(out && out->open(exr, OIIO::ImageSpec(2, 2, 3, OIIO::TypeDesc::FLOAT)) &&
                out->write_image(OIIO::TypeDesc::FLOAT, texels) && out->close());
    try {
      readTextures({TextureRef{exr, "m.mtl:4"}}, SVODAG_TEXTURE_READER);
      ADD_FAILURE() << "no error";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Input);
      EXPECT_EQ(std::string(e.what()),
                "m.mtl:4: texture " + exr + ": texel (0, 1) is NaN or infinite");
    }
  }
  std::filesystem::remove_all(dir);
}

}  // namespace svodag
