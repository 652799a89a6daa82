#pragma once
// The service's child processes (builds, preview renders): started by one
// owner, each reporting on a pipe.
#include <sys/types.h>

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

namespace svodag {

struct Child {
  pid_t pid = -1;
  int output = -1;  // the read end of its pipe; the caller closes it
};

// Which of the child's streams the pipe takes: stderr alone (stdout to
// /dev/null), or both.
enum class ChildPipe { Stderr, StdoutAndStderr };

// Starts `args[0]` with `args` as a child that dies with the server, with
// the signals a fresh process has (the server blocks SIGTERM and ignores
// SIGPIPE, which exec would pass on), stdin from /dev/null, and `pipe`'s
// streams on the pipe returned. `beforeExec` runs in the child just before
// the exec: the server has threads, so only async-signal-safe calls there.
// Throws an Error naming `what` when the pipe or the process cannot be made.
Child startChild(const std::vector<std::string>& args, const std::string& what, ChildPipe pipe,
                 const std::function<void()>& beforeExec);

// Reads `fd` until the child closes it, handing each chunk to `use`. Past
// `timeLimitSeconds` (0: no limit) the child `pid` is killed with SIGKILL and
// the pipe is read to its end. Returns whether the child was killed for time.
bool readChildOutput(int fd, pid_t pid, int timeLimitSeconds,
                     const std::function<void(const char* data, size_t size)>& use);

}  // namespace svodag
