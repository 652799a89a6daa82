#include "service/catalog.h"

#include <dirent.h>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <new>
#include <thread>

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

}  // namespace

// The bytes checked are the inode held, whatever happens to the path meanwhile.
DagInfo describeDag(const std::string& id, const std::string& name, const struct stat& st, int fd) {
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

FileIdentity FileIdentity::of(const struct stat& st) {
  return {uint64_t(st.st_dev), uint64_t(st.st_ino), uint64_t(st.st_size), nanoseconds(st.st_mtim),
          nanoseconds(st.st_ctim)};
}

OpenFile::~OpenFile() {
  if (fd >= 0) ::close(fd);
}

namespace {

// An Unavailable verdict (out of memory or descriptors: not the file's
// fault) answers for this long, then the file is validated again: a retry
// per request would let each client start a validation of a huge file.
constexpr auto kRetryUnavailable = std::chrono::seconds(1);

// Opens ID.svdag beneath the root, following no symlink. Non-blocking: a
// FIFO put here must not hold the caller. -1 with `failure` set when it is
// no regular file (NotFound) or cannot be opened now (Unavailable).
int openDag(int rootFd, const std::string& name, struct stat& st, Failure& failure) {
  const int fd = openBeneath(rootFd, name, O_RDONLY | O_NONBLOCK | O_NOCTTY);
  if (fd >= 0 && ::fstat(fd, &st) == 0 && S_ISREG(st.st_mode)) return fd;
  const bool outOfDescriptors = fd < 0 && (errno == EMFILE || errno == ENFILE);
  if (fd >= 0) ::close(fd);
  failure = outOfDescriptors ? Failure{FailureKind::Unavailable, "out of file descriptors"}
                             : Failure{FailureKind::NotFound, "no such DAG"};
  return -1;
}

}  // namespace

Catalog::Shared::~Shared() {
  if (rootFd >= 0) ::close(rootFd);
}

Catalog::Catalog(std::string root, int validators, Describer describe)
    : shared_(std::make_shared<Shared>()) {
  shared_->root = std::move(root);
  shared_->describe = describe ? std::move(describe) : Describer(&describeDag);
  shared_->rootFd = ::open(shared_->root.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (shared_->rootFd < 0) throwIoError(shared_->root, "cannot open the root", errno);
  // Detached: a validation in progress when the catalogue goes is not
  // waited for; the thread holds `shared` until it ends.
  for (int i = 0; i < std::max(1, validators); ++i)
    std::thread([shared = shared_] { runValidator(shared); }).detach();
}

Catalog::~Catalog() {
  onValidated(nullptr);
  {
    std::lock_guard lock(shared_->mutex);
    shared_->stopping = true;
  }
  shared_->work.notify_all();
}

void Catalog::onValidated(std::function<void(const std::string&)> listener) {
  std::lock_guard lock(shared_->listenerMutex);
  shared_->listener = std::move(listener);
}

Catalog::Verdict Catalog::verdictOf(const Describer& describe, const std::string& id,
                                    const std::string& name, const struct stat& st, int fd) {
  Verdict v;
  v.identity = FileIdentity::of(st);
  try {
    v.info = describe(id, name, st, fd);
  } catch (const Error& e) {
    // Out of descriptors, a failed mapping: not the file's fault (tried
    // again after kRetryUnavailable).
    v.kind = e.kind() == ErrorKind::Format ? FailureKind::InvalidFile : FailureKind::Unavailable;
    v.error = e.what();
  } catch (const std::bad_alloc&) {
    v.kind = FailureKind::Unavailable;
    v.error = "out of memory while validating " + name;
  } catch (const std::exception& e) {
    // Whatever else describing this one file throws refuses this file only.
    v.error = name + ": cannot describe it: " + e.what();
  }
  v.when = std::chrono::steady_clock::now();
  return v;
}

void Catalog::runValidator(const std::shared_ptr<Shared>& shared) {
  Shared& s = *shared;
  std::unique_lock lock(s.mutex);
  for (;;) {
    // The oldest queued file that no other validator reads: one validation
    // of a file at a time, however often it changes.
    const auto next = std::find_if(s.queue.begin(), s.queue.end(),
                                   [&](const std::string& id) { return !s.entries[id].running; });
    if (s.stopping) return;
    if (next == s.queue.end()) {
      s.work.wait(lock);
      continue;
    }
    const std::string id = *next;
    s.queue.erase(next);
    Entry& entry = s.entries[id];  // not erased while running (std::map: the reference holds)
    entry.queued = false;
    entry.running = true;
    lock.unlock();
    // The file as it is now: what was asked for, or what replaced it since.
    const std::string name = id + kExtension;
    struct stat st;
    Failure failure;
    const int fd = openDag(s.rootFd, name, st, failure);
    std::optional<Verdict> verdict;
    if (fd >= 0) {
      const FileIdentity identity = FileIdentity::of(st);
      lock.lock();
      const bool known = entry.verdict && entry.verdict->identity == identity &&
                         entry.verdict->kind != FailureKind::Unavailable;
      if (!known) {
        entry.reading = identity;
        ++s.started;
      }
      lock.unlock();
      if (!known) verdict = verdictOf(s.describe, id, name, st, fd);
      ::close(fd);
    }
    lock.lock();
    if (verdict) entry.verdict = std::move(verdict);
    entry.running = false;
    entry.reading.reset();
    if (fd < 0 && failure.kind == FailureKind::NotFound && !entry.queued) s.entries.erase(id);
    lock.unlock();
    s.verdict.notify_all();
    {
      std::lock_guard listening(s.listenerMutex);
      if (s.listener) s.listener(id);
    }
    lock.lock();
  }
}

std::optional<DagInfo> Catalog::find(const std::string& id, Failure* failure,
                                     std::optional<FileIdentity>* asked) {
  auto refuse = [&](FailureKind kind, const std::string& why) -> std::optional<DagInfo> {
    if (failure) *failure = {kind, why};
    return std::nullopt;
  };
  if (!isValidId(id)) return refuse(FailureKind::BadName, "not a valid id");
  Shared& s = *shared_;
  const std::string name = id + kExtension;
  struct stat st;
  Failure closed;
  const int fd = openDag(s.rootFd, name, st, closed);
  if (fd < 0) {
    if (closed.kind == FailureKind::NotFound) {
      std::lock_guard lock(s.mutex);
      if (auto it = s.entries.find(id);
          it != s.entries.end() && !it->second.queued && !it->second.running)
        s.entries.erase(it);
    }
    return refuse(closed.kind, closed.message);
  }
  auto file = std::make_shared<const OpenFile>(fd);
  const FileIdentity identity = FileIdentity::of(st);
  std::lock_guard lock(s.mutex);
  Entry& entry = s.entries[id];
  if (const auto& v = entry.verdict;
      v && v->identity == identity &&
      (v->kind != FailureKind::Unavailable ||
       std::chrono::steady_clock::now() - v->when < kRetryUnavailable)) {
    // The same file as when it was validated: nothing to read again.
    if (!v->info) return refuse(v->kind, v->error);
    DagInfo info = *v->info;
    info.file = std::move(file);
    return info;
  }
  // The verdict on the file it waited for, whatever its kind (a file cut
  // short under its mapping is Unavailable: an I/O error, not the file's form).
  if (const auto& v = entry.verdict; asked && *asked && v && v->identity == **asked && !v->info)
    return refuse(v->kind, v->error);
  if (asked && !*asked) *asked = identity;
  // A new or changed file: validated on a validator thread, once however
  // many ask (its reader, or a queued validation, answers them all). A
  // validator that has not opened the file yet reads it as it is then.
  const bool read = entry.running && (!entry.reading || *entry.reading == identity);
  if (!entry.queued && !read) {
    entry.queued = true;
    s.queue.push_back(id);
    s.work.notify_one();
  }
  return refuse(FailureKind::Validating, name + " is being validated");
}

std::optional<DagInfo> Catalog::await(const std::string& id, Failure* failure) {
  Failure why;
  std::optional<FileIdentity> asked;
  for (;;) {
    auto info = find(id, &why, &asked);
    if (info || why.kind != FailureKind::Validating) {
      if (failure) *failure = why;
      return info;
    }
    std::unique_lock lock(shared_->mutex);
    shared_->verdict.wait(lock, [&] {
      const auto it = shared_->entries.find(id);
      return it == shared_->entries.end() || (!it->second.queued && !it->second.running);
    });
  }
}

ValidationCounts Catalog::counts() {
  std::lock_guard lock(shared_->mutex);
  ValidationCounts c;
  c.started = shared_->started;
  c.queued = shared_->queue.size();
  for (const auto& [id, entry] : shared_->entries) c.running += entry.running ? 1 : 0;
  return c;
}

Catalog::Listing Catalog::list() {
  std::vector<std::string> ids;
  // A descriptor of its own (not a dup: that would share the read position
  // with listings on other threads); fdopendir takes it over.
  const int listing = ::openat(shared_->rootFd, ".", O_RDONLY | O_DIRECTORY | O_CLOEXEC);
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
    // Files gone from the root: forget them (a validator's own it forgets itself).
    std::lock_guard lock(shared_->mutex);
    auto& entries = shared_->entries;
    for (auto it = entries.begin(); it != entries.end();)
      it = std::binary_search(ids.begin(), ids.end(), it->first) || it->second.queued ||
                   it->second.running
               ? std::next(it)
               : entries.erase(it);
  }
  Listing out;
  for (const std::string& id : ids) {
    Failure failure;
    if (auto info = find(id, &failure)) {
      info->file.reset();  // a listing serves no file: not one descriptor per DAG at once
      out.dags.push_back(std::move(*info));
    } else if (failure.kind == FailureKind::Validating) {
      out.validating.push_back(id);
    }
  }
  return out;
}

}  // namespace svodag::service
