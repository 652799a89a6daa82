#pragma once
// A request to stop, as OpenVDB's util/NullInterrupter.h: the build checks
// it at each stage, tile and merge level and inside its long loops (one
// relaxed atomic load), and stops there with Error Cancelled, leaving a work
// directory that resumes. svodag's SIGINT and SIGTERM handlers set the
// process's one (installInterruptHandlers); a library caller may set its own.
#include <atomic>
#include <string_view>

namespace svodag {

class Interrupter {
 public:
  // Async-signal-safe: a signal handler may call it. `signal` names the cause.
  void interrupt(int signal = 0) noexcept {
    signal_.store(signal != 0 ? signal : kNoSignal, std::memory_order_relaxed);
  }
  bool interrupted() const noexcept { return signal_.load(std::memory_order_relaxed) != 0; }
  // Throws Error(ErrorKind::Cancelled) naming the cause and `where` ("before
  // tile 12") once interrupted; otherwise returns at the cost of one load.
  void check(std::string_view where) const {
    if (interrupted()) [[unlikely]]
      stop(where);
  }
  // One that is never interrupted, for callers that give none.
  static const Interrupter& never();

 private:
  static constexpr int kNoSignal = -1;
  [[noreturn]] void stop(std::string_view where) const;
  std::atomic<int> signal_{0};
};

// The interrupter of this process, which the handlers below set.
Interrupter& processInterrupter();
// SIGINT and SIGTERM interrupt processInterrupter(); a second one of either
// ends the process as the signal would have (a way out of a stuck check).
void installInterruptHandlers();

}  // namespace svodag
