#include "core/parallel.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>

#include <atomic>
#include <fstream>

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

}  // namespace
}  // namespace svodag
