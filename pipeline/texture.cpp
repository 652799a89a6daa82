#include "pipeline/texture.h"

#include <dlfcn.h>
#include <limits.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>

#include "core/cpu_features.h"
#include "core/error.h"
#include "formats/mesh/side_files.h"
#include "formats/texture_reader.h"

namespace svodag {

Texture::Texture(int width, int height, std::vector<float> rgb, WrapMode wrapU, WrapMode wrapV)
    : wrapU_(wrapU), wrapV_(wrapV) {
  auto levels = std::make_shared<std::vector<Level>>();
  levels->push_back({width, height, std::move(rgb)});
  // Each level the mean of 2x2 texels of the one below (a last odd row or column counts twice).
  while (levels->back().width > 1 || levels->back().height > 1) {
    const Level& below = levels->back();
    Level up{std::max(1, below.width / 2), std::max(1, below.height / 2), {}};
    up.rgb.resize(size_t(up.width) * size_t(up.height) * 3);
    for (int y = 0; y < up.height; ++y)
      for (int x = 0; x < up.width; ++x)
        for (int k = 0; k < 3; ++k) {
          float sum = 0;
          for (int dy = 0; dy < 2; ++dy)
            for (int dx = 0; dx < 2; ++dx) {
              const int sx = std::min(below.width - 1, 2 * x + dx),
                        sy = std::min(below.height - 1, 2 * y + dy);
              sum += below.rgb[(size_t(sy) * size_t(below.width) + size_t(sx)) * 3 + size_t(k)];
            }
          up.rgb[(size_t(y) * size_t(up.width) + size_t(x)) * 3 + size_t(k)] = sum / 4;
        }
    levels->push_back(std::move(up));
  }
  levels_ = std::move(levels);
}

Texture::Texture(const Texture& texels, WrapMode wrapU, WrapMode wrapV)
    : levels_(texels.levels_), wrapU_(wrapU), wrapV_(wrapV) {}

uint64_t Texture::bytes() const {
  uint64_t total = 0;
  for (const Level& level : *levels_) total += level.rgb.size() * sizeof(float);
  return total;
}

namespace {

// The texel index of coordinate t (in texels, centres at i + 1/2) under a wrap mode.
[[gnu::always_inline]] inline int wrapTexel(int64_t i, int size, WrapMode mode) {
  if (i >= 0 && i < size) return int(i);  // what every mode gives inside, without a division
  switch (mode) {
    case WrapMode::Clamp:
      return int(std::clamp<int64_t>(i, 0, size - 1));
    case WrapMode::Mirror: {
      const int64_t period = 2 * int64_t(size), m = ((i % period) + period) % period;
      return int(m < size ? m : period - 1 - m);
    }
    case WrapMode::Repeat:
      break;
  }
  return int(((i % size) + size) % size);
}

}  // namespace

// Inlined into sample (and so built for its targets).
[[gnu::always_inline]] inline LinearRgb Texture::bilinear(const Level& level, double u,
                                                          double v) const {
  // Far coordinates are reduced first: the texel arithmetic stays exact in int64.
  auto reduce = [](double t, WrapMode mode) {
    if (mode == WrapMode::Clamp) return std::clamp(t, -1.0, 2.0);
    return t - 2 * std::floor(t / 2);  // the period of Repeat and Mirror divides 2
  };
  const double x = reduce(u, wrapU_) * level.width - 0.5,
               y = (1 - reduce(v, wrapV_)) * level.height - 0.5;
  const double fx = std::floor(x), fy = std::floor(y);
  const double ax = x - fx, ay = y - fy;
  const int x0 = wrapTexel(int64_t(fx), level.width, wrapU_),
            x1 = wrapTexel(int64_t(fx) + 1, level.width, wrapU_);
  const int y0 = wrapTexel(int64_t(fy), level.height, wrapV_),
            y1 = wrapTexel(int64_t(fy) + 1, level.height, wrapV_);
  auto at = [&](int tx, int ty, int k) {
    return double(level.rgb[(size_t(ty) * size_t(level.width) + size_t(tx)) * 3 + size_t(k)]);
  };
  LinearRgb out;
  for (int k = 0; k < 3; ++k)
    out[size_t(k)] = float((1 - ay) * ((1 - ax) * at(x0, y0, k) + ax * at(x1, y0, k)) +
                           ay * ((1 - ax) * at(x0, y1, k) + ax * at(x1, y1, k)));
  return out;
}

// Two builds (core/cpu_features.h): x86-64-v2 rounds floor in one
// instruction where the baseline calls libm; every number is the baseline's.
SVODAG_BUILT_FOR_X86_64_V2 LinearRgb Texture::sample(double u, double v, double level) const {
  const std::vector<Level>& levels = *levels_;
  level = std::clamp(level, 0.0, double(levels.size() - 1));
  const int lo = int(std::floor(level));
  const double t = level - lo;
  const LinearRgb a = bilinear(levels[size_t(lo)], u, v);
  if (t == 0 || lo + 1 >= int(levels.size())) return a;
  const LinearRgb b = bilinear(levels[size_t(lo) + 1], u, v);
  return {float((1 - t) * a[0] + t * b[0]), float((1 - t) * a[1] + t * b[1]),
          float((1 - t) * a[2] + t * b[2])};
}

std::string defaultTextureReaderPath() {
  char self[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", self, sizeof self - 1);
  const std::string name = "libsvodag_texture_reader.so";
  if (n <= 0) return name;
  self[n] = 0;
  return (std::filesystem::path(self).parent_path() / name).string();
}

namespace {

struct ReaderModule {
  decltype(&svodag_read_texture_v2) read = nullptr;
  decltype(&svodag_free_texture_v1) free = nullptr;
};

// Loaded once per path and kept: OpenImageIO's libraries do not unload cleanly.
ReaderModule loadReader(const std::string& path) {
  static std::mutex mutex;
  std::lock_guard lock(mutex);
  void* handle = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!handle)
    throw Error(ErrorKind::Usage, path + ": cannot load the texture reader (" +
                                      std::string(::dlerror()) +
                                      "); `ninja -C build svodag` builds it beside svodag");
  ReaderModule m;
  m.read = reinterpret_cast<decltype(m.read)>(::dlsym(handle, "svodag_read_texture_v2"));
  m.free = reinterpret_cast<decltype(m.free)>(::dlsym(handle, "svodag_free_texture_v1"));
  if (!m.read || !m.free)
    throw Error(ErrorKind::Usage, path + ": not a svodag texture reader (a function is missing)");
  return m;
}

}  // namespace

std::vector<Texture> readTextures(const std::vector<TextureRef>& refs,
                                  const std::string& readerPath, const std::string& sideFilesUnder,
                                  const TextureBudget& budget) {
  std::vector<Texture> textures;
  const bool needsReader =
      std::any_of(refs.begin(), refs.end(), [](const TextureRef& r) { return !r.decoded; });
  const ReaderModule reader = needsReader ? loadReader(readerPath) : ReaderModule{};
  uint64_t used = 0;  // Texture::bytes() of those read
  // The texture made first from each image (its decoded texels, or its file): later refs of it
  // share its texels under their own wrap modes, charged nothing more.
  std::map<const void*, size_t> ofDecoded;
  std::map<std::string, size_t> ofFile;
  for (const TextureRef& ref : refs) {
    const auto made = ref.decoded ? ofDecoded.find(ref.decoded.get()) : ofDecoded.end();
    const auto read = ref.decoded ? ofFile.end() : ofFile.find(ref.path);
    if (made != ofDecoded.end() || read != ofFile.end()) {
      const Texture& first = textures[made != ofDecoded.end() ? made->second : read->second];
      textures.emplace_back(first, ref.wrapU, ref.wrapV);
      continue;
    }
    if (ref.decoded)
      ofDecoded.emplace(ref.decoded.get(), textures.size());
    else
      ofFile.emplace(ref.path, textures.size());
    if (ref.decoded) {
      if (textureBytes(ref.width, ref.height) > budget.bytes - std::min(used, budget.bytes))
        throwTexturePastBudget(ref.place + ": texture " + ref.path,
                               textureSizeWords(ref.width, ref.height), used, budget);
      textures.emplace_back(ref.width, ref.height, *ref.decoded, ref.wrapU, ref.wrapV);
      used += textures.back().bytes();
      continue;
    }
    SvodagTextureImage image{};
    char error[512] = {};
    const int fd = openSideFile(ref.path, sideFilesUnder, ref.place + ": texture");
    const std::string opened = "/proc/self/fd/" + std::to_string(fd);
    // What is left of the budget, checked from the file's header before its texels are decoded.
    const uint64_t left = budget.bytes - std::min(used, budget.bytes);
    const int failed = reader.read(opened.c_str(), left, &image, error, sizeof error);
    ::close(fd);
    if (failed == 2)
      throwTexturePastBudget(ref.place + ": texture " + ref.path, error, used, budget);
    if (failed != 0) {
      // OpenImageIO's messages may name the file it was given: the descriptor's /proc path.
      std::string reason = error;
      for (size_t at = reason.find(opened); at != std::string::npos;
           at = reason.find(opened, at + ref.path.size()))
        reason.replace(at, opened.size(), ref.path);
      throw Error(ErrorKind::Input, ref.place + ": texture " + ref.path + ": " + reason);
    }
    std::vector<float> rgb(image.rgb, image.rgb + size_t(image.width) * size_t(image.height) * 3);
    reader.free(&image);
    if (image.encodedSrgb)
      for (float& c : rgb) c = srgbToLinear(c);
    textures.emplace_back(image.width, image.height, std::move(rgb), ref.wrapU, ref.wrapV);
    used += textures.back().bytes();
  }
  return textures;
}

}  // namespace svodag
