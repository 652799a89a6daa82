#pragma once
// Writes a file so that it never exists half-written: the bytes go to a
// temporary name beside the target, are flushed to disk, and are renamed over
// the target only by commit(). Without commit() (an error, an exception) the
// temporary file is removed and the target is untouched.
#include <cstdint>
#include <string>

namespace svodag {

class AtomicFileWriter {
 public:
  explicit AtomicFileWriter(std::string path);
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;
  ~AtomicFileWriter();

  void write(const void* data, size_t bytes);
  void padTo(uint64_t offset);  // zero bytes up to `offset`
  uint64_t written() const { return written_; }
  void commit();

 private:
  std::string path_;
  std::string temporaryPath_;
  int fd_ = -1;
  uint64_t written_ = 0;
};

}  // namespace svodag
