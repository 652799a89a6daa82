#include "formats/file_io.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <signal.h>

#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <vector>

#include "core/crash_point.h"
#include "core/error.h"
#include "formats/xxh3_stream.h"

namespace svodag {

namespace {

// What a file is when it is not a regular one, for the refusal.
const char* fileKind(mode_t mode) {
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISDIR(mode)) return "a directory";
  if (S_ISSOCK(mode)) return "a socket";
  return "not a file";
}

[[noreturn]] void refuseNonRegular(const std::string& path, mode_t mode) {
  throw Error(ErrorKind::Io, path + ": not a regular file (" + fileKind(mode) + ")");
}

int64_t mtimeNsOf(const struct stat& st) {
  return int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
}

}  // namespace

int openRegularFile(const std::string& path, struct stat& st) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    // A socket cannot be opened at all (ENXIO): say what it is.
    if (err == ENXIO && ::stat(path.c_str(), &st) == 0 && !S_ISREG(st.st_mode))
      refuseNonRegular(path, st.st_mode);
    throwIoError(path, "cannot open for reading", err);
  }
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    throwIoError(path, "cannot read its status", err);
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    refuseNonRegular(path, st.st_mode);
  }
  const int flags = ::fcntl(fd, F_GETFL);
  if (flags < 0 || ::fcntl(fd, F_SETFL, flags & ~O_NONBLOCK) != 0) {
    const int err = errno;
    ::close(fd);
    throwIoError(path, "cannot open for reading", err);
  }
  return fd;
}

InputFile::InputFile(std::string path) : path_(std::move(path)) {
  struct stat st {};
  fd_ = openRegularFile(path_, st);
  bytes_ = uint64_t(st.st_size);
  mtimeNs_ = mtimeNsOf(st);
  device_ = uint64_t(st.st_dev);
  inode_ = uint64_t(st.st_ino);
}

InputFile::InputFile(InputFile&& other) noexcept { *this = std::move(other); }

InputFile& InputFile::operator=(InputFile&& other) noexcept {
  std::swap(path_, other.path_);
  std::swap(fd_, other.fd_);
  std::swap(bytes_, other.bytes_);
  std::swap(mtimeNs_, other.mtimeNs_);
  std::swap(device_, other.device_);
  std::swap(inode_, other.inode_);
  std::swap(firstChecksum_, other.firstChecksum_);
  return *this;
}

InputFile::~InputFile() {
  if (fd_ >= 0) ::close(fd_);
}

uint64_t InputFile::checksum() const {
  Xxh3Stream state;
  readDescriptorInChunks(fd_, path_,
                         [&](const char* data, size_t bytes) { state.update(data, bytes); });
  const uint64_t sum = state.digest();
  if (!firstChecksum_) firstChecksum_ = sum;
  return sum;
}

std::string InputFile::changeSinceOpened() const {
  struct stat now {};
  if (::fstat(fd_, &now) != 0)
    return std::string("cannot read its status: ") + std::strerror(errno);
  if (uint64_t(now.st_size) != bytes_)
    return "its size changed from " + std::to_string(bytes_) + " to " +
           std::to_string(uint64_t(now.st_size)) + " bytes";
  if (mtimeNsOf(now) != mtimeNs_) return "it was modified";
  struct stat atPath {};
  if (::stat(path_.c_str(), &atPath) != 0) return "it was removed or renamed";
  if (uint64_t(atPath.st_dev) != device_ || uint64_t(atPath.st_ino) != inode_)
    return "it was replaced: its path names another file now";
  // Written in place with its size and time kept: only its bytes tell.
  if (firstChecksum_) {
    const uint64_t first = *firstChecksum_;
    if (const uint64_t now = checksum(); now != first)
      return "its bytes changed: XXH3 " + hex64(first) + " when opened, " + hex64(now) + " now";
  }
  return "";
}

uint64_t readDescriptorInChunks(int fd, const std::string& path,
                                const std::function<void(const char*, size_t)>& use) {
  std::vector<char> buffer(size_t{1} << 20);
  uint64_t offset = 0;
  for (;;) {
    const ssize_t n = ::pread(fd, buffer.data(), buffer.size(), off_t(offset));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) throwIoError(path, "read failed at byte " + std::to_string(offset), errno);
    if (n == 0) break;
    use(buffer.data(), size_t(n));
    offset += uint64_t(n);
  }
  return offset;
}

uint64_t readFileInChunks(const std::string& path,
                          const std::function<void(const char*, size_t)>& use) {
  const InputFile file(path);
  return readDescriptorInChunks(file.fd(), path, use);
}

uint64_t fileChecksum(const std::string& path) { return InputFile(path).checksum(); }

uint64_t fileBytes(const std::string& path) {
  std::error_code error;
  const uint64_t bytes = std::filesystem::file_size(path, error);
  crashPoint("file-size", error);
  if (error) throwIoError(path, "cannot read its size", error);
  return bytes;
}

void readExactlyAt(int fd, const std::string& path, void* data, size_t bytes, uint64_t offset) {
  auto* p = static_cast<uint8_t*>(data);
  for (size_t done = 0; done < bytes;) {
    const ssize_t n = ::pread(fd, p + done, bytes - done, off_t(offset + done));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) throwIoError(path, "read failed at byte " + std::to_string(offset + done), errno);
    if (n == 0)
      throw Error(ErrorKind::Format, path + ": truncated at byte " + std::to_string(offset + done));
    done += size_t(n);
  }
}

