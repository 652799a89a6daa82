#pragma once
// Fault injection for the resume tests (tests/resume_test.sh): with
// SVODAG_CRASH_AT=NAME:N in the environment, the N-th call (counting from 1)
// of crashPoint(NAME) kills the process with SIGKILL, as `kill -9` would, at
// a known place. With SVODAG_STOP_AT=NAME:N it stops there instead
// (SIGSTOP), so that a test can act while the process waits at a known point
// and let it go on with SIGCONT. Without the variables a call costs one
// relaxed load.
namespace svodag {

void crashPoint(const char* name);

}  // namespace svodag
