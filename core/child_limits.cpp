#include "core/child_limits.h"

#include <poll.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>

#include <csignal>
#include <cstdlib>
#include <cstring>

namespace svodag {

namespace {
constexpr uint64_t kFileBytesPerCpuSecond = uint64_t{4} << 20;
constexpr uint64_t kMemoryBytesPerCpuSecond = uint64_t{16} << 20;
}  // namespace

uint64_t cpuFloorSeconds(const char* variable, uint64_t fallback) {
  const char* text = std::getenv(variable);
  if (!text || !*text) return fallback;
  char* end = nullptr;
  const unsigned long long seconds = std::strtoull(text, &end, 10);
  return *end == 0 && seconds > 0 ? seconds : fallback;
}

uint64_t readerCpuSeconds(uint64_t floorSeconds, uint64_t fileBytes, uint64_t memoryBytes) {
  return floorSeconds + fileBytes / kFileBytesPerCpuSecond + memoryBytes / kMemoryBytesPerCpuSecond;
}

void limitCpuSeconds(uint64_t seconds) {
  const struct rlimit cpu { rlim_t(seconds), RLIM_INFINITY };
  ::setrlimit(RLIMIT_CPU, &cpu);
}

void limitChild(pid_t parent, uint64_t addressSpaceBytes, uint64_t cpuSeconds) {
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::getppid() != parent) ::_exit(1);  // it ended before the signal was asked for
  const struct rlimit addressSpace { rlim_t(addressSpaceBytes), rlim_t(addressSpaceBytes) };
  ::setrlimit(RLIMIT_AS, &addressSpace);
  // The signals its limits are told by, whatever the parent did with them: a caller that
  // blocks or ignores them (one that takes its signals by signalfd) passes that on across
  // fork and exec, and a reader caught in a loop then spun for ever.
  ::signal(SIGXCPU, SIG_DFL);
  ::signal(SIGALRM, SIG_DFL);
  sigset_t none;
  sigemptyset(&none);
  ::sigprocmask(SIG_SETMASK, &none, nullptr);
  const struct rlimit noCore { 0, 0 };
  ::setrlimit(RLIMIT_CORE, &noCore);
  limitCpuSeconds(cpuSeconds);
}

void closeInheritedDescriptors(int keep) {
  if (keep > 3) ::close_range(3, unsigned(keep) - 1, 0);
  ::close_range(unsigned(std::max(3, keep + 1)), ~0u, 0);
}

void keepChildStatuses() {
  struct sigaction now {};
  if (::sigaction(SIGCHLD, nullptr, &now) != 0) return;
  if (now.sa_handler != SIG_IGN && !(now.sa_flags & SA_NOCLDWAIT)) return;
  struct sigaction byDefault {};
  byDefault.sa_handler = SIG_DFL;
  sigemptyset(&byDefault.sa_mask);
  ::sigaction(SIGCHLD, &byDefault, nullptr);
}

ssize_t readFromChild(int fd, void* data, size_t n, const std::function<void()>& whileWaiting) {
  char* p = static_cast<char*>(data);
  size_t done = 0;
  while (done < n) {
    if (whileWaiting) {
      struct pollfd ready {
        fd, POLLIN, 0
      };
      const int polled = ::poll(&ready, 1, 100);
      if (polled == 0 || (polled < 0 && errno == EINTR)) {
        whileWaiting();
        continue;
      }  // bytes, the stream's end or a failure: the read tells
    }
    const ssize_t r = ::read(fd, p + done, n - done);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) return -1;
    if (r == 0) break;
    done += size_t(r);
  }
  return ssize_t(done);
}

std::string describeChildEnd(int status, uint64_t cpuSeconds, const std::string& cpuWhat) {
  if (WIFSIGNALED(status) && WTERMSIG(status) == SIGXCPU)
    return "the reader ran past its CPU time limit of " + std::to_string(cpuSeconds) + " s" +
           cpuWhat + ": a loop in a corrupt file";
  if (WIFSIGNALED(status)) {
    const int signal = WTERMSIG(status);
    const char* name = sigabbrev_np(signal);
    return std::string("the reader was killed by signal ") + std::to_string(signal) +
           (name ? std::string(" (SIG") + name + ")" : "");
  }
  return "the reader stopped early with exit status " + std::to_string(WEXITSTATUS(status));
}

}  // namespace svodag
