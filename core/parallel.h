#pragma once
// Runs work(i) for i in [0, count) on `count` threads, the caller's among
// them; the first exception any of them throws is rethrown once all have
// stopped, so a failure never leaves a thread running. parallelSort: a sort
// on those threads.
#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <iterator>
#include <mutex>
#include <string>
#include <system_error>
#include <thread>
#include <utility>
#include <vector>

#include "core/error.h"

namespace svodag {

// The default of every --threads: one per core the machine reports, at least one.
inline int defaultThreadCount() { return int(std::max(1u, std::thread::hardware_concurrency())); }
// `requested` when one is given (> 0), else defaultThreadCount().
inline int threadCount(int requested) { return requested > 0 ? requested : defaultThreadCount(); }

template <class Work>
void onThreads(int count, Work&& work) {
  std::vector<std::thread> pool;
  std::exception_ptr failure;
  std::mutex failureLock;
  auto guarded = [&](int i) {
    try {
      work(i);
    } catch (...) {
      std::lock_guard lock(failureLock);
      if (!failure) failure = std::current_exception();
    }
  };
  try {
    for (int i = 1; i < count; ++i) pool.emplace_back(guarded, i);
  } catch (const std::system_error& e) {
    // A thread that cannot start (a process or address-space limit) fails
    // the work once the started ones stop, instead of terminating the process.
    std::lock_guard lock(failureLock);
    if (!failure)
      failure = std::make_exception_ptr(
          Error(ErrorKind::Limit, "cannot start thread " + std::to_string(pool.size() + 1) +
                                      " of " + std::to_string(count) + ": " + e.what()));
  }
  if (pool.size() + 1 == size_t(count) || count <= 1) guarded(0);
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
}

// The range of part `part` of `parts` of [0, count): contiguous, in order,
// their sizes within one of each other.
struct PartRange {
  size_t begin, end;
};
inline PartRange partOf(size_t count, int parts, int part) {
  const size_t share = (count + size_t(parts) - 1) / size_t(parts);
  return {std::min(count, size_t(part) * share), std::min(count, size_t(part + 1) * share)};
}

// Fewer elements than this a thread are done on fewer threads: starting a
// thread, and waiting at the end for one the machine holds back, costs more.
constexpr size_t kPartLeast = 16384;

// work(begin, end) for each of up to `threads` parts of [0, count)
// (partOf), each on its thread, none smaller than kPartLeast but the one.
template <class Work>
void onParts(int threads, size_t count, Work&& work) {
  const int parts = int(std::clamp<size_t>(count / kPartLeast, 1, size_t(std::max(1, threads))));
  if (parts == 1) {
    if (count > 0) work(size_t{0}, count);
    return;
  }
  onThreads(parts, [&](int t) {
    const PartRange part = partOf(count, parts, t);
    if (part.begin < part.end) work(part.begin, part.end);
  });
}

// work(begin, end, t) for the chunks of `chunk` of [0, count), each taken by
// the next of `threads` threads that is free (t: its index): a thread the
// machine holds back leaves its chunks to the others, where parts fixed in
// advance would wait for it.
template <class Work>
void onChunks(int threads, size_t count, size_t chunk, Work&& work) {
  // No more threads than chunks; one chunk is done here.
  threads = int(std::clamp<size_t>((count + chunk - 1) / chunk, 1, size_t(std::max(1, threads))));
  std::atomic<size_t> next{0};
  onThreads(threads, [&](int t) {
    for (size_t begin; (begin = next.fetch_add(chunk, std::memory_order_relaxed)) < count;)
      work(begin, std::min(count, begin + chunk), t);
  });
}

// Fewer elements than this are sorted on one thread: a thread costs more.
constexpr size_t kParallelSortLeast = 4096;

namespace detail {

// [first, last) cut at splitters from an even sample into `parts` parts
// (std::partition, each cut's two sides cut again at once), `out[0..parts)`.
template <class It, class Less>
void cutAtSplitters(It first, It last, Less& less, int parts, std::pair<It, It>* out) {
  const size_t count = size_t(last - first);
  if (parts <= 1 || count < kParallelSortLeast) {
    out[0] = {first, last};
    for (int p = 1; p < parts; ++p) out[p] = {last, last};
    return;
  }
  const int left = parts / 2;  // parts below the splitter
  using Value = typename std::iterator_traits<It>::value_type;
  std::vector<Value> sample;
  const size_t samples = std::min(count, size_t(64) * size_t(parts));
  sample.reserve(samples);
  for (size_t k = 0; k < samples; ++k) sample.push_back(first[ptrdiff_t(k * count / samples)]);
  const size_t at = samples * size_t(left) / size_t(parts);
  std::nth_element(sample.begin(), sample.begin() + ptrdiff_t(at), sample.end(), less);
  const Value splitter = sample[at];
  const It middle = std::partition(first, last, [&](const Value& v) { return less(v, splitter); });
  onThreads(2, [&](int side) {
    if (side == 0)
      cutAtSplitters(first, middle, less, left, out);
    else
      cutAtSplitters(middle, last, less, parts - left, out + left);
  });
}

}  // namespace detail

// std::sort of [first, last) by `less` on up to `threads` threads: the range
// is cut at splitters into twice as many parts as threads
// (detail::cutAtSplitters), and each part sorted by the next free thread.
// Where `less` orders every pair (no two elements equivalent) the result is
// std::sort's, whatever the thread count; equivalent elements end in some
// order, as with std::sort.
template <class It, class Less>
void parallelSort(It first, It last, Less less, int threads) {
  if (threads <= 1 || size_t(last - first) < kParallelSortLeast) {
    std::sort(first, last, less);
    return;
  }
  std::vector<std::pair<It, It>> parts(size_t(2 * threads));
  detail::cutAtSplitters(first, last, less, int(parts.size()), parts.data());
  onChunks(threads, parts.size(), 1,
           [&](size_t p, size_t, int) { std::sort(parts[p].first, parts[p].second, less); });
}

}  // namespace svodag
