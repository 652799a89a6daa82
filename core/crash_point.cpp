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

  CrashSchedule() {
    const char* spec = std::getenv("SVODAG_CRASH_AT");
    if (!spec) return;
    const char* colon = std::strrchr(spec, ':');
    if (!colon) return;
    name.assign(spec, colon);
    at = std::atoll(colon + 1);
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
  if (s.calls.fetch_add(1) + 1 == s.at) ::raise(SIGKILL);
}

}  // namespace svodag
