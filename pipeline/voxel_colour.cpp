#include "pipeline/voxel_colour.h"

#include <algorithm>
#include <bit>
#include <cmath>

#include "core/error.h"

namespace svodag {

TriangleColour::TriangleColour(const Vec3 v[3], const Vec3& n, int c, const SurfaceColour& colour,
                               const std::vector<Texture>& textures) {
  if (colour.texture >= 0 && size_t(colour.texture) < textures.size())
    texture_ = &textures[size_t(colour.texture)];
  const int a = (c + 1) % 3, b = (c + 2) % 3;
  const Vec3 e1 = sub(v[1], v[0]), e2 = sub(v[2], v[0]);
  // The projection's determinant is n[c] (e1 x e2 along c); barycentrics are
  // affine in (x_a, x_b), and so is every quantity interpolated by them.
  const double det = n[c];
  auto affine = [&](int q, double q0, double q1, double q2) {
    const double d1 = q1 - q0, d2 = q2 - q0;
    slopeA_[q] = (d1 * e2[b] - d2 * e1[b]) / det;
    slopeB_[q] = (d2 * e1[a] - d1 * e2[a]) / det;
    base_[q] = q0 - slopeA_[q] * v[0][a] - slopeB_[q] * v[0][b];
  };
  for (int k = 0; k < 3; ++k)
    affine(k, colour.corner[0][size_t(k)], colour.corner[1][size_t(k)],
           colour.corner[2][size_t(k)]);
  for (int q = 3; q < 5; ++q)
    affine(q, colour.uv[0][q - 3], colour.uv[1][q - 3], colour.uv[2][q - 3]);
  if (!texture_) return;
  // The texels one voxel step along a and along b covers; the longer sets the level.
  const double alongA = std::hypot(slopeA_[3] * texture_->width(), slopeA_[4] * texture_->height());
  const double alongB = std::hypot(slopeB_[3] * texture_->width(), slopeB_[4] * texture_->height());
  const double span = std::max(alongA, alongB);
  level_ = span > 1 && std::isfinite(span) ? std::log2(span) : 0.0;
}

ColourSums::ColourSums(int depth) : depth_(depth) {
  const int keyBits = 3 * std::clamp(depth - 2, 0, kMaxDepth - 2);  // of a brick key
  const int bucketBits = std::min(kMaxBucketBits, keyBits);
  bucketShift_ = keyBits - bucketBits;
  bucketCount_ = size_t{1} << bucketBits;
}

void ColourSums::setLimit(uint64_t bytes) {
  // The buckets grow to twice what a compaction leaves before the next one.
  slotLimit_ = std::max<size_t>(1, size_t(bytes / (2 * sizeof(Slot))));
  nextCompaction_ = std::min(nextCompaction_, slotLimit_);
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
    if (logged_ > slotLimit_)
      throw MemoryShareExceeded("more than " + std::to_string(2 * slotLimit_ * sizeof(Slot) >> 20) +
                                " MiB of colour sums");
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
