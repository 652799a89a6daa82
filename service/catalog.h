#pragma once
// The DAGs under --root: every regular file ROOT/ID.svdag whose name is a
// valid id (service/paths.h). Each file is validated in full (the .svdag
// reader) the first time it is seen, and again whenever its inode, size or
// mtime changes; a file that fails is not listed and not served. Outputs are
// renamed into place whole, and temporaries start with '.', so a
// half-written DAG is never visible here. Symlinks in the root are ignored.
//
// Each valid file is held open: requests read the very inode that was
// validated, with no open() of their own. The path is looked at again at
// most every kRecheck (a file renamed over the old one is picked up then;
// until then the old, whole version is served with its own ETag).
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace svodag::service {

// An open file descriptor, closed when the last user lets go.
struct OpenFile {
  int fd = -1;
  explicit OpenFile(int f) : fd(f) {}
  ~OpenFile();
  OpenFile(const OpenFile&) = delete;
  OpenFile& operator=(const OpenFile&) = delete;
};

struct DagInfo {
  std::string id;
  std::string path;
  uint64_t bytes = 0;
  int depth = 0;
  uint64_t voxels = 0;
  int64_t mtimeNs = 0;
  uint64_t inode = 0;
  std::string checksum;  // the header checksum (covers every section), 16 hex digits: the ETag
  std::string sourceJson;  // the "sources" of the file's metadata, as JSON ("null" if none)
  std::string metaJson;    // header, level table with byte offsets, metadata: GET /v1/dags/{id}/meta
  std::shared_ptr<const OpenFile> file;  // the validated file, open
};

class Catalog {
 public:
  static constexpr std::chrono::milliseconds kRecheck{200};

  explicit Catalog(std::string root);

  std::vector<DagInfo> list();
  // nullopt: no such valid DAG (an invalid one is reported through `error`).
  // Takes the lock only around the cache, never while a file is validated.
  std::optional<DagInfo> find(const std::string& id, std::string* error = nullptr);
  const std::string& root() const { return root_; }

 private:
  struct Cached {
    uint64_t inode = 0, bytes = 0;
    int64_t mtimeNs = 0;
    std::chrono::steady_clock::time_point checked;
    std::optional<DagInfo> info;
    std::string error;
  };

  std::string root_;
  std::mutex mutex_;
  std::map<std::string, Cached> cache_;
};

}  // namespace svodag::service
