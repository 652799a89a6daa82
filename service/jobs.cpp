#include "service/jobs.h"

#include "service/child_output.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <poll.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/crash_point.h"
#include "core/error.h"
#include "formats/file_io.h"
#include "service/paths.h"

namespace svodag::service {

namespace {

double now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

JobState parseState(const std::string& s) {
  if (s == "queued") return JobState::Queued;
  if (s == "running") return JobState::Running;
  if (s == "done") return JobState::Done;
  if (s == "failed") return JobState::Failed;
  if (s == "waiting_for_disk") return JobState::WaitingForDisk;
  return JobState::Cancelled;
}

// SIGTERM, and SIGCONT so that a stopped build (an operator's SIGSTOP, a
// test holding it) gets it too and exits.
void terminate(pid_t pid) {
  ::kill(pid, SIGTERM);
  ::kill(pid, SIGCONT);
}

// A fresh id: 16 hex digits from the kernel's random source.
std::string newId() {
  uint64_t bits = 0;
  const int fd = ::open("/dev/urandom", O_RDONLY | O_CLOEXEC);
  if (fd < 0 || ::read(fd, &bits, sizeof bits) != ssize_t(sizeof bits)) {
    if (fd >= 0) ::close(fd);
    throw Error(ErrorKind::Io, "/dev/urandom: cannot read");
  }
  ::close(fd);
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(bits));
  return text;
}

// The error of a failed SQLite call, with its cause told from the result
// code (and, for an I/O error, the errno under it), never from its words.
JobsDatabaseError databaseError(sqlite3* db, int rc, const std::string& why) {
  const int primary = rc & 0xff;
  const int err = sqlite3_system_errno(db);
  // SQLITE_FULL may come with no errno (SQLite's own size check): it is the disk's.
  const int systemError =
      primary == SQLITE_FULL && !isDiskFull(err)                                        ? ENOSPC
      : primary == SQLITE_IOERR || primary == SQLITE_FULL || primary == SQLITE_CANTOPEN ? err
                                                                                        : 0;
  return JobsDatabaseError("jobs database: " + why, systemError,
                           primary == SQLITE_BUSY || primary == SQLITE_LOCKED);
}

// With crash point NAME in mode enospc, the write that follows fails as
// SQLite's on a full disk does (SQLITE_FULL): tests/serve_io_test.sh.
void diskFullPoint(sqlite3* db, const char* name) {
  std::error_code full;
  crashPoint(name, full);
  if (full) throw databaseError(db, SQLITE_FULL, sqlite3_errstr(SQLITE_FULL));
}

class Statement {
 public:
  Statement(sqlite3* db, const char* sql) : db_(db) {
    if (const int rc = sqlite3_prepare_v2(db, sql, -1, &s_, nullptr); rc != SQLITE_OK)
      throw databaseError(db, rc, sqlite3_errmsg(db));
  }
  ~Statement() { sqlite3_finalize(s_); }
  Statement& bind(int i, const std::string& v) {
    return check(sqlite3_bind_text(s_, i, v.c_str(), int(v.size()), SQLITE_TRANSIENT));
  }
  Statement& bind(int i, double v) { return check(sqlite3_bind_double(s_, i, v)); }
  bool step() {
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw databaseError(db_, rc, sqlite3_errmsg(db_));
  }
  std::string text(int i) {
    const unsigned char* t = sqlite3_column_text(s_, i);
    return t ? reinterpret_cast<const char*>(t) : "";
  }
  double number(int i) { return sqlite3_column_double(s_, i); }

