#include "service/child_output.h"

#include <poll.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdint>

namespace svodag {

bool readChildOutput(int fd, pid_t pid, int timeLimitSeconds,
                     const std::function<void(const char*, size_t)>& use) {
  using Clock = std::chrono::steady_clock;
  const bool limited = timeLimitSeconds > 0;
  const Clock::time_point deadline =
      Clock::now() + std::chrono::seconds(limited ? timeLimitSeconds : 0);
  bool timedOut = false;
  char chunk[4096];
  for (;;) {
    if (limited && !timedOut) {
      const auto left =
          std::chrono::ceil<std::chrono::milliseconds>(deadline - Clock::now()).count();
      pollfd ready{fd, POLLIN, 0};
      const int polled = left > 0 ? ::poll(&ready, 1, int(std::min<int64_t>(left, 60000))) : 0;
      if (polled < 0 && errno == EINTR) continue;
      if (polled == 0) {
        if (Clock::now() < deadline) continue;
        timedOut = true;
        ::kill(pid, SIGKILL);
        continue;
      }
    }
    const ssize_t n = ::read(fd, chunk, sizeof chunk);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    use(chunk, size_t(n));
  }
  return timedOut;
}

}  // namespace svodag
