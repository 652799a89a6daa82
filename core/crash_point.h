#pragma once
// Fault injection for the resume tests (tests/resume_test.sh): with
// SVODAG_CRASH_AT=NAME:N in the environment, the N-th call (counting from 1)
// of crashPoint(NAME) kills the process with SIGKILL, as `kill -9` would, at
// a known place. SVODAG_STOP_AT=NAME:N stops it there with SIGSTOP instead,
// for a test to act on it (truncate a file it has mapped) and SIGCONT it.
// Without the variables a call costs one relaxed load.
namespace svodag {

void crashPoint(const char* name);

}  // namespace svodag
