#include "service/catalog.h"

#include <dirent.h>
#include <fcntl.h>
#include <unistd.h>
#include <sys/stat.h>

#include <algorithm>
#include <cstdio>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "formats/file_io.h"
#include "formats/svdag.h"
#include "service/paths.h"

namespace svodag::service {

namespace {

constexpr const char* kExtension = ".svdag";


// Validates the open file `fd` (through /proc/self/fd, so the bytes checked
// are the inode held, whatever happens to the path meanwhile).
DagInfo describe(const std::string& id, const std::string& path, const struct stat& st, int fd) {
  const SvdagFile file = SvdagFile::open("/proc/self/fd/" + std::to_string(fd));
  const SvdagContents& c = file.contents();
  DagInfo info;
  info.id = id;
  info.path = path;
  info.bytes = c.fileBytes;
  info.depth = c.dag.depth;
  info.voxels = c.voxelCount;
  info.mtimeNs = int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
  info.inode = uint64_t(st.st_ino);
  info.checksum = hex64(c.headerChecksum);
  nlohmann::json metadata = nlohmann::json::parse(c.metadataJson, nullptr, false);
  if (metadata.is_discarded()) metadata = nullptr;
  info.sourceJson = metadata.is_object() && metadata.contains("sources") ? metadata["sources"].dump() : "null";
  // Where each level lies in the file, so a client can fetch the header and
  // the coarse levels first with Range requests.
  const uint8_t* base = file.bytes().data();
  nlohmann::json levels = nlohmann::json::array();
  for (size_t l = 0; l < c.dag.interior.size(); ++l) {
    const auto words = c.dag.interior[l];
    levels.push_back({{"level", l},
                      {"kind", "interior"},
                      {"offset", reinterpret_cast<const uint8_t*>(words.data()) - base},
                      {"bytes", words.size_bytes()},
                      {"xxh3", hex64(c.levelChecksums[l])}});
  }
  levels.push_back({{"level", c.dag.interior.size()},
                    {"kind", "leaves"},
                    {"offset", reinterpret_cast<const uint8_t*>(c.dag.leaves.data()) - base},
                    {"bytes", c.dag.leaves.size_bytes()},
                    {"nodes", c.dag.leaves.size()},
                    {"xxh3", hex64(c.levelChecksums.back())}});
  const nlohmann::json meta = {
      {"id", id},
      {"bytes", info.bytes},
      {"checksum", info.checksum},
      {"header", {{"depth", c.dag.depth},
                  {"voxels", c.voxelCount},
                  {"origin", c.transform.origin},
                  {"voxel_size", c.transform.voxelSize}}},
      {"levels", levels},
      {"metadata", metadata},
  };
  info.metaJson = meta.dump();
  return info;
}

}  // namespace

OpenFile::~OpenFile() {
  if (fd >= 0) ::close(fd);
}

Catalog::Catalog(std::string root) : root_(std::move(root)) {}

std::optional<DagInfo> Catalog::find(const std::string& id, std::string* error) {
  if (!isValidId(id)) {
    if (error) *error = "not a valid id";
    return std::nullopt;
  }
  const auto now = std::chrono::steady_clock::now();
  {
    std::lock_guard lock(mutex_);
    if (auto it = cache_.find(id); it != cache_.end() && it->second.info && now - it->second.checked < kRecheck) return it->second.info;
  }
  const std::string path = root_ + "/" + id + kExtension;
  struct stat st;
  // lstat: a symlink is not followed, so nothing outside the root is served.
  if (::lstat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) {
    std::lock_guard lock(mutex_);
    cache_.erase(id);
    if (error) *error = "no such DAG";
    return std::nullopt;
  }
  const int64_t mtimeNs = int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
  {
    // The same file as when it was validated: nothing to read again.
    std::lock_guard lock(mutex_);
    if (auto it = cache_.find(id); it != cache_.end()) {
      Cached& cached = it->second;
      if (cached.inode == uint64_t(st.st_ino) && cached.bytes == uint64_t(st.st_size) && cached.mtimeNs == mtimeNs) {
        cached.checked = now;
        if (!cached.info && error) *error = cached.error;
        return cached.info;
      }
    }
  }
  // A new or changed file: validated in full without the lock (a large DAG
  // takes seconds, and requests for the others go on meanwhile). Two
  // requests may validate the same file at once; both find the same.
  const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
  struct stat opened;
  if (fd < 0 || ::fstat(fd, &opened) != 0) {
    if (fd >= 0) ::close(fd);
    std::lock_guard lock(mutex_);
    cache_.erase(id);
    if (error) *error = "no such DAG";
    return std::nullopt;
  }
  auto file = std::make_shared<const OpenFile>(fd);
  Cached fresh{uint64_t(opened.st_ino), uint64_t(opened.st_size),
               int64_t(opened.st_mtim.tv_sec) * 1000000000 + opened.st_mtim.tv_nsec, now, std::nullopt, ""};
  try {
    fresh.info = describe(id, path, opened, fd);
    fresh.info->file = std::move(file);
  } catch (const Error& e) {
    if (e.kind() != ErrorKind::Format) {
      // Out of descriptors, a failed mapping: not the file's fault. Not
      // remembered: the next request tries again.
      if (error) *error = e.what();
      return std::nullopt;
    }
    fresh.error = e.what();
  }
  std::lock_guard lock(mutex_);
  Cached& cached = cache_[id] = std::move(fresh);
  if (!cached.info && error) *error = cached.error;
  return cached.info;
}

std::vector<DagInfo> Catalog::list() {
  std::vector<std::string> ids;
  if (DIR* dir = ::opendir(root_.c_str())) {
    while (const dirent* entry = ::readdir(dir)) {
      const std::string name = entry->d_name;
      const size_t n = std::char_traits<char>::length(kExtension);
      if (name.size() > n && name.compare(name.size() - n, n, kExtension) == 0) ids.push_back(name.substr(0, name.size() - n));
    }
    ::closedir(dir);
  }
  std::sort(ids.begin(), ids.end());
  {
    // Files gone from the root: let go of their descriptors (and disk space).
    std::lock_guard lock(mutex_);
    for (auto it = cache_.begin(); it != cache_.end();)
      it = std::binary_search(ids.begin(), ids.end(), it->first) ? std::next(it) : cache_.erase(it);
  }
  std::vector<DagInfo> out;
  for (const std::string& id : ids)
    if (auto info = find(id, nullptr)) out.push_back(std::move(*info));
  return out;
}

}  // namespace svodag::service