 private:
  Statement& check(int rc) {
    if (rc != SQLITE_OK) throw databaseError(db_, rc, sqlite3_errmsg(db_));
    return *this;
  }
  sqlite3* db_;
  sqlite3_stmt* s_ = nullptr;
};

void execute(sqlite3* db, const char* sql) {
  char* message = nullptr;
  if (const int rc = sqlite3_exec(db, sql, nullptr, nullptr, &message); rc != SQLITE_OK) {
    const std::string why = message ? message : "?";
    sqlite3_free(message);
    throw databaseError(db, rc, why);
  }
}

std::string requestJson(const BuildRequest& r) {
  return nlohmann::json{{"input_path", r.inputPath},
                        {"input", r.inputName},
                        {"uploaded", r.uploaded},
                        {"upload_folder", r.uploadFolder},
                        {"side_files_under", r.sideFilesUnder},
                        {"depth", r.depth},
                        {"mode", r.mode},
                        {"fill", r.fill},
                        {"colour", r.colour},
                        {"colour_error", r.colourError}}
      .dump();
}

BuildRequest parseRequest(const std::string& text) {
  const auto j = nlohmann::json::parse(text);
  BuildRequest r;
  r.inputPath = j.at("input_path");
  r.inputName = j.at("input");
  r.uploaded = j.at("uploaded");
  r.depth = j.at("depth");
  r.mode = j.at("mode");
  r.fill = j.at("fill");
  // Absent from a job queued by a server before colour options.
  r.uploadFolder = j.value("upload_folder", "");
  r.sideFilesUnder = j.value("side_files_under", "");
  r.colour = j.value("colour", true);
  r.colourError = j.value("colour_error", 0);
  return r;
}

// The lock that makes a root one server's: two would run the same queued
// jobs into the same work directories and database rows. Held by the open
// descriptor (not inherited by the builds: O_CLOEXEC) until the process ends.
int lockRoot(const std::string& root, const std::string& dir) {
  const std::string path = dir + "/lock";
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_NOFOLLOW | O_CLOEXEC, 0644);
  if (fd < 0) throwIoError(path, "cannot open the lock", errno);
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    char pid[32] = {};
    const ssize_t n = ::pread(fd, pid, sizeof pid - 1, 0);
    ::close(fd);
    if (err != EWOULDBLOCK) throwIoError(path, "cannot lock", err);
    const std::string holder = n > 0 ? std::string(pid, size_t(n)) : std::string("?");
    throw Error(ErrorKind::Usage,
                root + ": another svodag-serve (pid " + holder.substr(0, holder.find('\n')) +
                    ") is serving this root; stop it first, or give another --root");
  }
  const std::string self = std::to_string(::getpid()) + "\n";
  // The pid is only for the message above: the lock holds without it.
  [[maybe_unused]] const bool noted =
      ::ftruncate(fd, 0) == 0 && ::pwrite(fd, self.data(), self.size(), 0) == ssize_t(self.size());
  return fd;
}

// The root's folders, listed through error codes (folderEntries; they are
// made by createFolder): std::filesystem's throwing calls would escape as
// filesystem_error (svodag-serve's exit 70).
std::vector<std::filesystem::path> entriesOf(const std::string& folder) {
  std::vector<std::filesystem::path> entries;
  std::error_code ignored;
  for (const std::string& path : folderEntries(folder))
    entries.push_back(std::filesystem::absolute(path, ignored));
  return entries;
}

// An error of a build as a client may see it: the input named as the client
// named it, the server's files relative to the root.
std::string errorForClients(const std::string& text, const std::string& root,
                            const BuildRequest& r) {
  std::string out = text;
  for (size_t at = 0; !r.inputPath.empty() && (at = out.find(r.inputPath, at)) != std::string::npos;
       at += r.inputName.size())
    out.replace(at, r.inputPath.size(), r.inputName);
  // An archive's other members as they are named in it.
  const std::string folder = r.uploadFolder.empty() ? "" : r.uploadFolder + "/";
  for (size_t at = 0; !folder.empty() && (at = out.find(folder, at)) != std::string::npos;)
    out.erase(at, folder.size());
  return relativeTo(out, root);
}

}  // namespace

bool failedForLackOfDisk(int exitCode, const std::string& lastLine) {
  return exitCode == int(ErrorKind::Io) &&
         lastLine == std::string(kFailureKindPrefix) + std::string(kFailureKindDiskFull);
}

