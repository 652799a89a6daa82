// svodag-texture-reader MODULE: the texture module's reader run in a process of its own, which
// readTextures starts bounded in memory (pipeline/texture.cpp): a decoder that crashes, loops
// or allocates what a corrupt header says ends this process, not the build. Standard input is
// a socket; each request on it is three uint64s, MAX_BYTES, CPU_SECONDS and WALL_SECONDS, with
// the image's descriptor (SCM_RIGHTS). The answer, on the same socket: an int32 result (0; 1 an
// error; 2 past MAX_BYTES), then int32 width, height, encodedSrgb and the width x height x 3
// floats, or a uint32 length and the error's text. The image may take CPU_SECONDS of CPU
// (RLIMIT_CPU) and WALL_SECONDS of wall time (SIGALRM: a decoder that waits for ever uses no
// CPU). The process ends at the end of its input.
#include <dlfcn.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <algorithm>
#include <cstring>
#include <string>

#include "core/child_limits.h"
#include "core/crash_point.h"
#include "formats/texture_reader.h"

namespace {

void put(const void* data, size_t n) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::write(0, p, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) ::_exit(3);  // the parent is gone
    p += w, n -= size_t(w);
  }
}

void putError(int32_t result, const std::string& text) {
  const uint32_t n = uint32_t(text.size());
  put(&result, sizeof result);
  put(&n, sizeof n);
  put(text.data(), n);
}

// The next request's budget, CPU and wall seconds, and descriptor; false at the end of the input.
bool nextRequest(uint64_t request[3], int& fd) {
  char control[CMSG_SPACE(sizeof(int))] = {};
  struct iovec io {
    request, 3 * sizeof(uint64_t)
  };
  struct msghdr message {};
  message.msg_iov = &io, message.msg_iovlen = 1;
  message.msg_control = control, message.msg_controllen = sizeof control;
  ssize_t r;
  while ((r = ::recvmsg(0, &message, MSG_WAITALL)) < 0 && errno == EINTR) {
  }
  if (r != ssize_t(3 * sizeof(uint64_t))) return false;
  const struct cmsghdr* c = CMSG_FIRSTHDR(&message);
  if (!c || c->cmsg_level != SOL_SOCKET || c->cmsg_type != SCM_RIGHTS) return false;
  std::memcpy(&fd, CMSG_DATA(c), sizeof fd);
  return true;
}

uint64_t cpuSecondsUsed() {
  struct rusage usage {};
  ::getrusage(RUSAGE_SELF, &usage);
  return uint64_t(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) + 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  // Ctrl-C at a terminal reaches the build's whole process group: the build stops this
  // process and says it was cancelled, where a reader killed by it was the image's error.
  ::signal(SIGINT, SIG_IGN);
  ::signal(SIGTERM, SIG_IGN);
  void* handle = ::dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
  const auto read = handle ? reinterpret_cast<decltype(&svodag_read_texture_v2)>(
                                 ::dlsym(handle, "svodag_read_texture_v2"))
                           : nullptr;
  const auto free = handle ? reinterpret_cast<decltype(&svodag_free_texture_v1)>(
                                 ::dlsym(handle, "svodag_free_texture_v1"))
                           : nullptr;
  uint64_t request[3];
  int fd = -1;
  while (nextRequest(request, fd)) {
    if (!read || !free) {
      putError(1, std::string(argv[1]) + ": cannot load the texture reader (" +
                      (handle ? "a function is missing" : std::string(::dlerror())) + ")");
      continue;
    }
    svodag::crashPoint("texture-reader-image");  // tests hold the reader here
    svodag::limitCpuSeconds(cpuSecondsUsed() + request[1]);
    ::alarm(unsigned(std::min<uint64_t>(request[2], 1u << 30)));
    SvodagTextureImage image{};
    char error[512] = {};
    const std::string path = "/proc/self/fd/" + std::to_string(fd);
    const int32_t result = int32_t(read(path.c_str(), request[0], &image, error, sizeof error));
    ::alarm(0);
    ::close(fd);
    if (result != 0) {
      putError(result, error);
      continue;
    }
    const int32_t header[4] = {0, image.width, image.height, image.encodedSrgb};
    put(header, sizeof header);
    svodag::crashPoint("texture-reader-answer");  // tests hold the reader mid-answer
    put(image.rgb, size_t(image.width) * size_t(image.height) * 3 * sizeof(float));
    free(&image);
  }
  return 0;
}
