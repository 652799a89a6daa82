#pragma once
// The DAGs under --root: every regular file ROOT/ID.svdag whose name is a
// valid id (service/paths.h). Each file is validated in full (the .svdag
// reader) the first time it is seen, and again whenever its inode, size or
// mtime changes; a file that fails is not listed and not served. Outputs are
// renamed into place whole, and temporaries start with '.', so a
// half-written DAG is never visible here. Symlinks in the root are ignored.
#include <cstdint>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace svodag::service {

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
};

class Catalog {
 public:
  explicit Catalog(std::string root);

  std::vector<DagInfo> list();
  // nullopt: no such valid DAG (an invalid one is reported through `error`).
  std::optional<DagInfo> find(const std::string& id, std::string* error = nullptr);
  const std::string& root() const { return root_; }

 private:
  struct Cached {
    uint64_t inode = 0, bytes = 0;
    int64_t mtimeNs = 0;
    std::optional<DagInfo> info;
    std::string error;
  };
  std::optional<DagInfo> lookupLocked(const std::string& id, std::string* error);

  std::string root_;
  std::mutex mutex_;
  std::map<std::string, Cached> cache_;
};

}  // namespace svodag::service