std::string uploadOf(const BuildRequest& r) {
  return r.uploadFolder.empty() ? r.inputPath : r.uploadFolder;
}

struct JobRunner::Database {
  sqlite3* handle = nullptr;
  ~Database() { sqlite3_close(handle); }
};

std::string jobStateName(JobState s) {
  switch (s) {
    case JobState::Queued:
      return "queued";
    case JobState::Running:
      return "running";
    case JobState::Done:
      return "done";
    case JobState::Failed:
      return "failed";
    case JobState::Cancelled:
      return "cancelled";
    case JobState::WaitingForDisk:
      return "waiting_for_disk";
  }
  return "?";
}

JobRunner::JobRunner(RunnerConfig config) : config_(std::move(config)) {
  const std::string dir = config_.root + "/.svodag-serve";
  createFolder(dir);
  rootLock_ = lockRoot(config_.root, dir);  // before anything in the root is touched
  createFolder(config_.root + "/.work");
  createFolder(config_.root + "/.uploads");
  const std::string path = dir + "/jobs.db";
  db_ = std::make_unique<Database>();
  if (sqlite3_open(path.c_str(), &db_->handle) != SQLITE_OK)
    throw Error(ErrorKind::Io, path + ": cannot open the jobs database");
  sqlite3_busy_timeout(db_->handle, 5000);
  // WAL with full sync: a job the server answered 202 for survives a crash.
  execute(db_->handle,
          "PRAGMA journal_mode=WAL; PRAGMA synchronous=FULL;"
          "CREATE TABLE IF NOT EXISTS jobs (seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT UNIQUE "
          "NOT NULL,"
          " state TEXT NOT NULL, request TEXT NOT NULL, error TEXT NOT NULL DEFAULT '',"
          " created REAL NOT NULL, started REAL NOT NULL DEFAULT 0, finished REAL NOT NULL DEFAULT "
          "0);");
  // Jobs a previous server left running are first in line: they resume.
  Statement running(db_->handle, "SELECT id FROM jobs WHERE state = 'running' ORDER BY seq");
  while (running.step()) queue_.push_back(running.text(0));
  Statement queued(db_->handle, "SELECT id FROM jobs WHERE state = 'queued' ORDER BY seq");
  while (queued.step()) queue_.push_back(queued.text(0));
  try {
    execute(db_->handle, "UPDATE jobs SET state = 'queued' WHERE state = 'running';");
  } catch (const Error& e) {
    // A server started again on a full disk serves: those jobs stay
    // "running" in the database and are run from the queue all the same.
    if (!e.diskFull()) throw;
    std::fprintf(stderr, "svodag-serve: the jobs left running stay so until they end: %s\n",
                 e.what());
  }
  // Jobs waiting for disk go on waiting: from the free space of now, not of
  // their failure, so a disk still as short restarts none of them.
  Statement waiting(db_->handle,
                    "SELECT id FROM jobs WHERE state = 'waiting_for_disk' ORDER BY seq");
  const FreeSpace freeNow = freeSpace().value_or(FreeSpace{});
  while (waiting.step()) waitingForDisk_.push_back({waiting.text(0), freeNow});
  std::vector<std::string> owners = queue_;  // of an upload or a work directory
  for (const WaitingForDisk& w : waitingForDisk_) owners.push_back(w.id);
  // Uploads that no waiting job will read: cut short by a server that died
  // while receiving them, or left by one that died before it could delete.
  std::vector<std::string> keep;
  for (const std::string& id : owners)
    if (auto job = loadLocked(id); job && job->request.uploaded)
      keep.push_back(uploadOf(job->request));
  for (const std::filesystem::path& entry : entriesOf(config_.root + "/.uploads")) {
    if (std::find(keep.begin(), keep.end(), entry.string()) == keep.end()) {
      std::error_code ignored;
      std::filesystem::remove_all(entry, ignored);  // a folder unpacked, or a file
    }
  }
  // Work directories no waiting job will resume: of jobs that ended while a
  // server died before it removed them, or of no job at all.
  for (const std::filesystem::path& entry : entriesOf(config_.root + "/.work")) {
    if (std::find(owners.begin(), owners.end(), entry.filename().string()) == owners.end()) {
      std::error_code ignored;
      std::filesystem::remove_all(entry, ignored);
    }
  }
  durations_.bounds = {1, 10, 60, 600, 3600, 36000};
  durations_.counts.assign(durations_.bounds.size() + 1, 0);
}

