// The bounds of a child process that reads a file nobody vouches for (an OpenVDB grid, a
// texture image): a library's parser may allocate what a corrupt size says, loop, or crash;
// in a child, each is that file's error and the build goes on.
#pragma once
#include <sys/types.h>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>

namespace svodag {

// The CPU floor of a reader: the environment variable `variable` when it is a whole number
// above 0 (tests use 1), else `fallback`.
uint64_t cpuFloorSeconds(const char* variable, uint64_t fallback);

// CPU seconds a reader may take: `floorSeconds` plus 1 s per 4 MiB of the file and per 16 MiB
// of the memory it may fill, each 10 times and more what a reader takes (docs/robustness.md).
uint64_t readerCpuSeconds(uint64_t floorSeconds, uint64_t fileBytes, uint64_t memoryBytes);

// In a child, between fork and its work (or exec): at most `addressSpaceBytes` of address
// space (a corrupt size fails an allocation instead of growing past it), SIGXCPU past
// `cpuSeconds` of CPU and SIGALRM at its alarm (neither ignored nor blocked, whatever the
// parent does: no signal is blocked), no core file; and SIGKILL when its
// `parent` (getpid() before the fork) ends, so a build killed with SIGKILL leaves no reader
// running on to its own limits (PR_SET_PDEATHSIG: it is the forking thread's end that counts,
// so the parent waits for the child on the thread that forked it). Async-signal-safe.
void limitChild(pid_t parent, uint64_t addressSpaceBytes, uint64_t cpuSeconds);

// In a child, between fork and its work (or exec): every descriptor from 3 up closed but
// `keep` (-1: none), so that a reader holds none that its parent inherited without FD_CLOEXEC
// (a shell's redirection, a caller's lock); the caller places 0 to 2 (stdout on /dev/null: its
// parent's may be a pipe that a caller reads to the end). Async-signal-safe.
void closeInheritedDescriptors(int keep);

// In the parent, before it starts a child whose wait status it reads: SIGCHLD to its default
// if it was ignored (SIG_IGN passes across exec from whoever started this process), where
// the kernel reaped each child itself and waitpid found no status: a reader killed by a signal
// read as "exit status 0", a build killed by the service's time limit as one that succeeded.
void keepChildStatuses();

// From here on SIGXCPU ends the process past `seconds` of CPU in all.
void limitCpuSeconds(uint64_t seconds);

// Reads `n` bytes of a reader child's answer from its pipe or socket: the count read, which is
// `n` unless the stream ended first (the child ended or crashed), or -1 when a read failed
// (errno says why). With `whileWaiting`, each read waits for bytes a tenth of a second at a
// time and calls it between (it may throw: a build stopped while its child is held, before or
// in the middle of an answer, kills the child there instead of waiting on it).
ssize_t readFromChild(int fd, void* data, size_t n,
                      const std::function<void()>& whileWaiting = nullptr);

// How a reader child that did not exit 0 ended, in words: "the reader ran past its CPU time
// limit of N s<cpuWhat>: a loop in a corrupt file", "the reader was killed by signal 11
// (SIGSEGV)", "the reader stopped early with exit status 3".
std::string describeChildEnd(int status, uint64_t cpuSeconds, const std::string& cpuWhat);

}  // namespace svodag
