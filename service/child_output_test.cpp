#include "service/child_output.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <string>

namespace svodag {
namespace {

struct Child {
  pid_t pid = -1;
  int out = -1;  // its stdout and stderr
};

// `sh -c script` with its output on a pipe.
Child spawn(const char* script) {
  int fds[2];
  EXPECT_EQ(::pipe2(fds, O_CLOEXEC), 0);
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(fds[1], 1);
    ::dup2(fds[1], 2);
    ::execl("/bin/sh", "sh", "-c", script, static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::close(fds[1]);
  return {pid, fds[0]};
}

int reap(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return status;
}

TEST(ChildOutput, EveryByteUntilTheChildCloses) {
  const Child child =
      spawn("i=0; while [ $i -lt 2000 ]; do echo line$i; i=$((i+1)); done; echo err >&2");
  std::string text;
  EXPECT_FALSE(readChildOutput(child.out, child.pid, 60,
                               [&](const char* d, size_t n) { text.append(d, n); }));
  ::close(child.out);
  EXPECT_EQ(reap(child.pid), 0);
  std::string expected;
  for (int i = 0; i < 2000; ++i) expected += "line" + std::to_string(i) + "\n";
  EXPECT_EQ(text, expected + "err\n");  // more than one chunk, in order
}

TEST(ChildOutput, AChildPastItsTimeIsKilled) {
  // Stopped for good: only the limit ends it.
  const Child child = spawn("echo before; kill -STOP $$");
  std::string text;
  EXPECT_TRUE(readChildOutput(child.out, child.pid, 1,
                              [&](const char* d, size_t n) { text.append(d, n); }));
  ::close(child.out);
  const int status = reap(child.pid);
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
  EXPECT_EQ(text, "before\n");
}

TEST(ChildOutput, NoLimitWaitsForTheEnd) {
  const Child child = spawn("printf abc");
  std::string text;
  EXPECT_FALSE(readChildOutput(child.out, child.pid, 0,
                               [&](const char* d, size_t n) { text.append(d, n); }));
  ::close(child.out);
  reap(child.pid);
  EXPECT_EQ(text, "abc");
}

}  // namespace
}  // namespace svodag