void JobRunner::stop() {
  {
    std::lock_guard lock(mutex_);
    if (stopping_) return;
    stopping_ = true;
    // The builds stop with the server and resume when it starts again:
    // their jobs stay "running" (run() sees stopping_ and records nothing).
    for (auto& [id, live] : live_)
      if (live.pid > 0) ::kill(live.pid, SIGKILL);
  }
  wake_.notify_all();
  stopped_.notify_all();
  for (auto& t : workers_) t.join();
  workers_.clear();
  if (diskWatcher_.joinable()) diskWatcher_.join();
}

JobRunner::~JobRunner() {
  stop();
  db_.reset();  // closed while the root is still ours
  ::close(rootLock_);
}

void JobRunner::start() {
  for (int i = 0; i < std::max(1, config_.maxRunning); ++i)
    workers_.emplace_back([this] { work(); });
  diskWatcher_ = std::thread([this] { watchDisk(); });
}

size_t JobRunner::queued() {
  std::lock_guard lock(mutex_);
  return queue_.size() + waitingForDisk_.size();
}

std::optional<JobRunner::FreeSpace> JobRunner::freeSpace() {
  struct statvfs fs {};
  if (::statvfs(config_.root.c_str(), &fs) != 0) return std::nullopt;  // the writes will tell
  return FreeSpace{uint64_t(fs.f_bavail) * fs.f_frsize, uint64_t(fs.f_favail)};
}

std::optional<uint64_t> JobRunner::freeBytes() {
  const std::optional<FreeSpace> free = freeSpace();
  return free ? std::optional<uint64_t>(free->bytes) : std::nullopt;
}

uint64_t JobRunner::spareBytes() {
  const std::optional<uint64_t> free = freeBytes();
  if (!free) return UINT64_MAX;
  return *free > config_.diskReserveBytes ? *free - config_.diskReserveBytes : 0;
}

std::optional<std::string> JobRunner::diskShortFor(uint64_t bytes) {
  if (config_.diskReserveBytes == 0) return std::nullopt;  // none: the writes meet the disk
  const std::optional<uint64_t> free = freeBytes();
  if (!free || *free >= config_.diskReserveBytes + bytes) return std::nullopt;
  return std::to_string(*free) + " bytes are free on the server's disk and it keeps " +
         std::to_string(config_.diskReserveBytes) + " for the running builds (--disk-reserve)" +
         (bytes > 0 ? ", " + std::to_string(bytes) + " more do not fit" : "") + "; try again later";
}

void JobRunner::watchDisk() {
  std::unique_lock lock(mutex_);
  while (!stopped_.wait_for(lock, std::chrono::seconds(1), [&] { return stopping_; })) {
    if (waitingForDisk_.empty()) continue;
    const std::optional<FreeSpace> free = freeSpace();
    if (!free) continue;
    const uint64_t growth = std::max(config_.diskReserveBytes, kResumeGrowth);
    // Oldest first, each at the head of the queue: they were started before
    // anything queued now.
    std::vector<std::string> resumed;
    for (const WaitingForDisk& w : waitingForDisk_)  // not one whose worker is still ending it
      if ((free->bytes >= w.freeAtFailure.bytes + growth ||
           (w.freeAtFailure.inodes < kResumeInodes &&
            free->inodes >= w.freeAtFailure.inodes + kResumeInodes)) &&
          live_.count(w.id) == 0)
        resumed.push_back(w.id);
    for (auto it = resumed.rbegin(); it != resumed.rend(); ++it) {
      try {
        Statement update(db_->handle,
                         "UPDATE jobs SET state = 'queued', error = '' WHERE id = ? AND "
                         "state = 'waiting_for_disk'");
        update.bind(1, *it).step();
      } catch (const Error&) {
        continue;  // the database cannot be written yet: the next second
      }
      std::erase_if(waitingForDisk_, [&](const WaitingForDisk& w) { return w.id == *it; });
      queue_.insert(queue_.begin(), *it);
      wake_.notify_one();
    }
  }
}

