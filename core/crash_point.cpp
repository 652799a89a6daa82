#include "core/crash_point.h"

#include <signal.h>

#include <atomic>
#include <cstdlib>
#include <cstring>
#include <string>

namespace svodag {

namespace {

struct CrashSchedule {
  std::string name;
  long long at = 0;  // 0: never
  std::atomic<long long> calls{0};

  explicit CrashSchedule(const char* variable) {
    const char* spec = std::getenv(variable);
    if (!spec) return;
    const char* colon = std::strrchr(spec, ':');
    if (!colon) return;
    name.assign(spec, colon);
    at = std::atoll(colon + 1);
  }
  bool due(const char* point) { return at > 0 && name == point && calls.fetch_add(1) + 1 == at; }
};

}  // namespace

void crashPoint(const char* name) {
  static CrashSchedule kill("SVODAG_CRASH_AT"), stop("SVODAG_STOP_AT");
  if (kill.due(name)) ::raise(SIGKILL);
  if (stop.due(name)) ::raise(SIGSTOP);
}

}  // namespace svodag
