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

// The voxels around must lie near a plane: their spread across it at most
// this share of the next least (a half-space gives 0.3, a thin shell about
// 0; an edge or a rod, near 1, keeps its face normals).
constexpr double kMostSpreadAcross = 0.6;

constexpr int kReach = 2;  // the neighbourhood is 2 * kReach + 1 voxels wide
constexpr int kSide = 2 * kReach + 1;

// Integer Gaussian weights (sigma 1.5 voxels) by |i|, |j|, |k|, so that the
// sums are exact and a flat face's are symmetric to the bit.
const std::array<int64_t, (kReach + 1) * (kReach + 1) * (kReach + 1)>& planeWeights() {
  static const auto table = [] {
    std::array<int64_t, (kReach + 1) * (kReach + 1) * (kReach + 1)> w{};
    constexpr double kSigma = 1.5;
    for (int i = 0; i <= kReach; ++i)
      for (int j = 0; j <= kReach; ++j)
        for (int k = 0; k <= kReach; ++k)
          w[size_t((i * (kReach + 1) + j) * (kReach + 1) + k)] =
              std::lround(64 * std::exp(-(i * i + j * j + k * k) / (2 * kSigma * kSigma)));
    return w;
  }();
  return table;
}

// The eigenvalues (ascending) and unit eigenvectors of a symmetric 3x3
// matrix, by cyclic Jacobi rotations: a diagonal matrix is returned as it is,
// its axes exact.
void symmetricEigen(std::array<std::array<double, 3>, 3> m, std::array<double, 3>& values,
                    std::array<Vec3, 3>& vectors) {
  std::array<std::array<double, 3>, 3> v = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  for (int sweep = 0; sweep < 16; ++sweep) {
    const double off = std::abs(m[0][1]) + std::abs(m[0][2]) + std::abs(m[1][2]);
    if (off == 0) break;
    for (const auto& [p, q] : {std::pair{0, 1}, std::pair{0, 2}, std::pair{1, 2}}) {
      if (m[p][q] == 0) continue;
      const double theta = (m[q][q] - m[p][p]) / (2 * m[p][q]);
      const double t = (theta >= 0 ? 1 : -1) / (std::abs(theta) + std::sqrt(theta * theta + 1));
      const double c = 1 / std::sqrt(t * t + 1), s = t * c;
      for (int k = 0; k < 3; ++k) {  // m = J^T m J, v = v J
        const double mkp = m[k][p], mkq = m[k][q];
        m[k][p] = c * mkp - s * mkq, m[k][q] = s * mkp + c * mkq;
      }
      for (int k = 0; k < 3; ++k) {
        const double mpk = m[p][k], mqk = m[q][k];
        m[p][k] = c * mpk - s * mqk, m[q][k] = s * mpk + c * mqk;
      }
      m[p][q] = m[q][p] = 0;
      for (int k = 0; k < 3; ++k) {
        const double vkp = v[k][p], vkq = v[k][q];
        v[k][p] = c * vkp - s * vkq, v[k][q] = s * vkp + c * vkq;
      }
    }
  }
  std::array<int, 3> order = {0, 1, 2};
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return m[a][a] < m[b][b]; });
  for (size_t i = 0; i < 3; ++i) {
    const int c = order[i];
    values[i] = m[c][c];
    vectors[i] = {v[0][c], v[1][c], v[2][c]};
  }
}

// The corner of the 8x8x8 voxels from a multiple of 4 that hold the
// neighbourhood of voxel v.
std::array<int64_t, 3> blockCorner(const std::array<int64_t, 3>& v) {
  std::array<int64_t, 3> corner;
  for (size_t a = 0; a < 3; ++a) corner[a] = (v[a] - kReach) >> 2 << 2;
  return corner;
}

// The normal at v from the bricks of the block at blockCorner(v).
std::optional<Vec3> normalFrom(const BrickBlocks::Bricks& bricks,
                               const std::array<int64_t, 3>& corner,
                               const std::array<int64_t, 3>& v, const Vec3& towards) {
  if (!bricks) return std::nullopt;
  // The weighted moments of the set voxels' offsets, exact in integers.
  const auto& w = planeWeights();
  int64_t s0 = 0;
  std::array<int64_t, 3> s1{};
  std::array<std::array<int64_t, 3>, 3> s2{};
  for (int i = -kReach; i <= kReach; ++i)
    for (int j = -kReach; j <= kReach; ++j)
      for (int k = -kReach; k <= kReach; ++k) {
        const int64_t x = v[0] + i - corner[0], y = v[1] + j - corner[1], z = v[2] + k - corner[2];
        const uint64_t brick = (*bricks)[size_t(x >> 2 | (y >> 2) << 1 | (z >> 2) << 2)];
        const int group = int((x >> 1 & 1) | (y >> 1 & 1) << 1 | (z >> 1 & 1) << 2);
        const int voxel = int((x & 1) | (y & 1) << 1 | (z & 1) << 2);
        if (!(brick >> (8 * group + voxel) & 1)) continue;
        const int64_t weight =
            w[size_t((std::abs(i) * (kReach + 1) + std::abs(j)) * (kReach + 1) + std::abs(k))];
        const std::array<int64_t, 3> o = {i, j, k};
        s0 += weight;
        for (size_t a = 0; a < 3; ++a) {
          s1[a] += weight * o[a];
          for (size_t b = 0; b < 3; ++b) s2[a][b] += weight * o[a] * o[b];
        }
      }
  // Their covariance (times s0^2, exact), and the direction it is least in.
  std::array<std::array<double, 3>, 3> covariance;
  for (size_t a = 0; a < 3; ++a)
    for (size_t b = 0; b < 3; ++b) covariance[a][b] = double(s0 * s2[a][b] - s1[a] * s1[b]);
  std::array<double, 3> spread;
  std::array<Vec3, 3> axes;
  symmetricEigen(covariance, spread, axes);
  if (!(spread[1] > 0) || spread[0] > kMostSpreadAcross * spread[1]) return std::nullopt;
  Vec3 n = axes[0];
  if (dot(n, towards) < 0) n = scale(n, -1);
  return n;
}

}  // namespace

