#include "pipeline/texture.h"

#include <fcntl.h>
#include <sys/socket.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <limits.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <cmath>
#include <filesystem>
#include <map>
#include <optional>

#include "core/child_limits.h"
#include "core/cpu_features.h"
#include "core/error.h"
#include "core/interrupter.h"
#include "formats/mesh/side_files.h"

namespace svodag {

Texture::Texture(int width, int height, std::vector<float> rgb, WrapMode wrapU, WrapMode wrapV)
    : wrapU_(wrapU), wrapV_(wrapV) {
  auto levels = std::make_shared<std::vector<Level>>();
  levels->push_back({width, height, std::move(rgb)});
  // Each level the mean of 2x2 texels of the one below (a last odd row or column counts twice).
  while (levels->back().width > 1 || levels->back().height > 1) {
    const Level& below = levels->back();
    Level up{std::max(1, below.width / 2), std::max(1, below.height / 2), {}};
    up.rgb.resize(size_t(up.width) * size_t(up.height) * 3);
    for (int y = 0; y < up.height; ++y)
      for (int x = 0; x < up.width; ++x)
        for (int k = 0; k < 3; ++k) {
          float sum = 0;
          for (int dy = 0; dy < 2; ++dy)
            for (int dx = 0; dx < 2; ++dx) {
              const int sx = std::min(below.width - 1, 2 * x + dx),
                        sy = std::min(below.height - 1, 2 * y + dy);
              sum += below.rgb[(size_t(sy) * size_t(below.width) + size_t(sx)) * 3 + size_t(k)];
            }
          up.rgb[(size_t(y) * size_t(up.width) + size_t(x)) * 3 + size_t(k)] = sum / 4;
        }
    levels->push_back(std::move(up));
  }
  levels_ = std::move(levels);
}

Texture::Texture(const Texture& texels, WrapMode wrapU, WrapMode wrapV)
    : levels_(texels.levels_), wrapU_(wrapU), wrapV_(wrapV) {}

uint64_t Texture::bytes() const {
  uint64_t total = 0;
  for (const Level& level : *levels_) total += level.rgb.size() * sizeof(float);
  return total;
}

namespace {

// The texel index of coordinate t (in texels, centres at i + 1/2) under a wrap mode.
[[gnu::always_inline]] inline int wrapTexel(int64_t i, int size, WrapMode mode) {
  if (i >= 0 && i < size) return int(i);  // what every mode gives inside, without a division
  switch (mode) {
    case WrapMode::Clamp:
      return int(std::clamp<int64_t>(i, 0, size - 1));
    case WrapMode::Mirror: {
      const int64_t period = 2 * int64_t(size), m = ((i % period) + period) % period;
      return int(m < size ? m : period - 1 - m);
    }
    case WrapMode::Repeat:
      break;
  }
  return int(((i % size) + size) % size);
}

}  // namespace

// Inlined into sample (and so built for its targets).
[[gnu::always_inline]] inline LinearRgb Texture::bilinear(const Level& level, double u,
                                                          double v) const {
  // Far coordinates are reduced first: the texel arithmetic stays exact in int64.
  auto reduce = [](double t, WrapMode mode) {
    if (mode == WrapMode::Clamp) return std::clamp(t, -1.0, 2.0);
    return t - 2 * std::floor(t / 2);  // the period of Repeat and Mirror divides 2
  };
  const double x = reduce(u, wrapU_) * level.width - 0.5,
               y = (1 - reduce(v, wrapV_)) * level.height - 0.5;
  const double fx = std::floor(x), fy = std::floor(y);
  const double ax = x - fx, ay = y - fy;
  const int x0 = wrapTexel(int64_t(fx), level.width, wrapU_),
            x1 = wrapTexel(int64_t(fx) + 1, level.width, wrapU_);
  const int y0 = wrapTexel(int64_t(fy), level.height, wrapV_),
            y1 = wrapTexel(int64_t(fy) + 1, level.height, wrapV_);
  auto at = [&](int tx, int ty, int k) {
    return double(level.rgb[(size_t(ty) * size_t(level.width) + size_t(tx)) * 3 + size_t(k)]);
  };
  LinearRgb out;
  for (int k = 0; k < 3; ++k)
    out[size_t(k)] = float((1 - ay) * ((1 - ax) * at(x0, y0, k) + ax * at(x1, y0, k)) +
                           ay * ((1 - ax) * at(x0, y1, k) + ax * at(x1, y1, k)));
  return out;
}

// Two builds (core/cpu_features.h): x86-64-v2 rounds floor in one
// instruction where the baseline calls libm; every number is the baseline's.
SVODAG_BUILT_FOR_X86_64_V2 LinearRgb Texture::sample(double u, double v, double level) const {
  const std::vector<Level>& levels = *levels_;
  level = std::clamp(level, 0.0, double(levels.size() - 1));
  const int lo = int(std::floor(level));
  const double t = level - lo;
  const LinearRgb a = bilinear(levels[size_t(lo)], u, v);
  if (t == 0 || lo + 1 >= int(levels.size())) return a;
  const LinearRgb b = bilinear(levels[size_t(lo) + 1], u, v);
  return {float((1 - t) * a[0] + t * b[0]), float((1 - t) * a[1] + t * b[1]),
          float((1 - t) * a[2] + t * b[2])};
}

std::string defaultTextureReaderPath() {
  char self[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", self, sizeof self - 1);
  const std::string name = "libsvodag_texture_reader.so";
  if (n <= 0) return name;
  self[n] = 0;
  // Beside the executable (the build tree, the Python package), else in the lib folder beside
  // its bin folder (an install of bin/ and lib/: the container image, whose textured builds
  // failed "cannot load the texture reader"). Neither: the first, which the error names.
  const std::filesystem::path bin = std::filesystem::path(self).parent_path();
  const std::filesystem::path beside = bin / name, installed = bin.parent_path() / "lib" / name;
  std::error_code error;
  if (!std::filesystem::exists(beside, error) && std::filesystem::exists(installed, error))
    return installed.string();
  return beside.string();
}

namespace {

// The CPU floor of an image in the reader process (core/child_limits.h adds to it by the file's
// size and the memory it may fill; its wall time is ten times that), and the process's address
// space before any texel: OpenImageIO and what it loads map 668 MiB
// (`svodag-texture-reader` after a 32 x 24 PNG: VmPeak).
// SVODAG_TEXTURE_CPU_SECONDS sets the floor (tests use 1).
constexpr uint64_t kReaderCpuFloorSeconds = 60;
// Its wall time: ten times its CPU, at least 10 minutes (a machine shared by other work gives
// a reader a share of a core, and the CPU limit is the one a loop meets); a reader that waits
// for ever (a Photoshop file's thumbnail waited for a lock the probe held) is ended by it,
// never a build or a service's job that hangs.
constexpr uint64_t kReaderWallPerCpuSecond = 10;
constexpr uint64_t kReaderWallFloorSeconds = 600;
constexpr uint64_t kReaderBaseBytes = uint64_t{1} << 30;

// An image's answer from the reader process.
struct Decoded {
  int32_t result = 1;  // 0: decoded, 1: an error, 2: past the budget
  std::string error;
  int32_t width = 0, height = 0, encodedSrgb = 0;
  std::vector<float> rgb;
};

// The reader module run in a process of its own (formats/texture_reader_main.cpp), started
// bounded in memory: its libraries, then twice the `budgetBytes` the textures may take (a
// decoder's copy beside its texels). A decoder that crashes, loops or allocates what a corrupt
// header says (an OpenEXR attribute "of 2 GiB": 2.1 GB resident in the build before the
// image's size was known) ends that process, and the texture is an error naming it; its
// answers are checked. One process reads every image of a build, handed over by descriptor.
class ReaderProcess {
 public:
  ReaderProcess(const std::string& readerPath, uint64_t budgetBytes)
      : helper_(
            (std::filesystem::path(readerPath).parent_path() / "svodag-texture-reader").string()) {
    int pair[2];
    if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, pair) != 0)
      throwIoError(helper_, "cannot start the texture reader (socketpair)", errno);
    const uint64_t addressSpace = kReaderBaseBytes + 2 * std::min(budgetBytes, uint64_t{1} << 60);
    char* const argv[] = {const_cast<char*>(helper_.c_str()), const_cast<char*>(readerPath.c_str()),
                          nullptr};
    // Its stdout: the build's may be a pipe that its caller reads to the end.
    const int devNull = ::open("/dev/null", O_WRONLY | O_CLOEXEC);
    keepChildStatuses();
    const pid_t parent = ::getpid();
    pid_ = devNull < 0 ? -1 : ::fork();
    if (pid_ < 0) {
      const int err = errno;
      ::close(pair[0]), ::close(pair[1]);
      if (devNull >= 0) ::close(devNull);
      throwIoError(helper_,
                   std::string("cannot start the texture reader (") +
                       (devNull < 0 ? "/dev/null" : "fork") + ")",
                   err);
    }
    if (pid_ == 0) {  // async-signal-safe calls only, up to the exec
      if (::dup2(pair[1], 0) < 0 || ::dup2(devNull, 1) < 0) ::_exit(127);
      closeInheritedDescriptors(-1);  // its socket, stderr and the images it is handed
      limitChild(parent, addressSpace, kReaderCpuFloorSeconds);
      ::execv(helper_.c_str(), argv);
      ::_exit(127);
    }
    ::close(pair[1]);
    ::close(devNull);
    socket_ = pair[0];
  }
  ReaderProcess(const ReaderProcess&) = delete;
  ReaderProcess& operator=(const ReaderProcess&) = delete;
  ~ReaderProcess() {
    ::close(socket_);
    if (pid_ > 0) end();
  }

  // The image open as `fd`, at most `maxBytes` of texels with their pyramid; `where` names it.
  // Stopped by `stop` while the reader works: the reader is killed and the build cancelled.
  Decoded decode(int fd, uint64_t maxBytes, const std::string& where, const Interrupter& stop) {
    struct stat file {};
    ::fstat(fd, &file);
    // The memory it may fill: the texels left of the budget, at most the largest texture's.
    const uint64_t cpuSeconds =
        readerCpuSeconds(cpuFloorSeconds("SVODAG_TEXTURE_CPU_SECONDS", kReaderCpuFloorSeconds),
                         uint64_t(std::max<off_t>(file.st_size, 0)),
                         std::min(maxBytes, textureBytes(kMaxTextureTexels, 1)));
    const uint64_t wallSeconds =
        std::max(kReaderWallFloorSeconds, kReaderWallPerCpuSecond * cpuSeconds);
    uint64_t request[3] = {maxBytes, cpuSeconds, wallSeconds};
    char control[CMSG_SPACE(sizeof(int))] = {};
    struct iovec io {
      request, sizeof request
    };
    struct msghdr message {};
    message.msg_iov = &io, message.msg_iovlen = 1;
    message.msg_control = control, message.msg_controllen = sizeof control;
    struct cmsghdr* c = CMSG_FIRSTHDR(&message);
    c->cmsg_level = SOL_SOCKET, c->cmsg_type = SCM_RIGHTS, c->cmsg_len = CMSG_LEN(sizeof(int));
    std::memcpy(CMSG_DATA(c), &fd, sizeof fd);
    ssize_t sent;
    while ((sent = ::sendmsg(socket_, &message, MSG_NOSIGNAL)) < 0 && errno == EINTR) {
    }
    Decoded d;
    bool complete = false;
    std::string fault;
    // Each wait for the answer, its first bytes or the rest, looks at `stop`: a decoder caught in
    // a loop holds the reader until its CPU limit (minutes), a reader stopped mid-answer for
    // ever, and SIGTERM or Ctrl-C must stop the build now, its work kept. A signal's handler
    // may run on any of the build's threads, so the wait does not count on being interrupted.
    const auto cancelIfStopped = [&] {
      if (!stop.interrupted()) return;
      end();
      stop.check("while reading " + where);
    };
    // False unless all n bytes came (the stream ended first, or a read failed).
    const auto readFully = [&](int from, void* data, size_t n) {
      return readFromChild(from, data, n, cancelIfStopped) == ssize_t(n);
    };
    if (sent == ssize_t(sizeof request) && readFully(socket_, &d.result, sizeof d.result)) {
      if (d.result == 0) {
        int32_t size[3] = {};
        if (readFully(socket_, size, sizeof size)) {
          d.width = size[0], d.height = size[1], d.encodedSrgb = size[2];
          if (!isTextureSize(d.width, d.height) || textureBytes(d.width, d.height) > maxBytes ||
              (d.encodedSrgb != 0 && d.encodedSrgb != 1)) {
            fault = "an image of " + std::to_string(d.width) + " x " + std::to_string(d.height) +
                    " texels, which it was not to send";
          } else {
            d.rgb.resize(size_t(d.width) * size_t(d.height) * 3);
            complete = readFully(socket_, d.rgb.data(), d.rgb.size() * sizeof(float));
            for (float value : d.rgb)
              if (!(value >= 0 && value <= 1)) fault = "a value outside [0, 1]";
          }
        }
      } else if (d.result == 1 || d.result == 2) {
        uint32_t n = 0;
        if (readFully(socket_, &n, sizeof n) && n <= 4096) {
          d.error.resize(n);
          complete = readFully(socket_, d.error.data(), n);
        }
      }
    }
    if (complete && fault.empty()) return d;
    // The process is no use after this image: it ended, or broke its own rules.
    const int status = end();
    stop.check("while reading " + where);  // a cancel, not the image's fault
    if (WIFEXITED(status) && WEXITSTATUS(status) == 127)
      throw Error(ErrorKind::Usage, helper_ +
                                        ": cannot start the texture reader; `ninja -C build "
                                        "svodag` builds it beside svodag");
    if (!fault.empty()) throw Error(ErrorKind::Input, where + ": the texture reader sent " + fault);
    const bool alarmed = WIFSIGNALED(status) && WTERMSIG(status) == SIGALRM;
    throw Error(ErrorKind::Input,
                where + ": " +
                    (alarmed ? "the reader ran past its wall time limit of " +
                                   std::to_string(wallSeconds) + " s to read it: it waited for ever"
                             : describeChildEnd(status, cpuSeconds, " to read it")));
  }

 private:
  // Kills the reader and waits for it: its wait status.
  int end() {
    ::kill(pid_, SIGKILL);
    int status = 0;
    while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
    }
    pid_ = -1;
    return status;
  }