std::optional<std::string> JobRunner::submit(const BuildRequest& request) {
  std::lock_guard lock(mutex_);
  if (queue_.size() + waitingForDisk_.size() >= size_t(std::max(0, config_.maxQueued)))
    return std::nullopt;
  const std::string id = newId();
  crashPoint("job-submit");  // tests/serve_io_test.sh fails it as a full disk would
  Statement insert(db_->handle,
                   "INSERT INTO jobs (id, state, request, created) VALUES (?, 'queued', ?, ?)");
  insert.bind(1, id).bind(2, requestJson(request)).bind(3, now()).step();
  queue_.push_back(id);
  wake_.notify_one();
  return id;
}

std::optional<JobStatus> JobRunner::loadLocked(const std::string& id) {
  Statement select(
      db_->handle,
      "SELECT state, request, error, created, started, finished FROM jobs WHERE id = ?");
  select.bind(1, id);
  if (!select.step()) return std::nullopt;
  JobStatus s;
  s.id = id;
  s.state = parseState(select.text(0));
  s.request = parseRequest(select.text(1));
  s.error = select.text(2);
  s.created = select.number(3), s.started = select.number(4), s.finished = select.number(5);
  if (auto it = live_.find(id); it != live_.end() && s.state == JobState::Running) {
    s.stage = it->second.stage;
    s.percent = it->second.percent;
    s.etaSeconds = it->second.eta;
  }
  return s;
}

std::optional<JobStatus> JobRunner::status(const std::string& id) {
  std::lock_guard lock(mutex_);
  return loadLocked(id);
}

bool JobRunner::cancel(const std::string& id) {
  std::lock_guard lock(mutex_);
  const auto job = loadLocked(id);
  if (!job) return false;
  // Taken by a worker but not yet marked running: cancel it as running.
  const bool taken = live_.count(id) > 0;
  // Recorded waiting (under this lock): no build runs, even while its
  // worker still ends (that cancel was lost).
  const bool waiting = std::any_of(waitingForDisk_.begin(), waitingForDisk_.end(),
                                   [&](const WaitingForDisk& w) { return w.id == id; });
  if ((job->state == JobState::Queued && !taken) || waiting) {
    diskFullPoint(db_->handle, "job-cancel-record");
    Statement update(db_->handle, "UPDATE jobs SET state = 'cancelled', finished = ? WHERE id = ?");
    update.bind(1, now()).bind(2, id).step();
    // Out of the queues once recorded: a cancel that cannot be (a full disk) changes nothing.
    std::erase(queue_, id);
    std::erase_if(waitingForDisk_, [&](const WaitingForDisk& w) { return w.id == id; });
    removeUpload(job->request);
    removeWork(id);
  } else if (job->state == JobState::Running || taken) {
    Live& live = live_[id];
    live.cancelRequested = true;
    if (live.pid > 0) terminate(live.pid);
  }
  return true;
}

void JobRunner::setState(const std::string& id, JobState state, const std::string& error,
                         FreeSpace freeAtFailure) {
  std::lock_guard lock(mutex_);
  if (state == JobState::Running) {
    Statement update(db_->handle, "UPDATE jobs SET state = 'running', started = ? WHERE id = ?");
    update.bind(1, now()).bind(2, id).step();
    return;
  }
  if (state == JobState::WaitingForDisk) {  // not finished: it resumes
    Statement update(db_->handle, "UPDATE jobs SET state = ?, error = ? WHERE id = ?");
    update.bind(1, jobStateName(state)).bind(2, error).bind(3, id).step();
    waitingForDisk_.push_back({id, freeAtFailure});  // as the record says, under its lock
    return;
  }
  Statement update(db_->handle, "UPDATE jobs SET state = ?, error = ?, finished = ? WHERE id = ?");
  update.bind(1, jobStateName(state)).bind(2, error).bind(3, now()).bind(4, id).step();
}

