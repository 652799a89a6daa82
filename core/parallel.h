#pragma once
// Runs work(i) for i in [0, count) on `count` threads, the caller's among
// them; the first exception any of them throws is rethrown once all have
// stopped, so a failure never leaves a thread running.
#include <algorithm>
#include <exception>
#include <mutex>
#include <string>
#include <system_error>
#include <thread>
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

}  // namespace svodag