  std::string helper_;
  pid_t pid_ = -1;
  int socket_ = -1;
};

// `reason` with each name of a descriptor's /proc path (OpenImageIO's messages name the file
// it was given) replaced by `path`.
std::string namingTheFile(std::string reason, const std::string& path) {
  const std::string proc = "/proc/self/fd/";
  for (size_t at = reason.find(proc); at != std::string::npos; at = reason.find(proc, at)) {
    size_t end = at + proc.size();
    while (end < reason.size() && std::isdigit(static_cast<unsigned char>(reason[end]))) ++end;
    reason.replace(at, end - at, path);
    at += path.size();
  }
  return reason;
}

}  // namespace

std::vector<Texture> readTextures(const std::vector<TextureRef>& refs,
                                  const std::string& readerPath, const std::string& sideFilesUnder,
                                  const TextureBudget& budget, const Interrupter& stop) {
  std::vector<Texture> textures;
  const bool needsReader =
      std::any_of(refs.begin(), refs.end(), [](const TextureRef& r) { return !r.decoded; });
  if (needsReader && ::access(readerPath.c_str(), R_OK) != 0)
    throw Error(ErrorKind::Usage, readerPath + ": cannot load the texture reader (" +
                                      std::strerror(errno) +
                                      "); `ninja -C build svodag` builds it beside svodag");
  uint64_t used = 0;                     // Texture::bytes() of those read
  std::optional<ReaderProcess> process;  // started at the first file
  // The texture made first from each image (its decoded texels, or its file): later refs of it
  // share its texels under their own wrap modes, charged nothing more.
  std::map<const void*, size_t> ofDecoded;
  std::map<std::string, size_t> ofFile;
  for (const TextureRef& ref : refs) {
    const auto made = ref.decoded ? ofDecoded.find(ref.decoded.get()) : ofDecoded.end();
    const auto read = ref.decoded ? ofFile.end() : ofFile.find(ref.path);
    if (made != ofDecoded.end() || read != ofFile.end()) {
      const Texture& first = textures[made != ofDecoded.end() ? made->second : read->second];
      textures.emplace_back(first, ref.wrapU, ref.wrapV);
      continue;
    }
    if (ref.decoded)
      ofDecoded.emplace(ref.decoded.get(), textures.size());
    else
      ofFile.emplace(ref.path, textures.size());
    if (ref.decoded) {
      if (textureBytes(ref.width, ref.height) > budget.bytes - std::min(used, budget.bytes))
        throwTexturePastBudget(ref.place + ": texture " + ref.path,
                               textureSizeWords(ref.width, ref.height), used, budget);
      textures.emplace_back(ref.width, ref.height, *ref.decoded, ref.wrapU, ref.wrapV);
      used += textures.back().bytes();
      continue;
    }
    const int fd = openSideFile(ref.path, sideFilesUnder, ref.place + ": texture");
    // What is left of the budget, checked from the file's header before its texels are decoded.
    const uint64_t left = budget.bytes - std::min(used, budget.bytes);
    const std::string where = ref.place + ": texture " + ref.path;
    Decoded image;
    try {
      if (!process) process.emplace(readerPath, budget.bytes);
      image = process->decode(fd, left, where, stop);
    } catch (...) {
      ::close(fd);
      throw;
    }
    ::close(fd);
    if (image.result == 2) throwTexturePastBudget(where, image.error, used, budget);
    if (image.result != 0)
      throw Error(ErrorKind::Input, where + ": " + namingTheFile(image.error, ref.path));
    std::vector<float> rgb = std::move(image.rgb);
    if (image.encodedSrgb)
      for (float& c : rgb) c = srgbToLinear(c);
    textures.emplace_back(image.width, image.height, std::move(rgb), ref.wrapU, ref.wrapV);
    used += textures.back().bytes();
  }
  return textures;
}

}  // namespace svodag
