#include "core/crash_point.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "core/error.h"

namespace svodag {

namespace {

enum class CrashMode { Kill, Stop, Throw, Spin, Enospc, Hold };

struct CrashSchedule {
  std::string name;
  long long at = 0;  // 0: never
  CrashMode mode = CrashMode::Kill;
  std::atomic<long long> calls{0};

  CrashSchedule() {
    const char* spec = std::getenv("SVODAG_CRASH_AT");
    if (!spec) return;
    const std::string text = spec;
    const size_t colon = text.find(':');
    if (colon == std::string::npos) return;
    name = text.substr(0, colon);
    const size_t second = text.find(':', colon + 1);
    at = std::atoll(
        text.substr(colon + 1, second == std::string::npos ? std::string::npos : second - colon - 1)
            .c_str());
    const std::string modeName = second == std::string::npos ? "kill" : text.substr(second + 1);
    if (modeName == "stop")
      mode = CrashMode::Stop;
    else if (modeName == "throw")
      mode = CrashMode::Throw;
    else if (modeName == "spin")
      mode = CrashMode::Spin;
    else if (modeName == "enospc")
      mode = CrashMode::Enospc;
    else if (modeName == "hold")
      mode = CrashMode::Hold;
    else if (modeName != "kill")
      at = 0;  // a mode this build does not know: never act
  }
};

CrashSchedule& schedule() {
  static CrashSchedule s;
  return s;
}

// The calling thread waits until the FIFO SVODAG_CRASH_HOLD is written to and
// closed: opening it for reading blocks until a writer opens it, reading
// until the writer closes it.
void hold(const char* name) {
  std::fprintf(stderr, "svodag: held at crash point %s\n", name);
  std::fflush(stderr);
  const char* fifo = std::getenv("SVODAG_CRASH_HOLD");
  int fd = -1;
  while (fifo && (fd = ::open(fifo, O_RDONLY | O_CLOEXEC)) < 0 && errno == EINTR) {
  }
  if (fd < 0)
    for (;;) ::pause();  // nothing can release it: held for ever, as documented
  char byte;
  for (;;) {
    const ssize_t n = ::read(fd, &byte, 1);
    if (n == 0 || (n < 0 && errno != EINTR)) break;  // the writer closed it
  }
  ::close(fd);
}

// Whether this call of `name` is the one the schedule acts at.
bool scheduledNow(const char* name) {
  CrashSchedule& s = schedule();
  if (s.at <= 0 || s.name != name) return false;
  return s.calls.fetch_add(1) + 1 == s.at;
}

void act(const char* name, CrashMode mode) {
  switch (mode) {
    case CrashMode::Kill:
      ::raise(SIGKILL);
      break;
    case CrashMode::Stop:
      ::raise(SIGSTOP);
      break;
    case CrashMode::Throw:
      throw std::runtime_error(std::string("crash point ") + name);
    case CrashMode::Spin:
      for (volatile unsigned long long turns = 0;; turns = turns + 1) {
      }
    case CrashMode::Hold:
      hold(name);
      break;
    case CrashMode::Enospc:
      throwIoError(std::string("crash point ") + name, "a write", ENOSPC);
  }
}

}  // namespace

void crashPoint(const char* name) {
  if (scheduledNow(name)) act(name, schedule().mode);
}

void crashPoint(const char* name, std::error_code& error) {
  if (!scheduledNow(name)) return;
  if (schedule().mode == CrashMode::Enospc)
    error = std::error_code(ENOSPC, std::system_category());
  else
    act(name, schedule().mode);
}

}  // namespace svodag