void JobRunner::work() {
  for (bool told = false;;) {
    std::string id;
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      // The reserve is the running builds': a new one waits for it (a
      // build that starts alone and finds the disk short waits for disk).
      if (!live_.empty() && config_.diskReserveBytes > 0 && spareBytes() == 0) {
        if (!told)
          std::fprintf(stderr,
                       "svodag-serve: job %s waits to start: the disk's free space is under the "
                       "--disk-reserve of %llu bytes kept for the running builds\n",
                       queue_.front().c_str(),
                       static_cast<unsigned long long>(config_.diskReserveBytes));
        told = true;
        wake_.wait_for(lock, std::chrono::seconds(1));
        continue;
      }
      told = false;
      id = queue_.front();
      queue_.erase(queue_.begin());
      live_[id] = Live{};
    }
    try {
      run(id);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "svodag-serve: job %s: %s\n", id.c_str(), e.what());
      if (record(id, JobState::Failed, relativeTo(e.what(), config_.root))) removeWork(id);
    }
    std::lock_guard lock(mutex_);
    live_.erase(id);
  }
}

void JobRunner::removeWork(const std::string& id) {
  std::error_code ignored;
  std::filesystem::remove_all(config_.root + "/.work/" + id, ignored);
}

void JobRunner::finish(const std::string& id, const BuildRequest& request, JobState state,
                       const std::string& error) {
  // The end is recorded first: a server that dies before the files go
  // leaves debris its successor removes, never a job that runs again
  // without its upload or work.
  crashPoint("job-ended");  // tests/serve_disk_full_test.sh fills the disk here
  if (!record(id, state, errorForClients(error, config_.root, request))) return;
  crashPoint("job-finish");  // tests kill the server here
  // Nothing resumes an ended job: its work directory and upload go.
  removeWork(id);
  removeUpload(request);
}

void JobRunner::waitForDisk(const std::string& id, const BuildRequest& request,
                            const std::string& error) {
  // Measured now, before a record that may wait for room itself.
  const FreeSpace freeAtFailure = freeSpace().value_or(FreeSpace{});
  if (!record(id, JobState::WaitingForDisk,
              errorForClients(error, config_.root, request) +
                  " (the job waits for disk: it resumes, its finished work kept, once the "
                  "server's disk has more room)",
              freeAtFailure))
    return;
  {
    std::lock_guard lock(mutex_);
    // A cancel that came while the build ended found no build to stop.
    if (!live_[id].cancelRequested) return;
    std::erase_if(waitingForDisk_, [&](const WaitingForDisk& w) { return w.id == id; });
  }
  finish(id, request, JobState::Cancelled, "");
}

bool JobRunner::record(const std::string& id, JobState state, const std::string& error,
                       FreeSpace freeAtFailure) {
  for (bool told = false;;) {
    try {
      setState(id, state, error, freeAtFailure);
      return true;
    } catch (const Error& e) {
      if (!told)
        std::fprintf(stderr, "svodag-serve: job %s: its end is not recorded yet, retrying: %s\n",
                     id.c_str(), e.what());
      told = true;
    }
    std::unique_lock lock(mutex_);
    if (stopped_.wait_for(lock, std::chrono::seconds(1), [&] { return stopping_; })) return false;
  }
}

void JobRunner::removeUpload(const BuildRequest& request) {
  if (!request.uploaded) return;
  std::error_code ignored;
  std::filesystem::remove_all(uploadOf(request), ignored);
}

