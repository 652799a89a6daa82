#include "service/viewer.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "core/error.h"
#include "service/catalog.h"
#include "service/paths.h"

namespace svodag::service {

namespace {

// A viewer file larger than this is not one of its files.
constexpr off_t kMaxFileBytes = off_t{4} << 20;

// The page loads only its own scripts, shaders and pictures, talks only to
// this server, and evaluates no strings as code (no 'unsafe-eval', no
// inline script).
constexpr const char* kPagePolicy =
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
    "connect-src 'self'; "
    "base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

struct Extension {
  const char* suffix;
  const char* contentType;
};
constexpr Extension kExtensions[] = {
    {".html", "text/html; charset=utf-8"},
    {".js", "text/javascript; charset=utf-8"},
    {".css", "text/css; charset=utf-8"},
    {".glsl", "text/plain; charset=utf-8"},
    {".png", "image/png"},
    {".svg", "image/svg+xml"},
};

// One component of [a-z0-9_.-], not starting with '.', no "..", with a
// known extension: its Content-Type, else nullptr.
const char* contentTypeOf(const std::string& name) {
  if (name.empty() || name.size() > 64 || name[0] == '.' || name.find("..") != std::string::npos)
    return nullptr;
  for (char c : name)
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-' || c == '.'))
      return nullptr;
  for (const Extension& e : kExtensions) {
    const size_t n = std::strlen(e.suffix);
    if (name.size() > n && name.compare(name.size() - n, n, e.suffix) == 0) return e.contentType;
  }
  return nullptr;
}

ViewerReply failure(FailureKind kind, std::string message) {
  return {Failure{kind, std::move(message)}, "", "", {}};
}

}  // namespace

ViewerFiles::ViewerFiles(const std::string& directory) {
  if (directory.empty()) return;
  directoryFd_ = ::open(directory.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (directoryFd_ < 0)
    throw Error(ErrorKind::Usage, "--web " + directory + ": cannot open the viewer's folder (" +
                                      std::strerror(errno) + ")");
}

ViewerFiles::~ViewerFiles() {
  if (directoryFd_ >= 0) ::close(directoryFd_);
}

std::optional<std::string> ViewerFiles::routeOf(const std::string& url) {
  if (url == "/") return "/";
  if (url.rfind("/view/", 0) == 0) return "/view/{id}";
  if (url.rfind("/web/", 0) == 0) return "/web/{name}";
  return std::nullopt;
}

ViewerReply ViewerFiles::answer(const std::string& url, Catalog& catalog) const {
  if (url == "/") return file("index.html");
  if (url.rfind("/view/", 0) == 0) {
    const std::string id = url.substr(6);
    if (!isValidId(id))
      return failure(FailureKind::BadName,
                     "not a valid DAG id (1..128 of A-Z a-z 0-9 _ . -, not starting with '.')");
    Failure why;
    if (!catalog.find(id, &why)) return failure(why.kind, dagFailureMessage(id, why));
    return file("view.html");
  }
  return file(url.substr(5));  // "/web/"
}

ViewerReply ViewerFiles::file(const std::string& name) const {
  const char* type = contentTypeOf(name);
  if (!type)
    return failure(
        FailureKind::NotFound,
        "not a viewer file's name (a-z 0-9 _ . -, ending .html .js .css .glsl .png or .svg)");
  if (directoryFd_ < 0)
    return failure(FailureKind::NotFound, "the viewer is not installed with this server (--web)");
  // Non-blocking: a FIFO put in the folder holds nothing.
  const int fd = openBeneath(directoryFd_, name, O_RDONLY | O_NONBLOCK);
  if (fd < 0) return failure(FailureKind::NotFound, "no viewer file " + name);
  struct stat st;
  std::string body;
  const bool regular = ::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && st.st_size <= kMaxFileBytes;
  if (regular) {
    body.resize(size_t(st.st_size));
    size_t got = 0;
    while (got < body.size()) {
      const ssize_t n = ::pread(fd, body.data() + got, body.size() - got, off_t(got));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;
      got += size_t(n);
    }
    body.resize(got);
  }
  ::close(fd);
  if (!regular) return failure(FailureKind::NotFound, "no viewer file " + name);
  ViewerReply reply{std::nullopt,
                    type,
                    std::move(body),
                    {{"X-Content-Type-Options", "nosniff"}, {"Cache-Control", "no-cache"}}};
  if (name.size() > 5 && name.compare(name.size() - 5, 5, ".html") == 0) {
    reply.headers.emplace_back("Content-Security-Policy", kPagePolicy);
    reply.headers.emplace_back("Referrer-Policy", "no-referrer");
  }
  return reply;
}

}  // namespace svodag::service