void writeExactlyAt(int fd, const std::string& path, const void* data, size_t bytes,
                    uint64_t offset) {
  const auto* p = static_cast<const uint8_t*>(data);
  for (size_t done = 0; done < bytes;) {
    const ssize_t n = ::pwrite(fd, p + done, bytes - done, off_t(offset + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0)
      throwIoError(path, "write failed at byte " + std::to_string(offset + done),
                   n < 0 ? errno : ENOSPC);
    done += size_t(n);
  }
}

std::string temporarySuffix() {
  // The host as well as the process: on a file system shared by a cluster,
  // a process id says nothing about another machine's writers.
  char host[256] = {};
  if (::gethostname(host, sizeof host - 1) != 0 || host[0] == 0) std::strcpy(host, "localhost");
  std::string name = host;
  for (char& c : name)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-') c = '_';
  return ".tmp-" + name + "-" + std::to_string(::getpid());
}

std::vector<std::string> folderEntries(const std::string& folder) {
  std::vector<std::string> entries;
  std::error_code error;
  // increment(error), not ++, which would throw.
  for (std::filesystem::directory_iterator entry(folder, error), end; !error && entry != end;
       entry.increment(error))
    entries.push_back(entry->path().string());
  if (error) throwIoError(folder, "cannot list", error);
  return entries;
}

bool pathExists(const std::string& path) {
  std::error_code error;
  const bool exists = std::filesystem::exists(path, error);
  if (error && systemErrorOf(error) != ENOENT && systemErrorOf(error) != ENOTDIR)
    throwIoError(path, "cannot read its status", error);
  return exists;
}

void createFolder(const std::string& folder, const std::string& action) {
  std::error_code error;
  std::filesystem::create_directories(folder, error);
  if (error) throwIoError(folder, action, error);
}

int removeStaleTemporaries(const std::string& directory, const std::string& prefix) {
  const std::string mine = temporarySuffix();
  const std::string thisHost = mine.substr(5, mine.rfind('-') - 5);
  std::vector<std::string> entries;
  try {
    entries = folderEntries(directory.empty() ? "." : directory);
  } catch (const Error& e) {
    if (e.systemError() != ENOENT) throw;
    return 0;  // a folder not made yet (an output's) holds no temporaries
  }
  int removed = 0;
  for (const std::string& path : entries) {
    const std::string name = std::filesystem::path(path).filename().string();
    const size_t mark = name.rfind(".tmp-");
    if (mark == std::string::npos || name.compare(0, prefix.size(), prefix) != 0) continue;
    // ".tmp-HOST-PID": only this host's writers can be known to be gone.
    const std::string tail = name.substr(mark + 5);
    const size_t dash = tail.rfind('-');
    if (dash == std::string::npos || tail.substr(0, dash) != thisHost) continue;
    const std::string pid = tail.substr(dash + 1);
    if (pid.empty() || pid.size() > 9 || pid.find_first_not_of("0123456789") != std::string::npos)
      continue;
    if (::kill(pid_t(std::stoi(pid)), 0) == 0 || errno != ESRCH)
      continue;  // its writer may still run
    std::error_code ignored;
    if (std::filesystem::remove(path, ignored)) ++removed;
  }
  return removed;
}

namespace {

// An AtomicFileWriter never leaves the target half-written.
constexpr std::string_view kDiskFull = "the disk is full; nothing was replaced";

}  // namespace

AtomicFileWriter::AtomicFileWriter(std::string path, bool flushToDisk)
    : path_(std::move(path)), flushToDisk_(flushToDisk) {
  temporaryPath_ = path_ + temporarySuffix();
  fd_ = ::open(temporaryPath_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throwIoError(temporaryPath_, "cannot create", errno, kDiskFull);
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
      throwIoError(path_, "write failed at byte " + std::to_string(written_), errno, kDiskFull);
    }
    p += n;
    bytes -= static_cast<size_t>(n);
    written_ += static_cast<uint64_t>(n);
  }
}

void AtomicFileWriter::padTo(uint64_t offset) {
  static const char zeros[64] = {};
  while (written_ < offset)
    write(zeros, static_cast<size_t>(std::min<uint64_t>(sizeof zeros, offset - written_)));
}

void AtomicFileWriter::overwrite(uint64_t offset, const void* data, size_t bytes) {
  if (offset + bytes > written_)
    throw Error(ErrorKind::Internal, path_ + ": overwrite past what was written");
  writeExactlyAt(fd_, path_, data, bytes, offset);
}

void AtomicFileWriter::commit() {
  if (flushToDisk_ && ::fsync(fd_) != 0)
    throwIoError(path_, "flush to disk failed", errno, kDiskFull);
  if (::close(fd_) != 0) {
    fd_ = -1;
    ::unlink(temporaryPath_.c_str());
    throwIoError(path_, "close failed", errno, kDiskFull);
  }
  fd_ = -1;
  if (::rename(temporaryPath_.c_str(), path_.c_str()) != 0) {
    const int err = errno;
    ::unlink(temporaryPath_.c_str());
    throwIoError(path_, "cannot rename the finished file into place", err, kDiskFull);
  }
  if (!flushToDisk_) return;
  // The rename itself is durable only once the directory is flushed.
  const std::string dir = std::filesystem::path(path_).parent_path().string();
  const int dirFd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dirFd >= 0) {
    ::fsync(dirFd);
    ::close(dirFd);
  }
}

std::string hex64(uint64_t value) {
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(value));
  return text;
}

uint64_t parseHex64(const std::string& text, const std::string& what) {
  if (text.empty() || text.size() > 16 ||
      text.find_first_not_of("0123456789abcdef") != std::string::npos)
    throw Error(ErrorKind::Format, what + ": expected 16 hex digits, found '" + text + "'");
  return std::stoull(text, nullptr, 16);
}

}  // namespace svodag
