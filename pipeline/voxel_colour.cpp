#include "pipeline/voxel_colour.h"

#include <algorithm>
#include <bit>
#include <cmath>

#include "core/error.h"

namespace svodag {

namespace {

// Texture samples per edge of a piece's triangle at most: beyond, a coarser
// level of the texture stands for the texels between the samples.
constexpr int kMaxSamplesPerEdge = 16;

}  // namespace

TriangleColour::TriangleColour(const Vec3 v[3], const SurfaceColour& colour,
                               const std::vector<Texture>& textures)
    : v0_(v[0]), e1_(sub(v[1], v[0])), e2_(sub(v[2], v[0])), colour_(colour) {
  if (colour.texture >= 0 && size_t(colour.texture) < textures.size())
    texture_ = &textures[size_t(colour.texture)];
  // Barycentrics in the projection where the triangle is largest.
  const Vec3 n = cross(e1_, e2_);
  const int c = std::abs(n[0]) >= std::abs(n[1]) && std::abs(n[0]) >= std::abs(n[2]) ? 0
                : std::abs(n[1]) >= std::abs(n[2])                                   ? 1
                                                                                     : 2;
  u_ = (c + 1) % 3, w_ = (c + 2) % 3;
  det_ = e1_[u_] * e2_[w_] - e1_[w_] * e2_[u_];
}

std::array<double, 3> TriangleColour::barycentric(const Vec3& x) const {
  if (det_ == 0) return {1.0 / 3, 1.0 / 3, 1.0 / 3};
  const double du = x[u_] - v0_[u_], dw = x[w_] - v0_[w_];
  const double b1 = std::clamp((du * e2_[w_] - dw * e2_[u_]) / det_, 0.0, 1.0);
  const double b2 = std::clamp((e1_[u_] * dw - e1_[w_] * du) / det_, 0.0, 1.0 - b1);
  return {1 - b1 - b2, b1, b2};
}

LinearRgb TriangleColour::at(const Vec3& x, double level) const {
  const std::array<double, 3> b = barycentric(x);
  LinearRgb c{};
  for (int k = 0; k < 3; ++k)
    c[size_t(k)] = float(b[0] * colour_.corner[0][size_t(k)] + b[1] * colour_.corner[1][size_t(k)] +
                         b[2] * colour_.corner[2][size_t(k)]);
  if (!texture_) return c;
  const double u = b[0] * colour_.uv[0][0] + b[1] * colour_.uv[1][0] + b[2] * colour_.uv[2][0];
  const double v = b[0] * colour_.uv[0][1] + b[1] * colour_.uv[1][1] + b[2] * colour_.uv[2][1];
  const LinearRgb t = texture_->sample(u, v, level);
  return {c[0] * t[0], c[1] * t[1], c[2] * t[2]};
}

void TriangleColour::integrateTriangle(const Vec3& p0, const Vec3& p1, const Vec3& p2, double area,
                                       std::array<double, 3>& integral) const {
  if (!texture_) {
    // The colour is linear over the triangle: exact at the centroid.
    const LinearRgb c = at(scale(add(add(p0, p1), p2), 1.0 / 3), 0);
    for (int k = 0; k < 3; ++k) integral[size_t(k)] += area * c[size_t(k)];
    return;
  }
  // Its longest edge in texels sets the samples (n per edge, n^2 in all) and
  // the level, whose texels are about as far apart as the samples.
  auto texels = [&](const Vec3& a, const Vec3& b) {
    const std::array<double, 3> ba = barycentric(a), bb = barycentric(b);
    double du = 0, dv = 0;
    for (int k = 0; k < 3; ++k)
      du += (ba[size_t(k)] - bb[size_t(k)]) * colour_.uv[size_t(k)][0],
          dv += (ba[size_t(k)] - bb[size_t(k)]) * colour_.uv[size_t(k)][1];
    return std::hypot(du * texture_->width(), dv * texture_->height());
  };
  const double longest = std::max({texels(p0, p1), texels(p1, p2), texels(p2, p0)});
  const int n = int(std::clamp(std::ceil(longest), 1.0, double(kMaxSamplesPerEdge)));
  const double level = std::max(0.0, std::log2(longest / n));
  // The centroids of the n^2 equal triangles of the barycentric grid.
  const Vec3 a = scale(sub(p1, p0), 1.0 / n), b = scale(sub(p2, p0), 1.0 / n);
  std::array<double, 3> sum{};
  for (int i = 0; i < n; ++i)
    for (int j = 0; i + j < n; ++j)
      for (int up = 0; up < (i + j + 1 < n ? 2 : 1); ++up) {
        const double ci = i + (up ? 2.0 / 3 : 1.0 / 3), cj = j + (up ? 2.0 / 3 : 1.0 / 3);
        const LinearRgb c = at(add(p0, add(scale(a, ci), scale(b, cj))), level);
        for (int k = 0; k < 3; ++k) sum[size_t(k)] += c[size_t(k)];
      }
  for (int k = 0; k < 3; ++k) integral[size_t(k)] += area * sum[size_t(k)] / double(n * n);
}

void TriangleColour::integrate(const Vec3* p, int count, double& area,
                               std::array<double, 3>& integral) const {
  area = 0;
  integral = {0, 0, 0};
  for (int i = 1; i + 1 < count; ++i) {
    const double a = 0.5 * length(cross(sub(p[i], p[0]), sub(p[i + 1], p[0])));
    if (!(a > 0)) continue;
    area += a;
    integrateTriangle(p[0], p[i], p[i + 1], a, integral);
  }
  if (area > 0 || count == 0) return;
  Vec3 mean{0, 0, 0};
  for (int i = 0; i < count; ++i) mean = add(mean, p[i]);
  const LinearRgb c = at(scale(mean, 1.0 / count), 0);
  integral = {c[0], c[1], c[2]};
}

ColourSums::ColourSums(int depth) : depth_(depth) {
  const int keyBits = 3 * std::clamp(depth, 0, kMaxDepth);
  const int bucketBits = std::min(kMaxBucketBits, keyBits);
  bucketShift_ = keyBits - bucketBits;
  bucketCount_ = size_t{1} << bucketBits;
}

void ColourSums::allocate() {
  cache_.resize(kCacheLines);
  buckets_.resize(bucketCount_);
}

uint64_t ColourSums::bytes() const {
  uint64_t total = cache_.capacity() * sizeof(Line);
  for (const std::vector<ColourSum>& bucket : buckets_)
    total += bucket.capacity() * sizeof(ColourSum);
  return total;
}

void ColourSums::evict(const Line& line) {
  const uint64_t base = line.brick << 6;
  for (uint64_t mask = line.mask; mask != 0; mask &= mask - 1) {
    const int bit = std::countr_zero(mask);
    const Slot& slot = line.slots[bit];
    ColourSum s;
    s.key = base | uint64_t(bit);
    s.weight = slot.weight;
    for (int k = 0; k < 3; ++k) s.rgb[k] = slot.rgb[k];
    buckets_[s.key >> bucketShift_].push_back(s);
  }
  logged_ += size_t(std::popcount(line.mask));
  // The same voxel evicted many times (a fine mesh): keep about twice the voxels.
  if (logged_ >= nextCompaction_) {
    compact();
    nextCompaction_ = std::max(nextCompaction_, 2 * logged_);
  }
}

void ColourSums::flushCache() {
  for (Line& line : cache_)
    if (line.mask != 0) {
      evict(line);
      line.mask = 0;
    }
}

namespace {

// Sorts sums by key and adds up those of one key.
void reduce(std::vector<ColourSum>& sums) {
  std::sort(sums.begin(), sums.end(),
            [](const ColourSum& a, const ColourSum& b) { return a.key < b.key; });
  size_t out = 0;
  for (size_t i = 0; i < sums.size(); ++i) {
    if (out > 0 && sums[out - 1].key == sums[i].key) {
      ColourSum& into = sums[out - 1];
      into.weight += sums[i].weight;
      for (int k = 0; k < 3; ++k) into.rgb[k] += sums[i].rgb[k];
    } else {
      sums[out++] = sums[i];
    }
  }
  sums.resize(out);
}

}  // namespace

void ColourSums::compact() {
  logged_ = 0;
  for (std::vector<ColourSum>& bucket : buckets_) {
    reduce(bucket);
    logged_ += bucket.size();
  }
}

std::vector<ColourSum> ColourSums::takeSorted() { return takeSortedUnion({this}); }

std::vector<ColourSum> ColourSums::takeSortedUnion(std::vector<ColourSums*> parts) {
  if (parts.empty()) return {};
  size_t total = 0;
  for (ColourSums* part : parts) {
    if (part->depth_ != parts.front()->depth_)
      throw Error(ErrorKind::Internal, "colour sums of different depths");
    part->flushCache();
    total += part->logged_;
  }
  std::vector<ColourSum> all;
  all.reserve(total);
  std::vector<ColourSum> bucket;
  for (size_t b = 0; b < parts.front()->bucketCount_; ++b) {
    bucket.clear();
    for (ColourSums* part : parts) {
      if (part->buckets_.empty()) continue;  // never added to
      std::vector<ColourSum>& from = part->buckets_[b];
      bucket.insert(bucket.end(), from.begin(), from.end());
      from = {};
    }
    reduce(bucket);
    all.insert(all.end(), bucket.begin(), bucket.end());
  }
  for (ColourSums* part : parts) *part = ColourSums(part->depth_);
  return all;
}

std::array<uint16_t, 3> meanColour(const ColourSum& sum) {
  std::array<uint16_t, 3> out{};
  for (int k = 0; k < 3; ++k) out[size_t(k)] = uint16_t((sum.rgb[k] + sum.weight / 2) / sum.weight);
  return out;
}

uint64_t colourSumsDigest(const std::vector<ColourSum>& sums) {
  uint64_t h = 0xcbf29ce484222325ULL;
  auto mix = [&h](uint64_t word) {
    for (int i = 0; i < 8; ++i) h = (h ^ ((word >> (8 * i)) & 0xff)) * 0x100000001b3ULL;
  };
  for (const ColourSum& s : sums) {
    mix(s.key);
    mix(s.weight);
    for (uint64_t c : s.rgb) mix(c);
  }
  return h;
}

WholeColouredMesh readWholeColouredMesh(const std::string& path) {
  ReadOptions options;
  options.colour = true;
  auto stream = openTriangleStream(path, options);
  WholeColouredMesh mesh;
  std::vector<Triangle> part;
  while (stream->next(part, 4096) > 0) {
    if (!stream->colours()) throw Error(ErrorKind::Usage, path + ": the mesh has no colour");
    mesh.triangles.insert(mesh.triangles.end(), part.begin(), part.end());
    mesh.colours.insert(mesh.colours.end(), stream->colours()->begin(), stream->colours()->end());
  }
  if (mesh.triangles.empty()) throw Error(ErrorKind::Usage, path + ": no triangles");
  mesh.bounds = {{INFINITY, INFINITY, INFINITY}, {-INFINITY, -INFINITY, -INFINITY}};
  for (const Triangle& t : mesh.triangles)
    for (const Point3& p : t.v)
      for (int a = 0; a < 3; ++a)
        mesh.bounds.min[a] = std::min(mesh.bounds.min[a], p[a]),
        mesh.bounds.max[a] = std::max(mesh.bounds.max[a], p[a]);
  mesh.textures = stream->textures();
  return mesh;
}

}  // namespace svodag
