#pragma once
// Runs work(i) for i in [0, count) on `count` threads, the caller's among
// them; the first exception any of them throws is rethrown once all have
// stopped, so a failure never leaves a thread running.
#include <algorithm>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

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
  for (int i = 1; i < count; ++i) pool.emplace_back(guarded, i);
  guarded(0);
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
}

}  // namespace svodag
