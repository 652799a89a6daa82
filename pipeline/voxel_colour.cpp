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

inline std::array<double, 3> TriangleColour::barycentric(const Vec3& x) const {
  if (det_ == 0) return {1.0 / 3, 1.0 / 3, 1.0 / 3};
  const double du = x[u_] - v0_[u_], dw = x[w_] - v0_[w_];
  const double b1 = std::clamp((du * e2_[w_] - dw * e2_[u_]) / det_, 0.0, 1.0);
  const double b2 = std::clamp((e1_[u_] * dw - e1_[w_] * du) / det_, 0.0, 1.0 - b1);
  return {1 - b1 - b2, b1, b2};
}

inline LinearRgb TriangleColour::colourAt(const std::array<double, 3>& b, double level) const {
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

LinearRgb TriangleColour::at(const Vec3& x, double level) const {
  return colourAt(barycentric(x), level);
}

inline std::array<double, 2> TriangleColour::texelsBetween(const std::array<double, 3>& ba,
                                                           const std::array<double, 3>& bb) const {
  double du = 0, dv = 0;
  for (int k = 0; k < 3; ++k)
    du += (ba[size_t(k)] - bb[size_t(k)]) * colour_.uv[size_t(k)][0],
        dv += (ba[size_t(k)] - bb[size_t(k)]) * colour_.uv[size_t(k)][1];
  return {du * texture_->width(), dv * texture_->height()};
}

namespace {

// max(hypot(e[0]), hypot(e[1]), hypot(e[2])) with one hypot where one edge
// is clearly the longest: its square then exceeds the others' by far more
// than hypot's error (under an ulp) and the squares' roundings, so its
// hypot is the largest; near ties (and infinities) take all three.
double longestEdge(const std::array<double, 2> e[3]) {
  double square[3];
  int longest = 0;
  for (int i = 0; i < 3; ++i) {
    square[i] = e[i][0] * e[i][0] + e[i][1] * e[i][1];
    if (square[i] > square[longest]) longest = i;
  }
  bool clear = true;
  for (int i = 0; i < 3; ++i)
    if (i != longest && !(square[longest] > square[i] * (1 + 1e-9))) clear = false;
  if (clear) return std::hypot(e[longest][0], e[longest][1]);
  return std::max(
      {std::hypot(e[0][0], e[0][1]), std::hypot(e[1][0], e[1][1]), std::hypot(e[2][0], e[2][1])});
}

}  // namespace

inline void TriangleColour::integrateTriangle(const Vec3& p0, const Vec3& p1, const Vec3& p2,
                                              double area, std::array<double, 3>& integral) const {
  if (!texture_) {
    // The colour is linear over the triangle: exact at the centroid.
    const LinearRgb c = colourAt(barycentric(scale(add(add(p0, p1), p2), 1.0 / 3)), 0);
    for (int k = 0; k < 3; ++k) integral[size_t(k)] += area * c[size_t(k)];
    return;
  }
  // Its longest edge in texels sets the samples (n per edge, n^2 in all) and
  // the level, whose texels are about as far apart as the samples.
  const std::array<double, 3> b0 = barycentric(p0), b1 = barycentric(p1), b2 = barycentric(p2);
  const std::array<double, 2> edges[3] = {texelsBetween(b0, b1), texelsBetween(b1, b2),
                                          texelsBetween(b2, b0)};
  const double longest = longestEdge(edges);
  const int n = int(std::clamp(std::ceil(longest), 1.0, double(kMaxSamplesPerEdge)));
  // log2(longest / n) <= 0 when longest <= n: level 0 without the logarithm.
  const double level = longest <= n ? 0.0 : std::max(0.0, std::log2(longest / n));
  // The centroids of the n^2 equal triangles of the barycentric grid.
  const Vec3 a = scale(sub(p1, p0), 1.0 / n), b = scale(sub(p2, p0), 1.0 / n);
  std::array<double, 3> sum{};
  for (int i = 0; i < n; ++i)
    for (int j = 0; i + j < n; ++j)
      for (int up = 0; up < (i + j + 1 < n ? 2 : 1); ++up) {
        const double ci = i + (up ? 2.0 / 3 : 1.0 / 3), cj = j + (up ? 2.0 / 3 : 1.0 / 3);
        const LinearRgb c = colourAt(barycentric(add(p0, add(scale(a, ci), scale(b, cj)))), level);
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
  const LinearRgb c = colourAt(barycentric(scale(mean, 1.0 / count)), 0);
  integral = {c[0], c[1], c[2]};
}

ColourSums::ColourSums(int depth) : depth_(depth) {
  const int keyBits = 3 * std::clamp(depth - 2, 0, kMaxDepth - 2);  // of a brick key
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
  for (const Bucket& bucket : buckets_)
    total +=
        bucket.bricks.capacity() * sizeof(EvictedBrick) + bucket.slots.capacity() * sizeof(Slot);
  return total;
}

void ColourSums::evict(const Line& line) {
  Bucket& bucket = buckets_[line.brick >> bucketShift_];
  const size_t before = bucket.slots.size();
  bucket.bricks.push_back({line.brick, line.mask, before});
  for (uint64_t mask = line.mask; mask != 0; mask &= mask - 1)
    bucket.slots.push_back(line.slots[std::countr_zero(mask)]);
  logged_ += bucket.slots.size() - before;
  // The same voxels evicted many times (a fine mesh): keep about twice the voxels.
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

template <typename Emit>
void ColourSums::reduce(Bucket& bucket, Emit&& emit) {
  std::sort(bucket.bricks.begin(), bucket.bricks.end(),
            [](const EvictedBrick& a, const EvictedBrick& b) { return a.brick < b.brick; });
  const std::vector<EvictedBrick>& bricks = bucket.bricks;
  for (size_t first = 0, last; first < bricks.size(); first = last) {
    uint64_t mask = 0;
    for (last = first; last < bricks.size() && bricks[last].brick == bricks[first].brick; ++last)
      mask |= bricks[last].mask;
    if (last == first + 1) {  // evicted once (most bricks): its slots are the sums, in order
      const Slot* slot = &bucket.slots[bricks[first].firstSlot];
      for (uint64_t left = mask; left != 0; left &= left - 1)
        emit(bricks[first].brick, mask, std::countr_zero(left), *slot++);
      continue;
    }
    // The voxels in key order, each summed over the evictions that hold it.
    for (uint64_t left = mask; left != 0; left &= left - 1) {
      const int bit = std::countr_zero(left);
      const uint64_t below = (uint64_t{1} << bit) - 1;
      Slot sum{0, {0, 0, 0}};
      for (size_t e = first; e < last; ++e) {
        if (!(bricks[e].mask >> bit & 1)) continue;
        const Slot& slot =
            bucket.slots[bricks[e].firstSlot + size_t(std::popcount(bricks[e].mask & below))];
        sum.weight += slot.weight;
        for (int k = 0; k < 3; ++k) sum.rgb[k] += slot.rgb[k];
      }
      emit(bricks[first].brick, mask, bit, sum);
    }
  }
}

void ColourSums::compact() {
  logged_ = 0;
  Bucket reduced;  // its vectors go round the buckets: no allocation once they have grown
  for (Bucket& bucket : buckets_) {
    if (bucket.bricks.size() < 2) {
      logged_ += bucket.slots.size();
      continue;
    }
    reduced.bricks.clear();
    reduced.slots.clear();
    reduce(bucket, [&](uint64_t brick, uint64_t mask, int, const Slot& sum) {
      if (reduced.bricks.empty() || reduced.bricks.back().brick != brick)
        reduced.bricks.push_back({brick, mask, reduced.slots.size()});
      reduced.slots.push_back(sum);
    });
    logged_ += reduced.slots.size();
    std::swap(bucket, reduced);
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
  Bucket gathered;
  for (size_t b = 0; b < parts.front()->bucketCount_; ++b) {
    gathered.bricks.clear();
    gathered.slots.clear();
    for (ColourSums* part : parts) {
      if (part->buckets_.empty()) continue;  // never added to
      Bucket& from = part->buckets_[b];
      for (EvictedBrick brick : from.bricks) {
        brick.firstSlot += gathered.slots.size();
        gathered.bricks.push_back(brick);
      }
      gathered.slots.insert(gathered.slots.end(), from.slots.begin(), from.slots.end());
      from = {};
    }
    reduce(gathered, [&](uint64_t brick, uint64_t, int bit, const Slot& sum) {
      all.push_back({brick << 6 | uint64_t(bit), sum.weight, {sum.rgb[0], sum.rgb[1], sum.rgb[2]}});
    });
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

}  // namespace svodag
