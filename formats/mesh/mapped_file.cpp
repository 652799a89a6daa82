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
  void* mapped = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd, 0);
  if (mapped == MAP_FAILED) throwIoError(path, "cannot map for reading", errno);
  data_ = static_cast<const char*>(mapped);
  mapped_ = true;
  ::madvise(mapped, size_, MADV_SEQUENTIAL);
}

MappedFile::~MappedFile() {
  if (mapped_) ::munmap(const_cast<char*>(data_), size_);
}

void MappedFile::release(const char* p) {
  const uint64_t page = static_cast<uint64_t>(::sysconf(_SC_PAGESIZE));
  const uint64_t upTo = static_cast<uint64_t>(p - data_) / page * page;
  if (upTo > released_) ::madvise(const_cast<char*>(data_) + released_, upTo - released_, MADV_DONTNEED);
  released_ = upTo;
}

}  // namespace svodag
