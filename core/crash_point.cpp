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
};

CrashSchedule& crashSchedule() {
  static CrashSchedule s("SVODAG_CRASH_AT");
  return s;
}

CrashSchedule& stopSchedule() {
  static CrashSchedule s("SVODAG_STOP_AT");
  return s;
}

bool isDue(CrashSchedule& s, const char* name) {
  return s.at > 0 && s.name == name && s.calls.fetch_add(1) + 1 == s.at;
}

}  // namespace

void crashPoint(const char* name) {
  if (isDue(crashSchedule(), name)) ::raise(SIGKILL);
  if (isDue(stopSchedule(), name)) ::raise(SIGSTOP);
}

}  // namespace svodag
