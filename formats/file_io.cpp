#include "formats/file_io.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <vector>

#include "core/error.h"

namespace svodag {

namespace {

[[noreturn]] void ioFailure(const std::string& path, const std::string& action, int err) {
  throw Error(ErrorKind::Io, path + ": " + action + ": " + std::strerror(err) +
                                 (err == ENOSPC ? " (the disk is full; nothing was replaced)" : ""));
}

}  // namespace

AtomicFileWriter::AtomicFileWriter(std::string path) : path_(std::move(path)) {
  temporaryPath_ = path_ + ".tmp-" + std::to_string(::getpid());
  fd_ = ::open(temporaryPath_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) ioFailure(temporaryPath_, "cannot create", errno);
}

AtomicFileWriter::~AtomicFileWriter() {
  if (fd_ >= 0) {
    ::close(fd_);
    ::unlink(temporaryPath_.c_str());
  }
}

void AtomicFileWriter::write(const void* data, size_t bytes) {
  const char* p = static_cast<const char*>(data);
  while (bytes > 0) {
    const ssize_t n = ::write(fd_, p, bytes);
    if (n < 0) {
      if (errno == EINTR) continue;
      ioFailure(path_, "write failed at byte " + std::to_string(written_), errno);
    }
    p += n;
    bytes -= static_cast<size_t>(n);
    written_ += static_cast<uint64_t>(n);
  }
}

void AtomicFileWriter::padTo(uint64_t offset) {
  static const char zeros[64] = {};
  while (written_ < offset) write(zeros, static_cast<size_t>(std::min<uint64_t>(sizeof zeros, offset - written_)));
}

void AtomicFileWriter::commit() {
  if (::fsync(fd_) != 0) ioFailure(path_, "flush to disk failed", errno);
  if (::close(fd_) != 0) {
    fd_ = -1;
    ::unlink(temporaryPath_.c_str());
    ioFailure(path_, "close failed", errno);
  }
  fd_ = -1;
  if (::rename(temporaryPath_.c_str(), path_.c_str()) != 0) {
    const int err = errno;
    ::unlink(temporaryPath_.c_str());
    ioFailure(path_, "cannot rename the finished file into place", err);
  }
  // The rename itself is durable only once the directory is flushed.
  const std::string dir = std::filesystem::path(path_).parent_path().string();
  const int dirFd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dirFd >= 0) {
    ::fsync(dirFd);
    ::close(dirFd);
  }
}

}  // namespace svodag
