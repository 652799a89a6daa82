// texfuzz MODULE BUDGET_BYTES FILE...: each FILE read by the texture module in a forked child
// (RLIMIT_AS 4 GB, RLIMIT_CPU 30 s); prints file, status, wall, child's peak RSS, result.
#include <dlfcn.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <unistd.h>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <string>
#include "formats/texture_reader.h"  // g++ -I REPO
int main(int argc, char** argv) {
  void* h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
  if (!h) {
    fprintf(stderr, "%s\n", dlerror());
    return 1;
  }
  auto rd = (decltype(&svodag_read_texture_v2))dlsym(h, "svodag_read_texture_v2");
  uint64_t budget = strtoull(argv[2], nullptr, 10);
  for (int i = 3; i < argc; ++i) {
    int p[2];
    pipe(p);
    auto t0 = std::chrono::steady_clock::now();
    pid_t pid = fork();
    if (pid == 0) {
      close(p[0]);
      rlimit as{4000000000ull, 4000000000ull};
      setrlimit(RLIMIT_AS, &as);
      rlimit cpu{30, 30};
      setrlimit(RLIMIT_CPU, &cpu);
      rlimit core{0, 0};
      setrlimit(RLIMIT_CORE, &core);
      alarm(getenv("ALARM") ? atoi(getenv("ALARM")) : 60);
      int fd = open(argv[i], O_RDONLY);
      std::string path = "/proc/self/fd/" + std::to_string(fd);
      SvodagTextureImage img{};
      char err[512] = {};
      int r = rd(path.c_str(), budget, &img, err, sizeof err);
      char buf[700];
      double sum = 0;
      if (r == 0)
        for (size_t k = 0; k < size_t(img.width) * img.height * 3; ++k) sum += img.rgb[k];
      int n = snprintf(buf, sizeof buf, "%d\t%dx%d srgb=%d mean=%.4f\t%s", r, img.width, img.height,
                       img.encodedSrgb, r == 0 ? sum / (3.0 * img.width * img.height) : 0.0, err);
      for (int k = 0; k < n; ++k)
        if (buf[k] == '\n') buf[k] = ' ';
      write(p[1], buf, n);
      _exit(0);
    }
    close(p[1]);
    std::string out;
    char b[1024];
    ssize_t n;
    while ((n = read(p[0], b, sizeof b)) > 0) out.append(b, n);
    close(p[0]);
    int st;
    rusage ru;
    wait4(pid, &st, 0, &ru);
    double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    int sig = WIFSIGNALED(st) ? WTERMSIG(st) : 0;
    printf("%s\tsig=%d\t%.2f\t%ld\t%s\n", argv[i], sig, wall, ru.ru_maxrss, out.c_str());
    fflush(stdout);
  }
}
