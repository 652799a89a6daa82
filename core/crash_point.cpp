#include "core/crash_point.h"

#include <signal.h>

#include <atomic>
#include <cstdlib>
#include <stdexcept>
#include <string>

namespace svodag {

namespace {

enum class CrashMode { Kill, Stop, Throw, Spin };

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
    else if (modeName != "kill")
      at = 0;  // a mode this build does not know: never act
  }
};

CrashSchedule& schedule() {
  static CrashSchedule s;
  return s;
}

}  // namespace

void crashPoint(const char* name) {
  CrashSchedule& s = schedule();
  if (s.at <= 0 || s.name != name) return;
  if (s.calls.fetch_add(1) + 1 != s.at) return;
  switch (s.mode) {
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
  }
}

}  // namespace svodag
