#include "service/catalog.h"

#include <dirent.h>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <new>

#include <nlohmann/json.hpp>

#include "core/crash_point.h"
#include "core/error.h"
#include "formats/file_io.h"
#include "formats/colour_attribute.h"
#include "formats/svdag.h"
#include "formats/svdag_layout.h"
#include "service/paths.h"

namespace svodag::service {

namespace {

constexpr const char* kExtension = ".svdag";

int64_t nanoseconds(const struct timespec& t) { return int64_t(t.tv_sec) * 1000000000 + t.tv_nsec; }

// Where the colour sections lie (docs/format.md, section 16), from the
// validated file's table: what the viewer fetches with the levels.
nlohmann::json colourSections(std::span<const uint8_t> bytes) {
  svdag::FileHeader header;
  std::memcpy(&header, bytes.data(), sizeof header);
  nlohmann::json sections = nlohmann::json::array();
  for (uint32_t i = 0; i < header.sectionCount; ++i) {
    svdag::SectionEntry entry;
    std::memcpy(&entry, bytes.data() + svdag::kTableOffset + i * sizeof entry, sizeof entry);
    const char* kind = entry.kind == colourfile::kDirectory ? "colour-directory"
                       : entry.kind == colourfile::kCounts  ? "colour-counts"
                       : entry.kind == colourfile::kData    ? "colour-data"
                                                            : nullptr;
    if (kind)
      sections.push_back({{"kind", kind},
                          {"level", entry.level},
                          {"offset", entry.offset},
                          {"bytes", entry.length},
                          {"items", entry.itemCount},
                          {"xxh3", hex64(entry.checksum)}});  // the viewer checks the bytes it gets
  }
  return sections;
}

// Validates the open file `fd` (the bytes checked are the inode held,
// whatever happens to the path meanwhile); errors call it `name`.
DagInfo describe(const std::string& id, const std::string& name, const struct stat& st, int fd) {
  crashPoint("catalog-describe");
  // Not expanded: a compact file's /meta is read from its validated compact levels.
  const SvdagFile file = SvdagFile::openDescriptor(fd, name, false);
  const SvdagContents& c = file.contents();
  DagInfo info;
  info.id = id;
  info.name = name;
  info.bytes = c.fileBytes;
  info.depth = c.dag.depth;
  info.voxels = c.voxelCount;
  info.mtimeNs = nanoseconds(st.st_mtim);
  info.identity = FileIdentity::of(st);
  info.checksum = hex64(c.headerChecksum);
  nlohmann::json metadata = nlohmann::json::parse(c.metadataJson, nullptr, false);
  if (metadata.is_discarded()) metadata = nullptr;
  info.sourceJson =
      metadata.is_object() && metadata.contains("sources") ? metadata["sources"].dump() : "null";
  // Where each level lies in the file, so a client can fetch the header and
  // the coarse levels first with Range requests.
  const uint8_t* base = file.bytes().data();
  nlohmann::json levels = nlohmann::json::array();
  // A compact (version 2) file's levels are its compact sections; its `dag`
  // is the plain DAG expanded in memory, whose addresses are not offsets.
  for (size_t l = 0; l < c.compactLevels.size(); ++l) {
    const bool leaves = l + 1 == c.compactLevels.size();
    levels.push_back({{"level", l},
                      {"kind", leaves ? "compact-leaves" : "compact-interior"},
                      {"offset", c.compactLevels[l].data() - base},
                      {"bytes", c.compactLevels[l].size()},
                      {"xxh3", hex64(c.levelChecksums[l])}});
  }
  for (size_t l = 0; c.compactLevels.empty() && l < c.dag.interior.size(); ++l) {
    const auto words = c.dag.interior[l];
    levels.push_back({{"level", l},
                      {"kind", "interior"},
                      {"offset", reinterpret_cast<const uint8_t*>(words.data()) - base},
                      {"bytes", words.size_bytes()},
                      {"xxh3", hex64(c.levelChecksums[l])}});
  }
  if (c.compactLevels.empty())
    levels.push_back({{"level", c.dag.interior.size()},
                      {"kind", "leaves"},
                      {"offset", reinterpret_cast<const uint8_t*>(c.dag.leaves.data()) - base},
                      {"bytes", c.dag.leaves.size_bytes()},
                      {"nodes", c.dag.leaves.size()},
                      {"xxh3", hex64(c.levelChecksums.back())}});
  // The attributes (docs/format.md, section 16): today colour alone.
  nlohmann::json attributes = nlohmann::json::array();
  if (c.colour)
    attributes.push_back(
        {{"name", "colour"},
         {"type", "rgb8"},
         {"encoding", c.colour->encoding() == colourfile::kLossless ? "lossless" : "bounded-error"},
         {"max_error", c.colour->maxError()},
         {"bytes", c.colour->bytes()},
         {"sections", colourSections(file.bytes())}});
  const nlohmann::json meta = {
      {"id", id},
      {"bytes", info.bytes},
      {"checksum", info.checksum},
      {"header",
       {{"depth", c.dag.depth},
        {"voxels", c.voxelCount},
        {"origin", c.transform.origin},
        {"voxel_size", c.transform.voxelSize},
        {"encoding", c.symmetryGroup ? "compact" : "plain"}}},
      {"levels", levels},
      {"attributes", attributes},
      {"metadata", metadata},
  };
  info.metaJson = meta.dump();
  return info;
}

}  // namespace

FileIdentity FileIdentity::of(const struct stat& st) {
  return {uint64_t(st.st_dev), uint64_t(st.st_ino), uint64_t(st.st_size), nanoseconds(st.st_mtim),
          nanoseconds(st.st_ctim)};
}

OpenFile::~OpenFile() {
  if (fd >= 0) ::close(fd);
}

Catalog::Catalog(std::string root) : root_(std::move(root)) {
  rootFd_ = ::open(root_.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (rootFd_ < 0) throwIoError(root_, "cannot open the root", errno);
}

Catalog::~Catalog() { ::close(rootFd_); }

std::optional<DagInfo> Catalog::find(const std::string& id, Failure* failure) {
  auto refuse = [&](FailureKind kind, const std::string& why) -> std::optional<DagInfo> {
    if (failure) *failure = {kind, why};
    return std::nullopt;
  };
  if (!isValidId(id)) return refuse(FailureKind::BadName, "not a valid id");
  const std::string name = id + kExtension;
  // Non-blocking: a FIFO put here must not hold the request; a symlink or a
  // name that leads out of the root is not opened at all.
  const int fd = openBeneath(rootFd_, name, O_RDONLY | O_NONBLOCK | O_NOCTTY);
  struct stat st;
  if (fd < 0 || ::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    const bool outOfDescriptors = fd < 0 && (errno == EMFILE || errno == ENFILE);
    if (fd >= 0) ::close(fd);
    if (outOfDescriptors) return refuse(FailureKind::Unavailable, "out of file descriptors");
    std::lock_guard lock(mutex_);
    cache_.erase(id);
    return refuse(FailureKind::NotFound, "no such DAG");
  }
  auto file = std::make_shared<const OpenFile>(fd);
  const FileIdentity identity = FileIdentity::of(st);
  {
    // The same file as when it was validated: nothing to read again.
    std::lock_guard lock(mutex_);
    if (auto it = cache_.find(id); it != cache_.end() && it->second.identity == identity) {
      if (!it->second.info) return refuse(FailureKind::InvalidFile, it->second.error);
      DagInfo info = *it->second.info;
      info.file = std::move(file);
      return info;
    }
  }
  // A new or changed file: validated in full without the lock (a large DAG
  // takes seconds, and requests for the others go on meanwhile). Two
  // requests may validate the same file at once; both find the same.
  Cached fresh{identity, std::nullopt, ""};
  try {
    fresh.info = describe(id, name, st, fd);
  } catch (const Error& e) {
    // Out of descriptors, a failed mapping: not the file's fault. Not
    // remembered: the next request tries again.
    if (e.kind() != ErrorKind::Format) return refuse(FailureKind::Unavailable, e.what());
    fresh.error = e.what();
  } catch (const std::bad_alloc&) {
    return refuse(FailureKind::Unavailable, "out of memory while validating " + name);
  } catch (const std::exception& e) {
    // Whatever else describing this one file throws refuses this file only.
    fresh.error = name + ": cannot describe it: " + e.what();
  }
  std::lock_guard lock(mutex_);
  Cached& cached = cache_[id] = std::move(fresh);
  if (!cached.info) return refuse(FailureKind::InvalidFile, cached.error);
  DagInfo info = *cached.info;
  info.file = std::move(file);
  return info;
}

std::vector<DagInfo> Catalog::list() {
  std::vector<std::string> ids;
  // A descriptor of its own (not a dup: that would share the read position
  // with listings on other threads); fdopendir takes it over.
  const int listing = ::openat(rootFd_, ".", O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (DIR* dir = listing >= 0 ? ::fdopendir(listing) : nullptr) {
    while (const dirent* entry = ::readdir(dir)) {
      const std::string name = entry->d_name;
      const size_t n = std::char_traits<char>::length(kExtension);
      if (name.size() > n && name.compare(name.size() - n, n, kExtension) == 0)
        ids.push_back(name.substr(0, name.size() - n));
    }
    ::closedir(dir);
  } else if (listing >= 0) {
    ::close(listing);
  }
  std::sort(ids.begin(), ids.end());
  {
    // Files gone from the root: forget them.
    std::lock_guard lock(mutex_);
    for (auto it = cache_.begin(); it != cache_.end();)
      it = std::binary_search(ids.begin(), ids.end(), it->first) ? std::next(it) : cache_.erase(it);
  }
  std::vector<DagInfo> out;
  for (const std::string& id : ids) {
    if (auto info = find(id, nullptr)) {
      info->file.reset();  // a listing serves no file: not one descriptor per DAG at once
      out.push_back(std::move(*info));
    }
  }
  return out;
}

}  // namespace svodag::service
