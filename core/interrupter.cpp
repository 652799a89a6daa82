#include "core/interrupter.h"

#include <signal.h>
#include <string.h>

#include <string>

#include "core/error.h"

namespace svodag {

void Interrupter::stop(std::string_view where) const {
  const int signal = signal_.load(std::memory_order_relaxed);
  const std::string cause = signal > 0
                                ? std::string("by ") + (signal == SIGINT    ? "SIGINT"
                                                        : signal == SIGTERM ? "SIGTERM"
                                                                            : sigabbrev_np(signal))
                                : "on request";
  throw Error(ErrorKind::Cancelled,
              "cancelled " + cause + " " + std::string(where) +
                  "; the finished work is kept: run the same command again to continue");
}

const Interrupter& Interrupter::never() {
  static const Interrupter none;
  return none;
}

namespace {

constinit Interrupter process;  // constant-initialised: a handler may reach it at any time

}  // namespace

Interrupter& processInterrupter() { return process; }

namespace {

extern "C" void onInterrupt(int signal) {
  Interrupter& interrupter = processInterrupter();
  if (interrupter.interrupted()) {
    // The second one: as if no handler were there.
    ::signal(signal, SIG_DFL);
    ::raise(signal);
    return;
  }
  interrupter.interrupt(signal);
}

}  // namespace

void installInterruptHandlers() {
  struct sigaction action {};
  action.sa_handler = onInterrupt;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;  // a read or write in progress goes on; the next check stops
  // An ignored SIGINT stays ignored (a background job of a shell without
  // job control, nohup): the one who started it chose so.
  struct sigaction before {};
  if (::sigaction(SIGINT, nullptr, &before) != 0 || before.sa_handler != SIG_IGN)
    ::sigaction(SIGINT, &action, nullptr);
  ::sigaction(SIGTERM, &action, nullptr);
}

}  // namespace svodag
