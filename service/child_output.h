#pragma once
// The service's child processes (builds, preview renders) report on a pipe.
#include <sys/types.h>

#include <cstddef>
#include <functional>

namespace svodag {

// Reads `fd` until the child closes it, handing each chunk to `use`. Past
// `timeLimitSeconds` (0: no limit) the child `pid` is killed with SIGKILL and
// the pipe is read to its end. Returns whether the child was killed for time.
bool readChildOutput(int fd, pid_t pid, int timeLimitSeconds,
                     const std::function<void(const char* data, size_t size)>& use);

}  // namespace svodag
