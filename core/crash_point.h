#pragma once
// Fault injection for the resume and service tests (tests/resume_test.sh,
// tests/serve_test.sh): with SVODAG_CRASH_AT=NAME:N[:MODE] in the environment,
// the N-th call (counting from 1) of crashPoint(NAME) acts at a known place:
//   kill  (the default) kills the process with SIGKILL, as `kill -9` would;
//   stop  stops it with SIGSTOP, so a test holds it there for as long as it
//         needs (it resumes on SIGCONT and dies on SIGKILL);
//   throw throws std::runtime_error, an exception no caller expects;
//   spin  loops for ever on the CPU, as a reader caught in a corrupt file's
//         loop would (what a CPU time limit must end).
// Without the variable a call costs one relaxed load.
namespace svodag {

void crashPoint(const char* name);

}  // namespace svodag
