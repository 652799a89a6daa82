#include "pipeline/brick_map.h"

#include <algorithm>
#include <bit>

#include "core/parallel.h"

namespace svodag {

void radixSortBricks(std::vector<Brick>& bricks, int bits, std::vector<Brick>& scratch) {
  if (bricks.size() < 64) {  // a pass's counters would cost more than sorting
    std::sort(bricks.begin(), bricks.end(),
              [](const Brick& a, const Brick& b) { return a.key < b.key; });
    return;
  }
  constexpr int kMaxPassBits = 11;
  const int passes = (bits + kMaxPassBits - 1) / kMaxPassBits;
  if (passes == 0) return;
  const int passBits = (bits + passes - 1) / passes;
  const uint64_t digitMask = (uint64_t{1} << passBits) - 1;
  scratch.resize(bricks.size());
  std::vector<size_t> start(size_t{1} << passBits);
  for (int pass = 0; pass < passes; ++pass) {
    const int shift = pass * passBits;
    std::fill(start.begin(), start.end(), 0);
    for (const Brick& b : bricks) ++start[(b.key >> shift) & digitMask];
    size_t sum = 0;
    for (size_t& s : start) {
      const size_t count = s;
      s = sum;
      sum += count;
    }
    for (const Brick& b : bricks) scratch[start[(b.key >> shift) & digitMask]++] = b;
    bricks.swap(scratch);
  }
}

BrickMap::BrickMap(int depth) : depth_(depth) {
  cache_.fill(Brick{kEmpty, 0});
  const int keyBits = 3 * std::clamp(depth - 2, 0, kMaxDepth - 2);
  const int bucketBits = std::min(kMaxBucketBits, keyBits);
  bucketShift_ = keyBits - bucketBits;
  buckets_.resize(size_t{1} << bucketBits);
}

void BrickMap::setLimit(size_t bricks) {
  limit_ = bricks;
  nextCompaction_ = std::min(nextCompaction_, std::max<size_t>(bricks, 1));
}

void BrickMap::evict(const Brick& brick) {
  buckets_[brick.key >> bucketShift_].push_back(brick);
  if (++logged_ >= nextCompaction_) {
    compact();
    if (logged_ > limit_)
      throw MemoryShareExceeded("more than " + std::to_string(limit_) + " bricks of 4^3 voxels");
    nextCompaction_ = std::max(nextCompaction_, 2 * logged_);
  }
}

void BrickMap::flushCache() {
  for (Brick& line : cache_)
    if (line.key != kEmpty)
      buckets_[line.key >> bucketShift_].push_back(line), ++logged_, line = {kEmpty, 0};
}

void BrickMap::compact() {
  std::vector<Brick> scratch;
  logged_ = 0;
  for (std::vector<Brick>& bucket : buckets_) {
    radixSortBricks(bucket, bucketShift_, scratch);
    mergeEqualNeighbours(bucket);
    logged_ += bucket.size();
  }
}

std::vector<Brick> BrickMap::takeSorted() { return takeSortedUnion({this}, 1); }

std::vector<Brick> BrickMap::takeSortedUnion(std::vector<BrickMap*> maps, int threads) {
  if (maps.empty()) return {};
  const size_t bucketCount = maps.front()->buckets_.size();
  size_t total = 0;
  for (BrickMap* map : maps) {
    map->flushCache();
    total += map->logged_;
  }
  // Each thread takes a run of buckets holding about an equal share of the
  // bricks, merges each bucket across the maps and sorts it; the runs, in
  // thread order, are the sorted union.
  threads = std::max(1, threads);
  std::vector<size_t> runStart(size_t(threads) + 1, bucketCount);
  runStart[0] = 0;
  size_t seen = 0;
  int run = 1;
  for (size_t b = 0; b < bucketCount && run < threads; ++b) {
    for (BrickMap* map : maps) seen += map->buckets_[b].size();
    while (run < threads && seen * size_t(threads) >= total * size_t(run))
      runStart[size_t(run++)] = b + 1;
  }
  // Each bucket is gathered into the first map's, sorted and merged; then,
  // at offsets known from the merged sizes, copied out, again a run per thread.
  const int bits = maps.front()->bucketShift_;
  std::vector<std::vector<Brick>>& merged = maps.front()->buckets_;
  onThreads(threads, [&](int t) {
    std::vector<Brick> scratch;
    for (size_t b = runStart[size_t(t)]; b < runStart[size_t(t) + 1]; ++b) {
      for (size_t m = 1; m < maps.size(); ++m) {
        std::vector<Brick>& part = maps[m]->buckets_[b];
        merged[b].insert(merged[b].end(), part.begin(), part.end());
        part = {};
      }
      radixSortBricks(merged[b], bits, scratch);
      mergeEqualNeighbours(merged[b]);
    }
  });
  std::vector<size_t> offset(bucketCount + 1, 0);
  for (size_t b = 0; b < bucketCount; ++b) offset[b + 1] = offset[b] + merged[b].size();
  std::vector<Brick> sorted(offset[bucketCount]);
  onThreads(threads, [&](int t) {
    for (size_t b = runStart[size_t(t)]; b < runStart[size_t(t) + 1]; ++b) {
      std::copy(merged[b].begin(), merged[b].end(), sorted.begin() + std::ptrdiff_t(offset[b]));
      merged[b] = {};
    }
  });
  for (BrickMap* map : maps) *map = BrickMap(map->depth_);
  return sorted;
}

}  // namespace svodag
