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

void ColourSums::index(const std::vector<Brick>& bricks, uint64_t heldBytes) {
  addPending();
  bricks_.clear();
  bricks_.reserve(bricks.size());
  size_t voxels = 0;
  for (const Brick& b : bricks) {
    bricks_.push_back({b.key, b.mask, voxels});
    voxels += countOnes(b.mask);
  }
  recent_.fill({});
  checkLimit(voxels * sizeof(Slot) + heldBytes);
  dense_.assign(voxels, Slot{});
}

void ColourSums::addPending() {
  for (Pending& pending : pending_)
    if (pending.sum) addTo(*pending.sum, pending.piece), pending.sum = nullptr;
}

const ColourSums::IndexedBrick* ColourSums::search(uint64_t brick) {
  // Galloping from the last brick found: the walk goes about in key order, so
  // the next brick searched is near it (each is searched about once a tile).
  const auto below = [this, brick](size_t i) { return bricks_[i].brick < brick; };
  const size_t n = bricks_.size(), from = std::min(lastFound_, n);
  size_t lo = 0, hi = from;  // the first brick not below `brick` is in [lo, hi]
  if (from < n && below(from)) {
    size_t step = 1;
    for (lo = from + 1; lo + step <= n && below(lo + step - 1); step *= 2) lo += step;
    hi = std::min(n, lo + step - 1);
  } else {
    size_t step = 1;
    for (; hi >= step && !below(hi - step); step *= 2) hi -= step;
    lo = hi >= step ? hi - step + 1 : 0;
  }
  const auto at =
      std::lower_bound(bricks_.begin() + ptrdiff_t(lo), bricks_.begin() + ptrdiff_t(hi), brick,
                       [](const IndexedBrick& b, uint64_t key) { return b.brick < key; });
  lastFound_ = size_t(at - bricks_.begin());
  return at != bricks_.end() && at->brick == brick ? &*at : nullptr;
}

void ColourSums::addStray(uint64_t voxelKey, uint64_t weight,
                          const std::array<uint64_t, 3>& rgbOfPiece) {
  strays_.push_back(
      {voxelKey, weight, {weight * rgbOfPiece[0], weight * rgbOfPiece[1], weight * rgbOfPiece[2]}});
  if (strays_.size() < nextReduction_) return;
  // The same cells met many times (a fine mesh before `index`): keep about twice the cells.
  reduceStrays();
  nextReduction_ = std::max(nextReduction_, 2 * strays_.size());
  checkLimit(0);
}

void ColourSums::reduceStrays() {
  std::sort(strays_.begin(), strays_.end(),
            [](const ColourSum& a, const ColourSum& b) { return a.key < b.key; });
  size_t out = 0;
  for (size_t i = 0; i < strays_.size(); ++out) {
    ColourSum sum = strays_[i];
    for (++i; i < strays_.size() && strays_[i].key == sum.key; ++i) {
      sum.weight += strays_[i].weight;
      for (int k = 0; k < 3; ++k) sum.rgb[k] += strays_[i].rgb[k];
    }
    strays_[out] = sum;
  }
  strays_.resize(out);
}

void ColourSums::checkLimit(uint64_t extra) const {
  const uint64_t total = bytes() + extra;
  if (total > limit_)
    throw MemoryShareExceeded("more than " + std::to_string(limit_ >> 20) +
                              " MiB of colour sums (" + std::to_string(total >> 20) + " MiB)");
}

uint64_t ColourSums::bytes() const {
  return bricks_.capacity() * sizeof(IndexedBrick) + dense_.capacity() * sizeof(Slot) +
         strays_.capacity() * sizeof(ColourSum);
}

std::vector<ColourSum> ColourSums::takeSorted() {
  addPending();
  reduceStrays();
  // The dense sums that a piece reached (a voxel without one has none), merged with the strays.
  size_t reached = 0;
  for (const Slot& slot : dense_) reached += slot.weight != 0;
  std::vector<ColourSum> out;
  out.reserve(reached + strays_.size());
  auto stray = strays_.begin();
  const Slot* slot = dense_.data();
  for (const IndexedBrick& b : bricks_)
    for (uint64_t left = b.mask; left != 0; left &= left - 1, ++slot) {
      if (slot->weight == 0) continue;
      const uint64_t key = b.brick << 6 | uint64_t(std::countr_zero(left));
      for (; stray != strays_.end() && stray->key < key; ++stray) out.push_back(*stray);
      out.push_back({key, slot->weight, {slot->rgb[0], slot->rgb[1], slot->rgb[2]}});
      if (stray != strays_.end() && stray->key == key) {  // added before `index`
        out.back().weight += stray->weight;
        for (int k = 0; k < 3; ++k) out.back().rgb[k] += stray->rgb[k];
        ++stray;
      }
    }
  out.insert(out.end(), stray, strays_.end());
  const uint64_t limit = limit_;
  *this = ColourSums(depth_);
  limit_ = limit;
  return out;
}

std::vector<VoxelSums> ColourSums::takeDense() {
  addPending();
  // Strays on voxels were added before `index`; the others are not voxels.
  for (const ColourSum& stray : strays_)
    if (Slot* sum = find(stray.key))
      addTo(*sum, {stray.weight, {stray.rgb[0], stray.rgb[1], stray.rgb[2]}});
  std::vector<VoxelSums> out = std::move(dense_);
  const uint64_t limit = limit_;
  *this = ColourSums(depth_);
  limit_ = limit;
  return out;
}

std::vector<ColourSum> ColourSums::takeSortedUnion(std::vector<ColourSums*> parts) {
  std::vector<ColourSum> all;
  size_t nonEmpty = 0;
  for (ColourSums* part : parts) {
    if (part->depth_ != parts.front()->depth_)
      throw Error(ErrorKind::Internal, "colour sums of different depths");
    std::vector<ColourSum> sums = part->takeSorted();
    if (sums.empty()) continue;
    ++nonEmpty;
    if (all.empty())
      all = std::move(sums);
    else
      all.insert(all.end(), sums.begin(), sums.end());
  }
  if (nonEmpty < 2) return all;
  // Parts that each hold some voxels' pieces: one sum per voxel.
  ColourSums together(parts.front()->depth_);
  together.strays_ = std::move(all);
  together.reduceStrays();
  return std::move(together.strays_);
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
