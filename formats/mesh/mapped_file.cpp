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
  if (source.bytes) {
    data_ = source.bytes->empty() ? "" : source.bytes->data();
    size_ = source.bytes->size();
  } else if (source.fd >= 0) {
    map(source.fd, source.path);
  } else {
    struct stat st {};
    const int fd = openRegularFile(source.path, st);
    try {
      map(fd, source.path);
    } catch (...) {
      ::close(fd);
      throw;
    }
    ::close(fd);  // the mapping keeps the file open
  }
}

void MappedFile::map(int fd, const std::string& path) {
  struct stat st {};
  if (::fstat(fd, &st) != 0) throwIoError(path, "cannot read", errno);
  size_ = static_cast<uint64_t>(st.st_size);
  if (size_ == 0) {
    data_ = "";  // mmap refuses a zero length; an empty view parses the same
    return;
  }
  mapping_ = FileMapping(fd, size_, path);  // a descriptor of its own: the caller closes fd
  data_ = reinterpret_cast<const char*>(mapping_.data());
  ::madvise(const_cast<char*>(data_), size_, MADV_SEQUENTIAL);
}

void MappedFile::release(const char* p) {
  const uint64_t page = static_cast<uint64_t>(::sysconf(_SC_PAGESIZE));
  const uint64_t upTo = static_cast<uint64_t>(p - data_) / page * page;
  if (upTo > released_)
    ::madvise(const_cast<char*>(data_) + released_, upTo - released_, MADV_DONTNEED);
  released_ = upTo;
  mapping_
      .throwIfChanged();  // now and then, the file system's word too (a rewrite of the same size)
}

}  // namespace svodag
