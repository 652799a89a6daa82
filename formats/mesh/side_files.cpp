#include "formats/mesh/side_files.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "formats/mesh/readers.h"

namespace svodag {

namespace {

// The real path of `path` (every symlink followed), or "" with errno set.
std::string realPath(const std::string& path) {
  char* resolved = ::realpath(path.c_str(), nullptr);
  if (!resolved) return "";
  std::string out(resolved);
  std::free(resolved);
  return out;
}

// `path` (a real path) is `folder` (a real path) or lies beneath it.
bool isBeneath(const std::string& path, const std::string& folder) {
  if (folder == "/") return true;
  return path.size() > folder.size() && path.compare(0, folder.size(), folder) == 0 &&
         path[folder.size()] == '/';
}

}  // namespace

std::string resolveSideFile(std::string_view name, const std::string& folder,
                            const std::string& under, const std::string& place) {
  const std::filesystem::path named{std::string(name)};
  if (under.empty()) return named.is_absolute() ? named.string() : (folder / named).string();
  const std::string at = place + ": side file " + std::string(name) + ": ";
  if (named.is_absolute()) throwInputError(at + "absolute (side files are confined to a folder)");
  for (const auto& part : named)
    if (part == "..") throwInputError(at + "names .. (side files are confined to a folder)");
  const std::string path = (std::filesystem::path(folder) / named).string();
  const std::string root = realPath(under);
  if (root.empty())
    throwInputError(at + "the folder of side files " + under + ": " + std::strerror(errno));
  const std::string real = realPath(path);
  if (real.empty()) {
    if (errno == ENOENT) return path;  // missing: the reader's words
    throwInputError(at + std::strerror(errno));
  }
  if (!isBeneath(real, root))
    throwInputError(at + "resolves outside the folder side files are confined to (a symlink?)");
  struct stat info {};
  if (::stat(real.c_str(), &info) != 0 || !S_ISREG(info.st_mode))
    throwInputError(at + "not a regular file" +
                    (S_ISFIFO(info.st_mode)  ? " (a FIFO)"
                     : S_ISDIR(info.st_mode) ? " (a folder)"
                                             : ""));
  return path;
}

bool isSideFileUnder(const std::string& path, const std::string& under) {
  const std::string root = realPath(under), real = realPath(path);
  struct stat info {};
  return !root.empty() && !real.empty() && isBeneath(real, root) &&
         ::stat(real.c_str(), &info) == 0 && S_ISREG(info.st_mode);
}

int openSideFile(const std::string& path, const std::string& under, const std::string& place) {
  const std::string at = place + ": side file " + path + ": ";
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_NOCTTY | O_CLOEXEC);
  if (fd < 0) throwInputError(at + std::strerror(errno));
  struct stat info {};
  std::string why;
  if (::fstat(fd, &info) != 0 || !S_ISREG(info.st_mode)) {
    why = std::string("not a regular file") + (S_ISFIFO(info.st_mode) ? " (a FIFO)" : "");
  } else if (!under.empty()) {
    const std::string root = realPath(under);
    const std::string real = realPath("/proc/self/fd/" + std::to_string(fd));  // what was opened
    if (root.empty() || real.empty() || !isBeneath(real, root))
      why = "resolves outside the folder side files are confined to (a symlink?)";
  }
  if (why.empty()) return fd;
  ::close(fd);
  throwInputError(at + why);
}

}  // namespace svodag
