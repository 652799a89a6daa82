#include "render/shading.h"

#include <algorithm>
#include <cmath>
#include <tuple>

namespace svodag {

namespace {

// A hash of (pixel, sample) to [0, 1): the same picture on any number of
// threads.
double uniform(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  x ^= x >> 31;
  return double(x >> 11) * 0x1.0p-53;
}

// Secondary rays leave the face a little above it, so they do not hit the
// voxel they start from.
constexpr double kFaceOffset = 1e-4;

}  // namespace

Shader::Shader(const Tracer& tracer, const WorldTransform& transform, const Scene& scene,
               const CameraRays& camera, const Box& box, int threads, Image& image)
    : tracer_(tracer),
      transform_(transform),
      fx_(scene.effects),
      camera_(camera),
      width_(scene.width),
      image_(image),
      light_(normalize(scene.effects.light)),
      counts_(size_t(threads)),
      scratch_(size_t(threads)) {
  // Depth shading spans the occupied box as seen from the eye.
  std::tie(nearT_, farT_) = distancesTo(box, camera.eye);
  farT_ = std::max(nearT_ + 1, farT_);
}

void Shader::beam(int worker, int x0, int y0, int x1, int y1, std::span<const Vec3> directions,
                  std::span<const RayHit> hits) {
  Counts& mine = counts_[size_t(worker)];
  Scratch& work = scratch_[size_t(worker)];
  const size_t count = hits.size();
  // Each hit's face normal, and the point its secondary rays leave from:
  // the hit point, exactly on the face it entered, a little above it.
  work.normal.resize(count), work.from.resize(count), work.sunVisible.assign(count, 1.0);
  work.shadowFrom.clear(), work.shadowPixel.clear();
  for (size_t i = 0; i < count; ++i) {
    const RayHit& h = hits[i];
    if (!h.hit) continue;
    const size_t a = size_t(h.axis);
    Vec3 n{0, 0, 0};
    n[a] = h.normalSign != 0 ? double(h.normalSign) : (directions[i][a] > 0 ? -1.0 : 1.0);
    Vec3 at = add(camera_.eye, scale(directions[i], h.t));
    if (h.normalSign != 0) at[a] = double(h.voxel[a] + (h.normalSign > 0 ? h.cubeSize : 0));
    work.normal[i] = n;
    work.from[i] = add(at, scale(n, kFaceOffset));
    if (fx_.shadowSun && dot(n, light_) > 0)
      work.shadowFrom.push_back(work.from[i]), work.shadowPixel.push_back(i);
  }
  if (!work.shadowFrom.empty()) {
    work.shadowHits.resize(work.shadowFrom.size());
    tracer_.traceMany(RayBatch(work.shadowFrom, std::span(&light_, 1)), kNoLimit, 0, 0,
                      work.shadowHits);
    for (size_t k = 0; k < work.shadowHits.size(); ++k) {
      mine.steps += work.shadowHits[k].steps;
      if (work.shadowHits[k].hit) work.sunVisible[work.shadowPixel[k]] = 0;
    }
    mine.shadowRays += work.shadowHits.size();
  }
  const int bw = x1 - x0;
  for (size_t i = 0; i < count; ++i) {
    const int x = x0 + int(i) % bw, y = y0 + int(i) / bw;
    shade(mine, work, x, y, hits[i], work.normal[i], work.from[i], work.sunVisible[i]);
  }
}

void Shader::shade(Counts& mine, Scratch& work, int x, int y, const RayHit& h, const Vec3& n,
                   const Vec3& from, double sunVisible) {
  const size_t p = size_t(y) * size_t(width_) + size_t(x);
  float* rgb = &image_.rgb[p * 3];
  if (!h.hit) {
    rgb[0] = 0.11f, rgb[1] = 0.118f, rgb[2] = 0.141f;
    return;
  }
  const size_t a = size_t(h.axis);
  double skyVisible = 1;
  if (fx_.ao) {
    // Cosine-weighted directions over the hemisphere of the face.
    const size_t t1 = (a + 1) % 3, t2 = (a + 2) % 3;
    work.aoDirections.resize(size_t(fx_.ao->samples));
    for (int i = 0; i < fx_.ao->samples; ++i) {
      const uint64_t seed = (uint64_t(p) << 12 | uint64_t(i)) * 2;
      const double r = std::sqrt(uniform(seed)), phi = 2 * M_PI * uniform(seed + 1);
      Vec3& d = work.aoDirections[size_t(i)];
      d = {0, 0, 0};
      d[a] = n[a] * std::sqrt(std::max(1e-12, 1 - r * r));
      d[t1] = r * std::cos(phi), d[t2] = r * std::sin(phi);
    }
    work.aoHits.resize(work.aoDirections.size());
    tracer_.traceMany(RayBatch(std::span(&from, 1), work.aoDirections), fx_.ao->radiusVoxels, 0, 0,
                      work.aoHits);
    int occluded = 0;
    for (const RayHit& o : work.aoHits) mine.steps += o.steps, occluded += o.hit;
    mine.aoRays += uint64_t(fx_.ao->samples);
    skyVisible = 1 - double(occluded) / fx_.ao->samples;
  }
  Vec3 colour;
  switch (fx_.shading) {
    case Shading::Lambert: {
      const double direct = std::max(0.0, dot(n, light_)) * sunVisible;
      const double shade = 0.22 * skyVisible + 0.78 * direct;
      colour = {0.86 * shade, 0.80 * shade, 0.70 * shade};
      break;
    }
    case Shading::Normal:
      colour = scale(add(n, {1, 1, 1}), 0.5 * skyVisible * (0.5 + 0.5 * sunVisible));
      break;
    case Shading::Depth: {
      const double g = std::clamp(1 - (h.t - nearT_) / (farT_ - nearT_), 0.0, 1.0) * skyVisible *
                       (0.5 + 0.5 * sunVisible);
      colour = {g, g, g};
      break;
    }
  }
  for (size_t c = 0; c < 3; ++c) rgb[c] = float(std::clamp(colour[c], 0.0, 1.0));
  image_.depth[p] = float(h.t * transform_.voxelSize);
  for (size_t c = 0; c < 3; ++c) image_.normal[p * 3 + c] = float(n[c]);
  image_.alpha[p] = 1;
}

}  // namespace svodag