void JobRunner::run(const std::string& id) {
  std::optional<JobStatus> job = status(id);
  // Running: left so by a server that died, on a disk too full to say queued.
  if (!job || (job->state != JobState::Queued && job->state != JobState::Running)) return;
  try {
    runLoaded(id, *job);
  } catch (const Error& e) {
    // The server's own calls for the job that meet a full disk (by the
    // errno, the jobs database's too): it waits, as a build's exit 5 does.
    if (!e.diskFull()) throw;
    waitForDisk(id, job->request, e.what());
  }
}

void JobRunner::runLoaded(const std::string& id, const JobStatus& job) {
  bool cancelledEarly = false;
  {
    std::lock_guard lock(mutex_);
    cancelledEarly = live_[id].cancelRequested;
  }
  if (cancelledEarly)
    return finish(id, job.request, JobState::Cancelled, "");  // between the queue and here
  const std::string output = config_.root + "/" + id + ".svdag";
  const double started = now();
  // A build that finished while the previous server died before it could
  // say so: its output is whole (renamed into place), the job is done.
  std::error_code looked;
  const bool built = std::filesystem::exists(output, looked);
  crashPoint("job-output-status", looked);  // tests/serve_io_test.sh: a full disk here
  if (looked) throwIoError(output, "cannot read its status", looked);  // fails, or waits (run)
  if (!built) {
    try {
      setState(id, JobState::Running, "");
    } catch (const Error& e) {
      // Only the start is not recorded: the build runs, and meets the full
      // disk itself (it waits for disk); its end is recorded once there is room.
      if (!e.diskFull()) throw;
      std::fprintf(stderr, "svodag-serve: job %s: its start is not recorded: %s\n", id.c_str(),
                   e.what());
    }
    std::string error;
    int exitCode = 0;
    bool cancelled = false, shortOfDisk = false;
    // The work directory is locked by a build of a server that just died
    // until the kernel has reaped it: try again for a while.
    for (int attempt = 0;; ++attempt) {
      exec(id, job, error, exitCode, shortOfDisk, cancelled);
      if (cancelled || exitCode != int(ErrorKind::Busy) || attempt >= 20) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(250));
    }
    {
      std::lock_guard lock(mutex_);
      if (stopping_) return;  // killed with the server: it stays "running" and resumes
    }
    // A build that finished before the cancel reached it is done.
    if (cancelled && exitCode != 0) return finish(id, job.request, JobState::Cancelled, "");
    if (shortOfDisk) return waitForDisk(id, job.request, error);
    if (exitCode != 0)
      return finish(
          id, job.request, JobState::Failed,
          error.empty() ? "the build exited with code " + std::to_string(exitCode) : error);
  }
  finish(id, job.request, JobState::Done, "");
  std::lock_guard lock(mutex_);
  const double seconds = now() - started;
  for (size_t b = 0; b < durations_.bounds.size(); ++b)
    if (seconds <= durations_.bounds[b]) ++durations_.counts[b];
  ++durations_.counts.back();
  durations_.sum += seconds;
  ++durations_.count;
}

