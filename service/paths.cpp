#include "service/paths.h"

#include <fcntl.h>
#include <linux/openat2.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>

#include <climits>
#include <cstdlib>

namespace svodag::service {

bool isValidId(std::string_view id) {
  if (id.empty() || id.size() > 128 || id[0] == '.') return false;
  for (char c : id)
    if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-' || c == '.')) return false;
  return true;
}

int openBeneath(int dirFd, const std::string& name, int flags) {
  if (name.empty() || name.find('/') != std::string::npos) return errno = EINVAL, -1;
  open_how how{};
  how.flags = uint64_t(flags | O_NOFOLLOW | O_CLOEXEC);
  how.resolve = RESOLVE_BENEATH | RESOLVE_NO_SYMLINKS | RESOLVE_NO_MAGICLINKS;
  const long fd = ::syscall(SYS_openat2, dirFd, name.c_str(), &how, sizeof how);
  if (fd >= 0 || (errno != ENOSYS && errno != EPERM)) return int(fd);
  // No openat2 (or a seccomp filter refusing it): one component with
  // O_NOFOLLOW is just as safe.
  return ::openat(dirFd, name.c_str(), flags | O_NOFOLLOW | O_CLOEXEC);
}

std::string relativeTo(std::string text, const std::string& folder) {
  std::string bare = folder;
  while (bare.size() > 1 && bare.back() == '/') bare.pop_back();
  if (bare.size() <= 1) return text;  // "" or "/": nothing to take out
  auto nameCharacter = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-'; };
  std::string out;
  for (size_t at = 0;;) {
    const size_t hit = text.find(bare, at);
    if (hit == std::string::npos) return out + text.substr(at);
    const size_t end = hit + bare.size();
    out += text.substr(at, hit - at);
    if (end < text.size() && text[end] == '/') {
      at = end + 1;  // FOLDER/NAME: NAME
    } else if (end == text.size() || !nameCharacter(text[end])) {
      out += '.', at = end;  // the folder itself
    } else {
      out += bare, at = end;  // FOLDERx: another name that starts alike
    }
  }
}

namespace {

std::optional<std::string> realPath(const std::string& path) {
  char buffer[PATH_MAX];
  if (!::realpath(path.c_str(), buffer)) return std::nullopt;
  return std::string(buffer);
}

}  // namespace

ResolvedPath resolveUnder(const std::string& root, std::string_view relative) {
  ResolvedPath out;
  if (relative.empty()) return out.error = "empty path", out;
  if (relative.size() > 1024) return out.error = "path longer than 1024 bytes", out;
  if (relative.front() == '/') return out.error = "absolute paths are not allowed", out;
  size_t start = 0;
  while (start <= relative.size()) {
    const size_t slash = relative.find('/', start);
    const std::string_view part = relative.substr(start, slash == std::string_view::npos ? std::string_view::npos : slash - start);
    if (part.empty() || part == "." || part == "..") return out.error = "path component \"" + std::string(part) + "\" is not allowed", out;
    if (part.size() > 255) return out.error = "path component longer than 255 bytes", out;
    for (unsigned char c : part)
      if (c < 0x20 || c == 0x7f) return out.error = "control characters (or NUL) in the path", out;
    if (slash == std::string_view::npos) break;
    start = slash + 1;
  }
  const auto realRoot = realPath(root);
  if (!realRoot) return out.error = "the folder it is relative to is gone", out;
  const auto real = realPath(*realRoot + "/" + std::string(relative));
  if (!real) return out.kind = FailureKind::NotFound, out.error = "no such file", out;
  // Inside the root, after every symlink is followed.
  if (real->size() <= realRoot->size() + 1 || real->compare(0, realRoot->size(), *realRoot) != 0 || (*real)[realRoot->size()] != '/')
    return out.kind = FailureKind::NotFound, out.error = "no such file", out;
  struct stat st;
  if (::stat(real->c_str(), &st) != 0 || !S_ISREG(st.st_mode)) return out.kind = FailureKind::NotFound, out.error = "not a regular file", out;
  out.path = *real;
  return out;
}

}  // namespace svodag::service
