#pragma once
// Writes a file so that it never exists half-written: the bytes go to a
// temporary name beside the target, are flushed to disk, and are renamed over
// the target only by commit(). Without commit() (an error, an exception) the
// temporary file is removed and the target is untouched.
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <sys/stat.h>

#include "core/error.h"  // throwIoError, which every reader and writer here throws by

namespace svodag {

// Opens a file to read it (O_CLOEXEC) and refuses anything but a regular
// file, naming what it is: "PATH: not a regular file (a FIFO)". O_NONBLOCK
// while it opens, so that a FIFO without a writer does not block open();
// cleared before the descriptor is returned. `st` gets the file's status.
// Every reader of a file a user names opens it so. Throws Error(Io).
int openRegularFile(const std::string& path, struct stat& st);

// A file the user gave to read, opened once (openRegularFile) and held open:
// every pass over it reads the same file through this descriptor, even when
// its path is replaced meanwhile (an editor or exporter saving by rename).
class InputFile {
 public:
  explicit InputFile(std::string path);
  InputFile(InputFile&& other) noexcept;
  InputFile& operator=(InputFile&& other) noexcept;
  InputFile(const InputFile&) = delete;
  InputFile& operator=(const InputFile&) = delete;
  ~InputFile();

  const std::string& path() const { return path_; }  // as given: for messages
  int fd() const { return fd_; }
  uint64_t bytes() const { return bytes_; }  // when opened
  int64_t mtimeNs() const { return mtimeNs_; }
  // XXH3-64 of its bytes, read through the descriptor.
  uint64_t checksum() const;
  // How the file differs from when it was opened ("" when it does not): its
  // size or modification time changed, its path names another file now, or
  // (when checksum() was taken) its bytes are not those it summed first.
  std::string changeSinceOpened() const;

 private:
  std::string path_;
  int fd_ = -1;
  uint64_t bytes_ = 0;
  int64_t mtimeNs_ = 0;
  uint64_t device_ = 0, inode_ = 0;
  mutable std::optional<uint64_t> firstChecksum_;
};

// Reads a whole file front to back in 1 MiB chunks, calling `use` on each;
// returns the bytes read. Errors name the file and the byte.
uint64_t readFileInChunks(const std::string& path,
                          const std::function<void(const char*, size_t)>& use);
// The same through an open descriptor, from its first byte (pread: the
// descriptor's offset is neither used nor moved); `path` names it in errors.
uint64_t readDescriptorInChunks(int fd, const std::string& path,
                                const std::function<void(const char*, size_t)>& use);

// XXH3-64 of a whole file.
uint64_t fileChecksum(const std::string& path);

// A file's size, or Error(Io) with its errno (std::filesystem::file_size
// throws filesystem_error, no Error). Crash point "file-size" (core/crash_point.h).
uint64_t fileBytes(const std::string& path);

// Hex of a 64-bit value (16 digits, checksums as JSON and ETags show them),
// and back (throws Error(Format) naming `what`).
std::string hex64(uint64_t value);
uint64_t parseHex64(const std::string& text, const std::string& what);

// pread / pwrite of exactly `bytes` at `offset`, or Error(Io) naming `path`
// and the byte (a read past the end is an error too).
void readExactlyAt(int fd, const std::string& path, void* data, size_t bytes, uint64_t offset);
void writeExactlyAt(int fd, const std::string& path, const void* data, size_t bytes,
                    uint64_t offset);

// Removes the temporary files that writers killed mid-write left in
// `directory` ("NAME.tmp-PID" whose process is gone); only names starting
// with `prefix` when it is given. Returns how many it removed. A folder not
// there holds none; one that cannot be listed is Error(Io) (folderEntries).
int removeStaleTemporaries(const std::string& directory, const std::string& prefix = "");

// The paths of the entries of `folder` (FOLDER/NAME), read through error
// codes: a failed read is an Error(Io) naming the folder, with its errno,
// never a filesystem_error.
std::vector<std::string> folderEntries(const std::string& folder);
// Whether `path` names anything (symlinks followed), through error codes: a
// path through a regular file (ENOTDIR) names nothing; a status that cannot
// be read (ELOOP, EACCES, EIO) is Error(Io) naming it, never a filesystem_error.
bool pathExists(const std::string& path);
// Makes `folder` and the folders above it that are missing, through error
// codes: a failure is Error(Io) "FOLDER: ACTION: <strerror>" with its errno.
void createFolder(const std::string& folder,
                  const std::string& action = "cannot create the folder");

// ".tmp-HOST-PID": what a temporary file's name ends in. Stale ones are
// those of this host whose process is gone (removeStaleTemporaries).
std::string temporarySuffix();

class AtomicFileWriter {
 public:
  // Without `flushToDisk` the file is renamed into place unflushed: atomic
  // against a crash of the process, not against a power cut. For
  // intermediate files whose checksums are checked before reuse.
  explicit AtomicFileWriter(std::string path, bool flushToDisk = true);
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;
  ~AtomicFileWriter();

  void write(const void* data, size_t bytes);
  void padTo(uint64_t offset);  // zero bytes up to `offset`
  // Replaces bytes already written (a header whose checksums come last).
  void overwrite(uint64_t offset, const void* data, size_t bytes);
  uint64_t written() const { return written_; }
  void commit();

 private:
  std::string path_;
  std::string temporaryPath_;
  int fd_ = -1;
  uint64_t written_ = 0;
  bool flushToDisk_ = true;
};

}  // namespace svodag
