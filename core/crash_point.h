#pragma once
// Fault injection for the resume and service tests (tests/resume_test.sh,
// tests/serve_test.sh): with SVODAG_CRASH_AT=NAME:N[:MODE] in the environment,
// the N-th call (counting from 1) of crashPoint(NAME) acts at a known place:
//   kill  (the default) kills the process with SIGKILL, as `kill -9` would;
//   stop  stops it with SIGSTOP, so a test holds it there for as long as it
//         needs (it resumes on SIGCONT and dies on SIGKILL);
//   throw throws std::runtime_error, an exception no caller expects;
//   spin  loops for ever on the CPU, as a reader caught in a corrupt file's
//         loop would (what a CPU time limit must end);
//   hold  holds the calling thread alone, the process's others going on (a
//         server's validator while its HTTP threads answer): it says
//         "svodag: held at crash point NAME" on stderr, then waits until the
//         FIFO named by SVODAG_CRASH_HOLD is written to and closed (`echo >
//         FIFO` releases it); without that variable it holds for ever;
//   enospc fails as a system call on a full disk does: crashPoint(NAME) throws
//         Error(Io) with ENOSPC; crashPoint(NAME, error) sets `error` to
//         ENOSPC and returns, so that the caller's own check of the call's
//         error code throws (what keeps the errno is then that code's).
// Without the variable a call costs one relaxed load.
#include <system_error>

namespace svodag {

void crashPoint(const char* name);
// After a call that reports by an error code (std::filesystem): as
// crashPoint(name), but enospc sets `error` instead of throwing.
void crashPoint(const char* name, std::error_code& error);

}  // namespace svodag
