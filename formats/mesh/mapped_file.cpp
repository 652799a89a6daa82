#include "formats/mesh/mapped_file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>

#include "core/error.h"
#include "formats/file_io.h"

namespace svodag {

MappedFile::MappedFile(const MeshSource& source) {
  if (!source.bytes) {
    map(source.path);
    return;
  }
  data_ = source.bytes->empty() ? "" : source.bytes->data();
  size_ = source.bytes->size();
}

void MappedFile::map(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throwIoError(path, "cannot open for reading", errno);
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    throwIoError(path, "cannot read", err);
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    throw Error(ErrorKind::Io, path + ": cannot read: not a regular file");
  }
  size_ = static_cast<uint64_t>(st.st_size);
  if (size_ == 0) {
    ::close(fd);
    data_ = "";  // mmap refuses a zero length; an empty view parses the same
    return;
  }
  try {
    mapping_ = FileMapping(fd, size_, path);
  } catch (...) {
    ::close(fd);
    throw;
  }
  ::close(fd);  // the mapping keeps a descriptor of its own
  data_ = reinterpret_cast<const char*>(mapping_.data());
  ::madvise(const_cast<char*>(data_), size_, MADV_SEQUENTIAL);
}

void MappedFile::release(const char* p) {
  const uint64_t page = static_cast<uint64_t>(::sysconf(_SC_PAGESIZE));
  const uint64_t upTo = static_cast<uint64_t>(p - data_) / page * page;
  if (upTo > released_) ::madvise(const_cast<char*>(data_) + released_, upTo - released_, MADV_DONTNEED);
  released_ = upTo;
  mapping_.throwIfChanged();  // now and then, the file system's word too (a rewrite of the same size)
}

}  // namespace svodag
