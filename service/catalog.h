#pragma once
// The DAGs under --root: every regular file ROOT/ID.svdag whose name is a
// valid id (service/paths.h). Outputs are renamed into place whole, and
// temporaries start with '.', so a half-written DAG is never visible here.
//
// Every request opens the name once, beneath the root's descriptor and with
// no symlink followed (openat2 RESOLVE_BENEATH | RESOLVE_NO_SYMLINKS), and
// from then on uses only that descriptor: it is what is validated, served
// and rendered, never the path again, so a symlink or another file swapped in
// meanwhile is never read. The validation is cached per file identity (device,
// inode, size, mtime, ctime): a file read in full once is not read again until
// it changes, and a changed or replaced file is validated before it is served.
// A file that fails, or that the catalogue cannot describe, is left out of
// the listing and answered with its error for its own id only.
#include <sys/stat.h>

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "service/failure.h"

namespace svodag::service {

// An open file descriptor, closed when the last user lets go.
struct OpenFile {
  int fd = -1;
  explicit OpenFile(int f) : fd(f) {}
  ~OpenFile();
  OpenFile(const OpenFile&) = delete;
  OpenFile& operator=(const OpenFile&) = delete;
};

// What makes a validation still good for a descriptor's file.
struct FileIdentity {
  uint64_t device = 0, inode = 0, bytes = 0;
  int64_t mtimeNs = 0, ctimeNs = 0;
  static FileIdentity of(const struct stat& st);
  bool operator==(const FileIdentity&) const = default;
};

struct DagInfo {
  std::string id;
  std::string name;  // the file's name under the root (ID.svdag): what errors call it
  uint64_t bytes = 0;
  int depth = 0;
  uint64_t voxels = 0;
  int64_t mtimeNs = 0;
  FileIdentity identity;
  std::string checksum;  // the header checksum (covers every section), 16 hex digits: the ETag
  std::string sourceJson;  // the "sources" of the file's metadata, as JSON ("null" if none)
  std::string metaJson;    // header, level table with byte offsets, metadata: GET /v1/dags/{id}/meta
  std::shared_ptr<const OpenFile> file;  // this request's descriptor of the validated file
};

class Catalog {
 public:
  // Opens the root (throws svodag::Error when it cannot).
  explicit Catalog(std::string root);
  ~Catalog();
  Catalog(const Catalog&) = delete;
  Catalog& operator=(const Catalog&) = delete;

  // The valid DAGs; one that cannot be described is left out, never fails the list.
  std::vector<DagInfo> list();
  // nullopt: no such valid DAG; `failure` says which kind and why (NotFound
  // when there is no such file, InvalidFile when it fails validation,
  // Unavailable when it cannot be read now, BadName for an invalid id).
  // Never throws for a file's sake. Takes the lock only around the cache,
  // never while a file is validated.
  std::optional<DagInfo> find(const std::string& id, Failure* failure = nullptr);
  const std::string& root() const { return root_; }

 private:
  struct Cached {
    FileIdentity identity;
    std::optional<DagInfo> info;  // without `file`: each request brings its own
    std::string error;            // why it is not valid (InvalidFile), when info is empty
  };

  std::string root_;
  int rootFd_ = -1;
  std::mutex mutex_;
  std::map<std::string, Cached> cache_;
};

}  // namespace svodag::service
