#pragma once
// An input mesh file mapped read-only, read once from front to back. Parsing
// straight from the mapping avoids a copy per byte and lets a 1 GB file
// stream at memory speed; pages already parsed are handed back as the parse
// moves on, so the process does not keep the whole file resident. The file
// may be truncated or rewritten meanwhile: the mapping is a FileMapping
// (formats/file_mapping.h), and the parse is told so as an I/O error.
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "formats/file_mapping.h"

namespace svodag {

// What a reader reads: the file at `path` (or open as `fd`), or - when `bytes` is set - bytes
// already in memory (the fuzzer's input), which messages name as `path`. The
// bytes are not copied and must outlive the reader.
struct MeshSource {
  std::string path;
  std::optional<std::string_view> bytes;
  int fd = -1;  // an open descriptor of the file (InputFile), read instead of opening `path`
};

class MappedFile {
 public:
  // The file source.path mapped (throws Error(Io)), or a view of source.bytes.
  explicit MappedFile(const MeshSource& source);
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  ~MappedFile() = default;

  const char* begin() const { return data_; }
  const char* end() const { return data_ + size_; }
  uint64_t size() const { return size_; }
  uint64_t offsetOf(const char* p) const { return static_cast<uint64_t>(p - data_); }

  // The parse has moved past `p`: drop the pages before it from this process
  // (cheap to call often; it acts once per few tens of MiB). Throws
  // Error(Io) once a read found the file shorter than it was.
  void consumedUpTo(const char* p) {
    if (mapping_.faulted()) mapping_.throwIfChanged();
    if (mapping_.data() && static_cast<uint64_t>(p - data_) >= released_ + kReleaseStep) release(p);
  }
  // Error(Io) when the file changed since it was mapped (a reader's last check).
  void throwIfChanged() const { mapping_.throwIfChanged(); }

 private:
  static constexpr uint64_t kReleaseStep = uint64_t{64} << 20;
  void map(int fd, const std::string& path);
  void release(const char* p);

  const char* data_ = nullptr;
  uint64_t size_ = 0;
  FileMapping mapping_;  // of the file, when it is one
  uint64_t released_ = 0;
};

}  // namespace svodag