void JobRunner::exec(const std::string& id, const JobStatus& job, std::string& error, int& exitCode,
                     bool& shortOfDisk, bool& cancelled) {
  const BuildRequest& r = job.request;
  std::vector<std::string> args = {config_.svodagBinary,
                                   "build",
                                   r.inputPath,
                                   "-o",
                                   config_.root + "/" + id + ".svdag",
                                   "--depth",
                                   std::to_string(r.depth),
                                   "--mode",
                                   r.mode,
                                   "--fill",
                                   r.fill,
                                   "--work",
                                   config_.root + "/.work/" + id,
                                   "--progress",
                                   "json",
                                   "--strict"};
  // The files the mesh names (MTL, textures, glTF buffers and images) lie
  // under its own folder: an upload names no other file of the server.
  if (!r.sideFilesUnder.empty()) args.insert(args.end(), {"--side-files-under", r.sideFilesUnder});
  // A solid fill's inside voxels have no surface to take a colour from (the
  // build refuses colour with it).
  if (!r.colour || r.fill == "solid")
    args.push_back("--no-colour");
  else if (r.colourError > 0)
    args.insert(args.end(), {"--colour-error", std::to_string(r.colourError)});
  if (config_.threadsPerBuild > 0)
    args.insert(args.end(), {"--threads", std::to_string(config_.threadsPerBuild)});
  if (!config_.memoryPerBuild.empty())
    args.insert(args.end(), {"--memory", config_.memoryPerBuild});
  if (config_.maxVoxelsPerBuild > 0)
    args.insert(args.end(), {"--max-voxels", std::to_string(config_.maxVoxelsPerBuild)});
  if (config_.maxDiskPerBuild > 0)
    args.insert(args.end(), {"--max-disk", std::to_string(config_.maxDiskPerBuild)});
  // A process group of its own: Ctrl-C at the server's terminal, or a
  // service manager signalling the server's group, must not kill the build
  // (the server stops it, and it resumes at the next start).
  const Child child = startChild(args, "the build", ChildPipe::Stderr, [] { ::setpgid(0, 0); });
  const pid_t pid = child.pid;
  {
    std::lock_guard lock(mutex_);
    live_[id].pid = pid;
    if (stopping_)
      ::kill(pid, SIGKILL);
    else if (live_[id].cancelRequested)
      terminate(pid);
  }
  // The progress lines (JSON) update the job; any other line is kept as
  // the error text, but for the failure-kind line (failedForLackOfDisk).
  std::string buffer, lastError, lastLine;
  // Past the time limit the build is killed; its pipe then ends.
  const bool timedOut = readChildOutput(
      child.output, pid, config_.timeLimitSeconds, [&](const char* data, size_t size) {
        buffer.append(data, size);
        if (buffer.size() > (1u << 20) && buffer.find('\n') == std::string::npos)
          buffer.erase(0, buffer.size() - 4096);  // no newline: keep the tail
        for (size_t newline; (newline = buffer.find('\n')) != std::string::npos;) {
          const std::string line = buffer.substr(0, newline);
          buffer.erase(0, newline + 1);
          const auto j = nlohmann::json::parse(line, nullptr, false);
          if (!j.is_object() || !j.contains("event")) {
            if (line.empty()) continue;
            lastLine = line;
            if (line.rfind(kFailureKindPrefix, 0) != 0) lastError = line;
            continue;
          }
          std::lock_guard lock(mutex_);
          Live& live = live_[id];
          if (j.contains("stage") && j["stage"].is_string()) live.stage = j["stage"];
          live.percent = j.contains("percent") && j["percent"].is_number()
                             ? std::optional<double>(j["percent"].get<double>())
                             : std::nullopt;
          live.eta = j.contains("eta_s") && j["eta_s"].is_number()
                         ? std::optional<double>(j["eta_s"].get<double>())
                         : std::nullopt;
        }
      });
  ::close(child.output);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  std::lock_guard lock(mutex_);
  live_[id].pid = 0;
  cancelled = live_[id].cancelRequested;
  exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  error = lastError.rfind("svodag: ", 0) == 0 ? lastError.substr(8) : lastError;
  shortOfDisk = !timedOut && failedForLackOfDisk(exitCode, lastLine);
  if (timedOut)
    error =
        "the build exceeded the time limit of " + std::to_string(config_.timeLimitSeconds) + " s";
}

std::map<std::string, uint64_t> JobRunner::countsByState() {
  std::lock_guard lock(mutex_);
  std::map<std::string, uint64_t> counts;
  for (JobState s : {JobState::Queued, JobState::Running, JobState::Done, JobState::Failed,
                     JobState::Cancelled, JobState::WaitingForDisk})
    counts[jobStateName(s)] = 0;
  Statement select(db_->handle, "SELECT state, COUNT(*) FROM jobs GROUP BY state");
  while (select.step()) counts[select.text(0)] = uint64_t(select.number(1));
  return counts;
}

JobRunner::Durations JobRunner::durations() {
  std::lock_guard lock(mutex_);
  return durations_;
}

}  // namespace svodag::service
