#pragma once
// A read-only mapping of an input file that other processes may truncate or
// rewrite while it is mapped (`cp new.svdag x.svdag`, `rsync --inplace`, a
// restarted writer). A read past the file's new end raises SIGBUS, which
// would kill the process; here the fault is caught: the mapping from the
// faulting page on is replaced by zero pages, marked changed, and the read
// goes on. Zero bytes are harmless to every reader (a DAG's zero words point
// to node 0, which exists; a mesh parser sees zeros and finishes or fails),
// and the owner of the mapping asks changed() / throwIfChanged() before it
// trusts what it computed, which becomes an I/O error for that request or
// that build: "scan.ply: the file changed or shrank while being read".
//
// Every mmap of a file that svodag does not own goes through this class
// (formats/mesh/mapped_file, formats/svdag); SIGBUS outside its mappings goes
// to the handler installed before (or kills, as it would have).
#include <cstdint>
#include <memory>
#include <string>

namespace svodag {

class FileMapping {
 public:
  FileMapping() = default;
  // Maps the first `bytes` of the open file `fd` (nothing when 0) and keeps
  // a descriptor of its own; `path` names the file in errors. Throws Error(Io).
  FileMapping(int fd, uint64_t bytes, const std::string& path);
  FileMapping(FileMapping&& other) noexcept;
  FileMapping& operator=(FileMapping&& other) noexcept;
  FileMapping(const FileMapping&) = delete;
  FileMapping& operator=(const FileMapping&) = delete;
  ~FileMapping();

  const uint8_t* data() const { return data_; }
  uint64_t size() const { return size_; }
  const std::string& path() const { return path_; }

  // A read found the file shorter than the mapping, or the file's size or
  // modification time is no longer what it was when it was mapped.
  bool changed() const;
  // Throws Error(Io) "PATH: the file changed or shrank while being read"
  // when changed().
  void throwIfChanged() const;
  // Only the zero-page mark (one atomic load: cheap enough for every item a
  // parser reads); changed() also asks the file system.
  bool faulted() const;

 private:
  void release() noexcept;

  const uint8_t* data_ = nullptr;
  uint64_t size_ = 0;
  std::string path_;
  int fd_ = -1;
  int slot_ = -1;  // in the registry the SIGBUS handler reads
  int64_t mtimeNs_ = 0;
};

// When a read on this thread hit a changed file since the last call: that
// file's message for throwIfChanged(); else empty. For error paths that do
// not hold the mapping (a parser's "bad number at line 12" on zeros is the
// file's change, not its content).
std::string takeChangedFileOnThisThread();

// The message throwIfChanged() gives, for readers that check in other ways.
std::string fileChangedMessage(const std::string& path);

}  // namespace svodag
