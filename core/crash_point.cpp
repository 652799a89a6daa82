#include "core/crash_point.h"

#include <signal.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "core/error.h"

namespace svodag {

namespace {

enum class CrashMode { Kill, Stop, Throw, Spin, Enospc };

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
    else if (modeName != "kill")
      at = 0;  // a mode this build does not know: never act
  }
};

CrashSchedule& schedule() {
  static CrashSchedule s;
  return s;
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
