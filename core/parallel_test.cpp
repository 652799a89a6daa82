#include "core/parallel.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <fstream>
#include <vector>

namespace svodag {
namespace {

TEST(Parallel, EveryIndexRunsOnceAndTheFirstFailureIsRethrown) {
  std::atomic<int> sum{0};
  onThreads(5, [&](int i) { sum += 1 << i; });
  EXPECT_EQ(sum.load(), 31);
  EXPECT_THROW(onThreads(3,
                         [](int i) {
                           if (i == 2) throw Error(ErrorKind::Input, "two");
                         }),
               Error);
}

// Under an address-space limit that leaves room for a few thread stacks
// only, starting 64 threads fails: a Limit error, not std::terminate.
[[noreturn]] void startThreadsUnderALimit() {
  long pages = 0;
  std::ifstream("/proc/self/statm") >> pages;
  const rlim_t now = rlim_t(pages) * rlim_t(sysconf(_SC_PAGESIZE));
  const rlimit limit{now + (rlim_t(32) << 20), now + (rlim_t(32) << 20)};
  setrlimit(RLIMIT_AS, &limit);
  try {
    onThreads(64, [](int) {});
  } catch (const Error& e) {
    _exit(e.kind() == ErrorKind::Limit ? 0 : 2);
  }
  _exit(1);
}

TEST(Parallel, AThreadThatCannotStartIsAnErrorNotAnAbort) {
  EXPECT_EXIT(startThreadsUnderALimit(), ::testing::ExitedWithCode(0), "");
}

// Every chunk once, on any thread; the parts in order and within one of each other.
TEST(Parallel, ChunksAndPartsCoverTheRangeOnce) {
  for (int threads : {1, 2, 3, 7}) {
    std::vector<std::atomic<int>> seen(10'001);
    onChunks(threads, seen.size(), 64, [&](size_t begin, size_t end, int t) {
      EXPECT_LT(t, threads);
      for (size_t i = begin; i < end; ++i) ++seen[i];
    });
    for (const auto& s : seen) ASSERT_EQ(s.load(), 1) << threads << " threads";
    size_t next = 0;
    for (int t = 0; t < threads; ++t) {
      const PartRange part = partOf(seen.size(), threads, t);
      EXPECT_EQ(part.begin, next);
      EXPECT_LE(part.end - part.begin, seen.size() / size_t(threads) + 1);
      next = part.end;
    }
    EXPECT_EQ(next, seen.size());
  }
}

// parallelSort gives std::sort's order where no two elements are
// equivalent, on every thread count, skewed and sorted inputs included;
// with equivalent elements, a sorted permutation.
TEST(Parallel, SortGivesStdSortsOrder) {
  std::vector<uint64_t> distinct(100'000);
  uint64_t x = 88172645463325252u;
  for (uint64_t& v : distinct) {
    x ^= x << 13, x ^= x >> 7, x ^= x << 17;  // xorshift64
    v = x;
  }
  std::vector<uint64_t> skewed = distinct;  // most values in a narrow band
  for (size_t i = 0; i < skewed.size(); i += 10) skewed[i] |= uint64_t{1} << 63;
  for (size_t i = 0; i < skewed.size(); ++i)
    if (i % 10) skewed[i] = i;
  std::vector<uint64_t> equivalent(distinct.size());
  for (size_t i = 0; i < equivalent.size(); ++i) equivalent[i] = distinct[i] % 7;
  for (const auto* input : {&distinct, &skewed, &equivalent}) {
    std::vector<uint64_t> expected = *input;
    std::sort(expected.begin(), expected.end());
    for (int threads : {1, 2, 3, 5}) {
      std::vector<uint64_t> sorted = *input;
      parallelSort(sorted.begin(), sorted.end(), std::less<uint64_t>(), threads);
      EXPECT_EQ(sorted, expected) << threads << " threads";
      parallelSort(sorted.begin(), sorted.end(), std::less<uint64_t>(), threads);  // sorted input
      EXPECT_EQ(sorted, expected) << threads << " threads, sorted input";
    }
  }
}

}  // namespace
}  // namespace svodag