const BrickBlocks::Bricks& BrickBlocks::at(const Tracer& tracer,
                                           const std::array<int64_t, 3>& corner) {
  // floor(c / 4) & 3 on each axis (corners below 0 too: >> is arithmetic).
  const size_t place =
      size_t((corner[0] >> 2 & 3) | (corner[1] >> 2 & 3) << 2 | (corner[2] >> 2 & 3) << 4);
  Block& block = blocks_[place];
  if (!block.read || block.corner != corner) {
    block.bricks = tracer.bricksAt(corner);
    block.corner = corner, block.read = true;
  }
  return block.bricks;
}

std::optional<Vec3> occupancyNormal(const Tracer& tracer, const std::array<int64_t, 3>& v,
                                    const Vec3& towards) {
  const std::array<int64_t, 3> corner = blockCorner(v);
  return normalFrom(tracer.bricksAt(corner), corner, v, towards);
}

std::optional<Vec3> occupancyNormal(const Tracer& tracer, BrickBlocks& blocks,
                                    const std::array<int64_t, 3>& v, const Vec3& towards) {
  const std::array<int64_t, 3> corner = blockCorner(v);
  return normalFrom(blocks.at(tracer, corner), corner, v, towards);
}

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
  work.normal.resize(count), work.face.resize(count), work.from.resize(count),
      work.sunVisible.assign(count, 1.0);
  work.shadowFrom.clear(), work.shadowPixel.clear();
  for (size_t i = 0; i < count; ++i) {
    const RayHit& h = hits[i];
    if (!h.hit) continue;
    const size_t a = size_t(h.axis);
    Vec3 n{0, 0, 0};
    n[a] = h.normalSign != 0 ? double(h.normalSign) : (directions[i][a] > 0 ? -1.0 : 1.0);
    Vec3 at = add(camera_.eye, scale(directions[i], h.t));
    if (h.normalSign != 0) at[a] = double(h.voxel[a] + (h.normalSign > 0 ? h.cubeSize : 0));
    work.face[i] = n;
    work.from[i] = add(at, scale(n, kFaceOffset));
    // A smooth normal for a voxel entered through a face (not for a cone's
    // cube, nor from inside), on the side of the face and the eye together:
    // the face alone can be across the surface (a step of a staircase
    // entered from the side), the eye alone too (at the silhouette).
    if (fx_.normals == Normals::Smooth && h.normalSign != 0 && h.cubeSize == 1)
      if (const std::optional<Vec3> smooth =
              occupancyNormal(tracer_, work.blocks, h.voxel, sub(n, directions[i])))
        n = *smooth;
    work.normal[i] = n;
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
    shade(mine, work, x, y, hits[i], work.normal[i], work.face[i], work.from[i],
          work.sunVisible[i]);
  }
}

void Shader::shade(Counts& mine, Scratch& work, int x, int y, const RayHit& h, const Vec3& n,
                   const Vec3& face, const Vec3& from, double sunVisible) {
  // Each sample adds to the pixel; render() divides by their number.
  const size_t p = size_t(y) * size_t(width_) + size_t(x);
  float* rgb = &image_.rgb[p * 3];
  if (!h.hit) {
    for (size_t c = 0; c < 3; ++c) rgb[c] += kBackground[c];
    return;
  }
  const size_t a = size_t(h.axis);
  double skyVisible = 1;
  if (fx_.ao) {
    // Cosine-weighted directions over the hemisphere of the face, drawn
    // anew for each sample of the pixel.
    const size_t t1 = (a + 1) % 3, t2 = (a + 2) % 3;
    work.aoDirections.resize(size_t(fx_.ao->samples));
    for (int i = 0; i < fx_.ao->samples; ++i) {
      const uint64_t seed = (uint64_t(sample_) << 40 | uint64_t(p) << 12 | uint64_t(i)) * 2;
      const double r = std::sqrt(uniform(seed)), phi = 2 * M_PI * uniform(seed + 1);
      Vec3& d = work.aoDirections[size_t(i)];
      d = {0, 0, 0};
      d[a] = face[a] * std::sqrt(std::max(1e-12, 1 - r * r));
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
      std::array<double, 3> albedo = {0.86, 0.80, 0.70};
      if (fx_.colours)
        if (const std::optional<std::array<float, 3>> c = tracer_.colourAt(h))
          albedo = {(*c)[0], (*c)[1], (*c)[2]};
      colour = {albedo[0] * shade, albedo[1] * shade, albedo[2] * shade};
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
  for (size_t c = 0; c < 3; ++c) rgb[c] += float(std::clamp(colour[c], 0.0, 1.0));
  // Depth and normal of the nearest sample (the first of equals).
  const float depth = float(h.t * transform_.voxelSize);
  if (depth < image_.depth[p]) {
    image_.depth[p] = depth;
    for (size_t c = 0; c < 3; ++c) image_.normal[p * 3 + c] = float(n[c]);
  }
  image_.alpha[p] += 1;
}

}  // namespace svodag
