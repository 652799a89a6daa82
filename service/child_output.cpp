#include "service/child_output.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdint>

#include "core/child_limits.h"
#include "core/error.h"

namespace svodag {

Child startChild(const std::vector<std::string>& args, const std::string& what, ChildPipe pipe,
                 const std::function<void()>& beforeExec) {
  std::vector<std::string> owned = args;  // execv's argv: char*, made before the fork
  std::vector<char*> argv;
  for (std::string& a : owned) argv.push_back(a.data());
  argv.push_back(nullptr);
  int pipeFds[2];
  if (::pipe2(pipeFds, O_CLOEXEC) != 0) throwIoError(what, "cannot make a pipe", errno);
  keepChildStatuses();
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) {
    const int err = errno;
    ::close(pipeFds[0]);
    ::close(pipeFds[1]);
    throwIoError(what, "cannot start its process", err);
  }
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(127);  // the server died before the line above
    sigset_t none;
    sigemptyset(&none);
    ::sigprocmask(SIG_SETMASK, &none, nullptr);
    ::signal(SIGPIPE, SIG_DFL);
    const int devNull = ::open("/dev/null", O_RDWR | O_CLOEXEC);
    ::dup2(devNull, 0);
    ::dup2(pipe == ChildPipe::StdoutAndStderr ? pipeFds[1] : devNull, 1);
    ::dup2(pipeFds[1], 2);
    beforeExec();
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  ::close(pipeFds[1]);
  return {pid, pipeFds[0]};
}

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
