#include "render/render.h"

#include <unistd.h>

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <thread>

#include "core/error.h"
#include "render/trace.h"

namespace svodag {

namespace {

using Vec = std::array<double, 3>;

Vec sub(const Vec& a, const Vec& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec add(const Vec& a, const Vec& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
Vec scale(const Vec& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
double dot(const Vec& a, const Vec& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec cross(const Vec& a, const Vec& b) { return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]}; }
Vec normalize(const Vec& a) { return scale(a, 1.0 / std::sqrt(dot(a, a))); }

// The box of the occupied cubes a few levels down (coarse, never too small).
void occupied(const DagView& dag, int level, uint32_t ref, const std::array<int64_t, 3>& corner, int64_t size, int stopLevel,
              Vec& lo, Vec& hi) {
  if (level == stopLevel || level == dag.depth - 2) {
    for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], double(corner[a])), hi[a] = std::max(hi[a], double(corner[a] + size));
    return;
  }
  const auto words = dag.interior[size_t(level)];
  const uint32_t mask = childMaskOf(words[ref]);
  int k = 0;
  for (int octant = 0; octant < 8; ++octant) {
    if (!(mask >> octant & 1)) continue;
    const std::array<int64_t, 3> c = {corner[0] + (octant & 1) * size / 2, corner[1] + (octant >> 1 & 1) * size / 2,
                                      corner[2] + (octant >> 2 & 1) * size / 2};
    occupied(dag, level + 1, words[ref + 1 + uint32_t(k++)], c, size / 2, stopLevel, lo, hi);
  }
}

}  // namespace

Image renderDag(const DagView& dag, const RenderOptions& options, RenderStats* stats) {
  if (options.width < 1 || options.height < 1 || options.width > 16384 || options.height > 16384)
    throw Error(ErrorKind::Usage, "render: image size " + std::to_string(options.width) + "x" + std::to_string(options.height) +
                                      " outside 1..16384");
  const auto start = std::chrono::steady_clock::now();
  Image image{options.width, options.height, std::vector<uint8_t>(size_t(options.width) * size_t(options.height) * 3)};
  // Frame the occupied box: a sphere around it fills the field of view.
  Vec lo = {INFINITY, INFINITY, INFINITY}, hi = {-INFINITY, -INFINITY, -INFINITY};
  if (!dag.interior.empty() && !dag.interior[0].empty())
    occupied(dag, 0, 0, {0, 0, 0}, int64_t{1} << dag.depth, std::min(dag.depth - 2, 6), lo, hi);
  else
    lo = {0, 0, 0}, hi = lo;
  const Vec centre = scale(add(lo, hi), 0.5);
  const double radius = 0.5 * std::sqrt(dot(sub(hi, lo), sub(hi, lo))) + 1;
  const double az = options.azimuthDegrees * M_PI / 180, el = options.elevationDegrees * M_PI / 180;
  const Vec toCamera = {std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az)};
  const double halfFov = options.fovDegrees * M_PI / 360;
  const Vec eye = add(centre, scale(toCamera, radius / std::sin(halfFov)));
  const Vec forward = scale(toCamera, -1);
  const Vec right = normalize(cross(forward, std::abs(forward[1]) > 0.999 ? Vec{0, 0, 1} : Vec{0, 1, 0}));
  const Vec up = cross(right, forward);
  const double aspect = double(options.width) / options.height, tanHalf = std::tan(halfFov);
  const Vec sun = normalize({0.3, 1.0, 0.5});
  const Vec sunDir = sun;

  std::atomic<int> nextRow{0};
  std::atomic<uint64_t> hits{0}, steps{0};
  auto work = [&] {
    uint64_t myHits = 0, mySteps = 0;
    for (int y; (y = nextRow.fetch_add(1)) < options.height;) {
      for (int x = 0; x < options.width; ++x) {
        const double u = (2 * (x + 0.5) / options.width - 1) * tanHalf * aspect;
        const double v = (1 - 2 * (y + 0.5) / options.height) * tanHalf;
        const Vec dir = normalize(add(forward, add(scale(right, u), scale(up, v))));
        const RayHit h = traceRay(dag, eye, dir);
        mySteps += h.steps;
        uint8_t* px = &image.rgb[(size_t(y) * size_t(options.width) + size_t(x)) * 3];
        if (!h.hit) {
          px[0] = 28, px[1] = 30, px[2] = 36;
          continue;
        }
        ++myHits;
        Vec n{0, 0, 0};
        n[size_t(h.axis)] = h.normalSign == 0 ? -dir[size_t(h.axis)] : double(h.normalSign);
        const double lambert = std::max(0.0, dot(n, sunDir));
        const double shade = 0.22 + 0.78 * lambert;
        const double base[3] = {0.86, 0.80, 0.70};
        for (int c = 0; c < 3; ++c) px[c] = uint8_t(std::clamp(255.0 * base[c] * shade, 0.0, 255.0));
      }
    }
    hits += myHits;
    steps += mySteps;
  };
  const int threads = options.threads > 0 ? options.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  std::vector<std::thread> pool;
  for (int i = 1; i < threads; ++i) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  if (stats) {
    stats->primaryRays = uint64_t(options.width) * uint64_t(options.height);
    stats->hits = hits;
    stats->steps = steps;
    stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  return image;
}

void writeImage(const Image& image, const std::string& path) {
  const std::filesystem::path target(path);
  const std::string temporary =
      (target.parent_path() / ("." + target.stem().string() + ".tmp-" + std::to_string(::getpid()) + target.extension().string())).string();
  auto out = OIIO::ImageOutput::create(path);
  if (!out) throw Error(ErrorKind::Usage, path + ": cannot write images of this kind (" + OIIO::geterror() + ")");
  const OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::UINT8);
  if (!out->open(temporary, spec) || !out->write_image(OIIO::TypeDesc::UINT8, image.rgb.data()) || !out->close()) {
    const std::string why = out->geterror();
    std::error_code ignored;
    std::filesystem::remove(temporary, ignored);
    throw Error(ErrorKind::Io, path + ": cannot write the image: " + why);
  }
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error) {
    std::filesystem::remove(temporary, error);
    throw Error(ErrorKind::Io, path + ": cannot rename the image into place");
  }
}

}  // namespace svodag
