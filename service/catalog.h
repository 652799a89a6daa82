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
//
// Validations run on the catalogue's own threads (`validators` of them),
// never on the caller's: a request for a new or changed file queues it and
// is told Validating at once, and one validation of a file identity runs at
// a time, however many ask (single flight; the callers wait for its verdict,
// see onValidated). Validating a 600 MB compact file takes about a minute:
// on the HTTP threads a few clients held every one of them.
#include <sys/stat.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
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
  std::string checksum;    // the header checksum (covers every section), 16 hex digits: the ETag
  std::string sourceJson;  // the "sources" of the file's metadata, as JSON ("null" if none)
  std::string metaJson;  // header, level table with byte offsets, metadata: GET /v1/dags/{id}/meta
  std::shared_ptr<const OpenFile> file;  // this request's descriptor of the validated file
};

// The validation the catalogue makes unless told otherwise: reads the open
// file `fd` (named `name` under the root) in full and describes it; throws
// svodag::Error of kind Format when it is not a valid DAG.
DagInfo describeDag(const std::string& id, const std::string& name, const struct stat& st, int fd);

// What the catalogue's validators are doing, for /metrics.
struct ValidationCounts {
  uint64_t started = 0;  // validations begun since the catalogue was made
  size_t queued = 0;     // files waiting for a validator
  size_t running = 0;    // files being validated now
};

class Catalog {
 public:
  // How a file is validated (describeDag, unless a test gives its own to
  // hold a validation where it wants).
  using Describer = std::function<DagInfo(const std::string& id, const std::string& name,
                                          const struct stat& st, int fd)>;

  // Opens the root (throws svodag::Error when it cannot) and starts
  // `validators` threads (at least 1). Nothing is validated until asked
  // (a server lists its root once it listens, to validate what it holds).
  explicit Catalog(std::string root, int validators = 1, Describer describe = nullptr);
  // A validation still running is not waited for (it may take a minute):
  // its thread ends after it, on state it shares.
  ~Catalog();
  Catalog(const Catalog&) = delete;
  Catalog& operator=(const Catalog&) = delete;

  struct Listing {
    std::vector<DagInfo> dags;            // the valid DAGs, without descriptors
    std::vector<std::string> validating;  // ids queued or being validated (new or changed)
  };
  // Never waits for a validation: new and changed files are queued and
  // named in `validating`. One that fails, or cannot be described, is left
  // out; none fails the list.
  Listing list();
  // nullopt: no such valid DAG; `failure` says which kind and why (NotFound
  // when there is no such file, InvalidFile when it fails validation,
  // Validating while it is queued or being validated, Unavailable when it
  // cannot be read now, BadName for an invalid id). Never throws for a
  // file's sake, and never validates: a new or changed file is queued
  // (once) and the answer is Validating.
  // `asked`, for a caller that waits and asks again: the file its first
  // Validating answer was about (set then, when empty). A validation that
  // failed on that file answers it even when the file has changed since (a
  // file cut short under its validation gets that validation's "changed or
  // shrank while being read", as when the request validated it itself).
  std::optional<DagInfo> find(const std::string& id, Failure* failure = nullptr,
                              std::optional<FileIdentity>* asked = nullptr);
  // find, waiting while the answer is Validating (blocks the caller: for
  // tests and tools, never an HTTP thread).
  std::optional<DagInfo> await(const std::string& id, Failure* failure = nullptr);
  // Called on a validator thread each time a validation of `id` ends, once
  // its verdict is in the cache (so find answers it). One listener; set
  // nullptr before it goes: that waits for a call in progress.
  void onValidated(std::function<void(const std::string& id)> listener);
  ValidationCounts counts();
  const std::string& root() const { return shared_->root; }

 private:
  struct Verdict {
    FileIdentity identity;
    std::optional<DagInfo> info;                  // without `file`: each request brings its own
    FailureKind kind = FailureKind::InvalidFile;  // when info is empty
    std::string error;
    std::chrono::steady_clock::time_point when;  // an Unavailable one is tried again after a while
  };
  struct Entry {
    std::optional<Verdict> verdict;       // the last validation's
    bool queued = false;                  // in `queue`: a validation of its current file is due
    bool running = false;                 // a validator has taken it
    std::optional<FileIdentity> reading;  // the identity that validator reads
  };
  // What the validator threads share with the catalogue: they may outlive it.
  struct Shared {
    std::string root;
    int rootFd = -1;
    Describer describe;
    std::mutex mutex;                 // entries, queue, counts, stopping
    std::condition_variable work;     // a file queued, or stopping
    std::condition_variable verdict;  // a validation ended (await)
    std::map<std::string, Entry> entries;
    std::deque<std::string> queue;
    uint64_t started = 0;
    bool stopping = false;
    std::mutex listenerMutex;  // held while the listener is called
    std::function<void(const std::string&)> listener;
    ~Shared();
  };
  static void runValidator(const std::shared_ptr<Shared>& shared);
  // Validates `fd` into a verdict: never throws.
  static Verdict verdictOf(const Describer& describe, const std::string& id,
                           const std::string& name, const struct stat& st, int fd);

  std::shared_ptr<Shared> shared_;
};

}  // namespace svodag::service
