#include "pipeline/workdir.h"
#include "pipeline/json_text.h"

#include <algorithm>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>
#include <xxhash.h>

#include <cerrno>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.h"
#include "core/crash_point.h"
#include "formats/file_io.h"

namespace svodag {

namespace fs = std::filesystem;

FileLock::FileLock(const std::string& path, Mode mode, const std::string& busy) {
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throwIoError(path, "cannot create", errno);
  if (::flock(fd_, (mode == Mode::Shared ? LOCK_SH : LOCK_EX) | LOCK_NB) != 0) {
    ::close(fd_);
    fd_ = -1;
    throw Error(ErrorKind::Busy, busy);
  }
}

FileLock::~FileLock() {
  if (fd_ >= 0) ::close(fd_);  // releases the lock
}

std::string WorkDir::created(std::string root) {
  for (const std::string& folder : WorkLayout(root).folders())
    createFolder(folder, "cannot create the work directory");
  return root;
}

WorkDir::WorkDir(std::string root, Lock mode)
    : WorkLayout(created(std::move(root))),
      lock_(lock(), mode == Lock::Shared ? FileLock::Mode::Shared : FileLock::Mode::Exclusive,
            this->root() + (mode == Lock::Shared
                                ? ": a build, plan or merge is using this work directory"
                                : ": another build is using this work directory")) {}

std::string WorkLayout::shardJournal(int shard, int shards) const {
  return root_ + "/journal.shard-" + std::to_string(shard) + "-of-" + std::to_string(shards);
}

std::vector<std::string> WorkLayout::shardJournals() const {
  std::vector<std::string> out;
  for (const std::string& path : folderEntries(root_)) {
    const std::string name = fs::path(path).filename().string();
    if (name.rfind("journal.shard-", 0) != 0 || name.find(".tmp-") != std::string::npos ||
        name.ends_with(".lock"))
      continue;
    // journal.shard-I-of-N, and nothing else that starts so
    const std::string rest = name.substr(14);
    const size_t of = rest.find("-of-");
    if (of == std::string::npos || of == 0 || rest.find_first_not_of("0123456789", 0) != of ||
        rest.size() == of + 4 || rest.find_first_not_of("0123456789", of + 4) != std::string::npos)
      continue;
    out.push_back(path);
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::string WorkLayout::tile(uint64_t index) const {
  return tilesFolder() + "/" + hex64(index) + ".svdag";
}

std::string WorkLayout::level(int globalLevel) const { return levelFile(globalLevel, "bin"); }

std::string WorkLayout::levelFile(int globalLevel, const char* extension) const {
  char name[40];
  std::snprintf(name, sizeof name, "/level-%02d.%s", globalLevel, extension);
  return levelsFolder() + name;
}

std::string WorkLayout::decodedTexture(size_t index) const {
  return binsFolder() + "/texture-" + std::to_string(index) + ".rgb32f";
}

std::string WorkLayout::tileColours(uint64_t index) const {
  return tilesFolder() + "/" + hex64(index) + ".colour";
}

std::string WorkLayout::colourLevel(int globalLevel) const {
  return levelFile(globalLevel, "colour");
}

std::string WorkDir::foreignEntry() const {
  // What each folder of a work directory holds; temporaries (NAME.tmp-HOST-PID) anywhere.
  auto own = [](const std::string& folder, const std::string& name) {
    if (name.find(".tmp-") != std::string::npos) return true;
    // At the top only what the clean-up removes by its name matters: the
    // journals, and the folders checked below. Other entries stay untouched
    // (deploy/slurm/submit.sh keeps its scripts and logs in slurm/).
    if (folder.empty())
      return !name.starts_with("journal") || name == "journal" ||
             name.starts_with("journal.shard-");
    if (folder == "bins")
      return name.starts_with("triangles.bin") || name == "textures.json" ||
             (name.starts_with("texture-") && name.ends_with(".rgb32f"));
    if (folder == "tiles")
      return ((name.size() == 16 + 6 && name.ends_with(".svdag")) ||
              (name.size() == 16 + 7 && name.ends_with(".colour"))) &&
             name.find_first_not_of("0123456789abcdef") == 16;
    return name.starts_with("level-") || name.ends_with(".scratch");  // levels
  };
  for (const std::string folder : {"", "bins", "tiles", "levels"}) {
    for (const std::string& path : folderEntries(folder.empty() ? root() : root() + "/" + folder)) {
      const std::string name = fs::path(path).filename().string();
      if (!own(folder, name)) return (folder.empty() ? name : folder + "/" + name);
    }
  }
  return "";
}

void WorkDir::removeArtifacts() const {
  for (const std::string& journal : shardJournals()) {
    std::error_code error;
    fs::remove(journal, error);  // they name tiles that go now
  }
  for (const std::string& folder : {binsFolder(), tilesFolder(), levelsFolder()}) {
    std::error_code error;
    fs::remove_all(folder, error);
    crashPoint("workdir-remove", error);
    if (error) throwIoError(folder, "cannot remove", error);
    createFolder(folder, "cannot create");  // unchecked, it failed later at a write
  }
}

void WorkDir::clearLevels() const {
  createFolder(levelsFolder(), "cannot create");
  std::error_code error;
  crashPoint("workdir-list", error);  // tests/enospc_test.sh: the listing fails as ENOSPC
  if (error) throwIoError(levelsFolder(), "cannot list", error);
  std::vector<fs::path> stale;
  for (const std::string& path : folderEntries(levelsFolder())) {
    const std::string name = fs::path(path).filename().string();
    // A colour level whole under its own name: the journal says whether it is reused.
    if (!(name.starts_with("level-") && name.ends_with(".colour"))) stale.push_back(path);
  }
  for (const fs::path& path : stale) {
    fs::remove_all(path, error);
    if (error) throwIoError(path.string(), "cannot remove", error);
  }
}

std::string exactDouble(double value) {
  char text[40];
  std::snprintf(text, sizeof text, "%a", value);
  return text;
}

double parseExactDouble(const std::string& text, const std::string& what) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0')
    throw Error(ErrorKind::Format, what + ": expected a number, found '" + text + "'");
  return v;
}

namespace {

std::string lineChecksum(const std::string& text) {
  return hex64(XXH3_64bits(text.data(), text.size()));
}

}  // namespace

Journal::Journal(std::string path, bool repair) : path_(std::move(path)) {
  // Read by system calls, as the manifest is: an unreadable journal (EIO,
  // EACCES, a directory in its place) is an Error(Io) with its errno, never
  // an empty one that would make a resume start over or trust a half state.
  std::string content;
  try {
    readFileInChunks(path_, [&](const char* data, size_t bytes) { content.append(data, bytes); });
  } catch (const Error& e) {
    if (e.systemError() != ENOENT) throw;  // none yet: an empty journal
  }
  size_t good = 0;  // bytes of whole lines, up to the torn tail
  for (size_t begin = 0; begin < content.size();) {
    const size_t end = content.find('\n', begin);
    if (end == std::string::npos) break;  // torn last line
    const std::string line = content.substr(begin, end - begin);
    const size_t space = line.rfind(' ');
    if (space == std::string::npos ||
        lineChecksum(line.substr(0, space)) != line.substr(space + 1)) {
      // A damaged whole line (a flipped byte, a block lost in a power cut)
      // is skipped alone: each line checks itself, and the finished tiles
      // the lines after it name are kept.
      begin = good = end + 1;
      continue;
    }
    std::vector<std::string> fields;
    std::istringstream words(line.substr(0, space));
    for (std::string w; words >> w;) fields.push_back(w);
    entries_.push_back(std::move(fields));
    begin = good = end + 1;
  }
  if (good != content.size() && repair) {
    // Cut the torn tail so that appends follow the last good line.
    crashPoint("journal-repair");  // tests/journal_repair_test.sh swaps the folder here
    std::error_code error;
    fs::resize_file(path_, good, error);
    // Any failure, ENOENT too (the file went since it was read): lines
    // appended after a torn tail would be lost to the next reader.
    if (error) throwIoError(path_, "cannot repair the journal", error);
  }
}

void Journal::append(const std::vector<std::string>& fields) {
  std::string text;
  for (const std::string& f : fields) text += (text.empty() ? "" : " ") + f;
  const std::string line = text + " " + lineChecksum(text) + "\n";
  std::lock_guard guard(lock_);
  // One write() of the whole line with O_APPEND: lines never interleave.
  const int fd = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) throwIoError(path_, "cannot open the journal", errno);
  const off_t before = ::lseek(fd, 0, SEEK_END);
  const ssize_t n = ::write(fd, line.data(), line.size());
  const int err = errno;
  // A short write (a full disk) must not leave a fragment that would end
  // the journal before the lines appended after it.
  if (n != ssize_t(line.size()) && before >= 0 && ::ftruncate(fd, before) != 0) {
  }
  ::close(fd);
  if (n != ssize_t(line.size()))
    throwIoError(path_, "cannot append to the journal", n < 0 ? err : ENOSPC);
  entries_.push_back(fields);
}

void Journal::clear() {
  std::lock_guard guard(lock_);
  std::error_code error;
  fs::remove(path_, error);
  if (error) throwIoError(path_, "cannot remove", error);
  entries_.clear();
}

namespace {

void diff(const nlohmann::json& before, const nlohmann::json& now, const std::string& where,
          std::string& out) {
  if (before.is_object() && now.is_object()) {
    for (auto it = before.begin(); it != before.end(); ++it) {
      const std::string key = where.empty() ? it.key() : where + "." + it.key();
      if (!now.contains(it.key()))
        out += key + ": " + jsonText(it.value()) + " before, absent now\n";
      else
        diff(it.value(), now[it.key()], key, out);
    }
    for (auto it = now.begin(); it != now.end(); ++it)
      if (!before.contains(it.key()))
        out += (where.empty() ? it.key() : where + "." + it.key()) + ": absent before, " +
               jsonText(it.value()) + " now\n";
    return;
  }
  if (before.is_array() && now.is_array() && before.size() == now.size()) {
    for (size_t i = 0; i < before.size(); ++i)
      diff(before[i], now[i], where + "[" + std::to_string(i) + "]", out);
    return;
  }
  if (before != now)
    out += where + ": " + jsonText(before) + " before, " + jsonText(now) + " now\n";
}

}  // namespace

std::string manifestDifferences(const std::string& before, const std::string& now) {
  const auto b = nlohmann::json::parse(before, nullptr, false);
  const auto n = nlohmann::json::parse(now, nullptr, false);
  if (b.is_discarded()) return "the manifest is not valid JSON\n";
  std::string out;
  diff(b, n, "", out);
  return out;
}

}  // namespace svodag
