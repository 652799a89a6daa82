#pragma once
// Fault injection for the resume tests (tests/resume_test.sh): with
// SVODAG_CRASH_AT=NAME:N in the environment, the N-th call (counting from 1)
// of crashPoint(NAME) kills the process with SIGKILL, as `kill -9` would, at
// a known place. Without the variable a call costs one relaxed load.
namespace svodag {

void crashPoint(const char* name);

}  // namespace svodag
