#pragma once
// Build jobs: kept in an embedded SQLite database (ROOT/.svodag-serve/jobs.db),
// run by a bounded pool, each as a child `svodag build` process with its own
// work directory (ROOT/.work/ID), so that
//   - the server survives whatever a build does (memory, crashes),
//   - cancelling is killing the child,
//   - a server killed mid-build (its children die with it: PR_SET_PDEATHSIG)
//     finds the job "running" when it starts again, queues it first, and the
//     build resumes from its work directory: the same bytes as a build never
//     interrupted (the out-of-core build's resume, pipeline/workdir.h).
// A job's DAG is ROOT/ID.svdag, written atomically by the build. The work
// directory lives only while the job can resume: it is removed when the job
// ends (done, failed or cancelled; one that ran out of disk waits for it and
// resumes), and a server that starts removes those no waiting job owns. One server per root: the
// runner holds an exclusive lock on ROOT/.svodag-serve/lock for its life, and a second one is
// refused. SQLite is jobs.cpp's alone: this header names only the runner's handle.
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "core/error.h"

namespace svodag::service {

// WaitingForDisk: the build failed for lack of disk; its work directory and
// upload are kept and it is queued again once the root's file system has room.
enum class JobState { Queued, Running, Done, Failed, Cancelled, WaitingForDisk };
std::string jobStateName(JobState s);

// A read or write of the jobs database that failed. A full disk under it
// (SQLITE_FULL, or an I/O error with ENOSPC or EDQUOT) is its Error's errno,
// as for any other file call (diskFull(): 507, or the job waits for disk);
// the database held by another connection (SQLITE_BUSY, SQLITE_LOCKED) is
// busy() (503); anything else (read-only, corrupt) is 500.
class JobsDatabaseError : public Error {
 public:
  JobsDatabaseError(const std::string& message, int systemError, bool busy)
      : Error(ErrorKind::Io, message, systemError), busy_(busy) {}
  bool busy() const { return busy_; }

 private:
  bool busy_;
};

// Whether a build's exit status and the last line it wrote on stderr
// (progress lines aside) say it ran out of disk: exit 5 and "svodag:
// failure-kind: disk-full", which svodag writes for ENOSPC, EDQUOT or its
// free-space refusal (apps/commands.h, failureReport). Never the message's
// text: a file's name or a translated strerror would mislead it. Such a job
// waits for disk and resumes instead of failing.
bool failedForLackOfDisk(int exitCode, const std::string& lastLine);

struct BuildRequest {
  std::string inputPath;  // absolute: under --inputs, or the uploaded file
  std::string inputName;  // as the client gave it ("upload.ply" for uploads)
  bool uploaded = false;  // the input is ours to delete when the job ends
  // An upload's own folder (ROOT/.uploads/upload-X.d: the mesh and, from an
  // archive, its side files), removed with the job; empty for a job queued
  // before uploads had folders (its upload is inputPath alone).
  std::string uploadFolder;
  // Where the mesh's side files must lie (svodag build --side-files-under):
  // the upload's folder, or --inputs; empty: anywhere.
  std::string sideFilesUnder;
  int depth = 12;
  std::string mode = "conservative";
  std::string fill = "surface";
  bool colour = true;   // off: --no-colour (and always for a solid fill)
  int colourError = 0;  // --colour-error, 0..255
};

// What of ROOT/.uploads a job's upload is: its folder, or (a job queued
// before uploads had folders) its file.
std::string uploadOf(const BuildRequest& r);

struct JobStatus {
  std::string id;
  JobState state = JobState::Queued;
  BuildRequest request;
  std::string stage;                 // of a running build
  std::optional<double> percent;     // of the stage
  std::optional<double> etaSeconds;  // of the stage
  std::string error;
  double created = 0, started = 0, finished = 0;  // Unix seconds; 0: not yet
};

struct RunnerConfig {
  std::string root;
  std::string svodagBinary;  // the `svodag` that builds
  int maxRunning = 1;        // builds at once; the rest queue
  // Builds that may wait to run: each may hold an upload of up to
  // --max-upload, so the queue is bounded like the uploads are.
  int maxQueued = kDefaultMaxQueued;
  static constexpr int kDefaultMaxQueued = 64;
  int threadsPerBuild = 0;     // --threads of each build (0: its default)
  std::string memoryPerBuild;  // --memory of each build ("" : its default)
  // Wall seconds one run of a build may take before it is killed and its job
  // fails (0: no limit). A build held up (stopped, swapping) counts too.
  int timeLimitSeconds = kDefaultBuildTimeLimitSeconds;
  static constexpr int kDefaultBuildTimeLimitSeconds =
      6 * 3600;  // the bunny at depth 17: 16 min (docs/scaling.md)
  // --max-voxels and --max-disk of each build (0: none): a job past them
  // fails with the build's message (service/README.md, "Limits").
  uint64_t maxVoxelsPerBuild = kDefaultBuildMaxVoxels;
  uint64_t maxDiskPerBuild = kDefaultBuildMaxDisk;
  // About what the time limit allows at 20 ns per voxel (docs/scaling.md);
  // the bunny at depth 17 (58.8 G voxels) needs a work directory of about 16 GB.
  static constexpr uint64_t kDefaultBuildMaxVoxels = uint64_t{1} << 40;
  static constexpr uint64_t kDefaultBuildMaxDisk = uint64_t{64} << 30;
  // Bytes of the root's file system kept free for the running builds
  // (--disk-reserve): uploads and new jobs that would take the free space
  // below it are refused 507, and a queued job waits for it while another
  // build runs. A default, not an estimate of any build's need: give what the
  // largest build's work directory takes (docs/scaling.md).
  uint64_t diskReserveBytes = kDefaultDiskReserve;
  static constexpr uint64_t kDefaultDiskReserve = uint64_t{1} << 30;
};

class JobRunner {
 public:
  // Locks the root (throws svodag::Error(Usage) naming the other server when
  // one holds it), opens (or creates) the database; jobs left running are
  // queued again.
  explicit JobRunner(RunnerConfig config);
  ~JobRunner();  // stops the workers and kills running builds (they resume next time)

  void start();
  // Kills the running builds and joins the workers; their jobs stay
  // "running" and resume at the next start. Call it before the server goes.
  void stop();
  // The new job's id; nullopt when maxQueued builds wait already.
  std::optional<std::string> submit(const BuildRequest& request);
  size_t queued();  // builds waiting to run (for a worker, or for disk)
  // Why `bytes` more would take the root's free space below the reserve, as
  // a client is told; nullopt when they fit (or the free space is unknown,
  // or there is no reserve).
  std::optional<std::string> diskShortFor(uint64_t bytes);
  // The bytes that may still be written before the reserve (unknown: max).
  uint64_t spareBytes();
  int maxQueued() const { return config_.maxQueued; }
  std::optional<JobStatus> status(const std::string& id);
  // False when there is no such job; cancelling a finished job changes nothing.
  bool cancel(const std::string& id);

  std::map<std::string, uint64_t> countsByState();
  struct Durations {
    std::vector<double> bounds;    // histogram bucket upper bounds, seconds
    std::vector<uint64_t> counts;  // cumulative, one per bound, then +Inf
    double sum = 0;
    uint64_t count = 0;
  };
  Durations durations();

 private:
  struct Live {
    pid_t pid = 0;
    bool cancelRequested = false;
    std::string stage;
    std::optional<double> percent, eta;
  };
  void work();
  // Queues again, each second, the jobs waiting for disk once the root has
  // room for them (waitingForDisk_).
  void watchDisk();
  // The root's file system, for this user: free bytes, and free inodes (a
  // disk out of inodes refuses every new file with ENOSPC, its bytes free).
  struct FreeSpace {  // no member initializers: a default argument below is {}
    uint64_t bytes;
    uint64_t inodes;
  };
  std::optional<FreeSpace> freeSpace();
  std::optional<uint64_t> freeBytes();
  void run(const std::string& id);
  void runLoaded(const std::string& id, const JobStatus& job);  // run's body
  void exec(const std::string& id, const JobStatus& job, std::string& error, int& exitCode,
            bool& shortOfDisk, bool& cancelled);
  // WaitingForDisk also joins waitingForDisk_ with freeAtFailure, under the
  // lock of its record.
  void setState(const std::string& id, JobState state, const std::string& error,
                FreeSpace freeAtFailure = {});
  // The end of a job: its work directory and upload removed, its state and
  // error (as a client may see it) recorded.
  void finish(const std::string& id, const BuildRequest& request, JobState state,
              const std::string& error);
  // setState, again each second while the database cannot be written (a
  // full disk): a job's end is recorded before its files go, and a failed
  // write killed the server. False when the runner stops first (the job
  // stays "running" and runs again at the next start).
  bool record(const std::string& id, JobState state, const std::string& error,
              FreeSpace freeAtFailure = {});
  // A build that failed for lack of disk: recorded WaitingForDisk with its
  // error, its work directory and upload kept, for watchDisk to queue again.
  void waitForDisk(const std::string& id, const BuildRequest& request, const std::string& error);
  void removeWork(const std::string& id);          // ROOT/.work/ID, if there is one
  void removeUpload(const BuildRequest& request);  // its folder (or file), if it is an upload
  std::optional<JobStatus> loadLocked(const std::string& id);

  RunnerConfig config_;
  int rootLock_ = -1;  // ROOT/.svodag-serve/lock, flock'ed for the runner's life
  std::mutex mutex_;   // the database, the queue and `live_`
  std::condition_variable wake_;
  std::condition_variable stopped_;  // record()'s wait between tries ends with the runner
  struct Database;                   // the open SQLite database (jobs.cpp)
  std::unique_ptr<Database> db_;
  std::vector<std::string> queue_;  // job ids, oldest first
  // Jobs waiting for disk, oldest first, with the free space when their build
  // failed: one is queued again once the free bytes have grown by the reserve
  // (at least kResumeGrowth) past that, or, when it failed with fewer than
  // kResumeInodes free inodes, those by kResumeInodes (a disk out of inodes
  // gets them back with no bytes: it waited for ever), so a disk still short
  // restarts no build.
  struct WaitingForDisk {
    std::string id;
    FreeSpace freeAtFailure{};
  };
  std::vector<WaitingForDisk> waitingForDisk_;
  static constexpr uint64_t kResumeGrowth = uint64_t{1} << 20;
  static constexpr uint64_t kResumeInodes = 64;
  std::thread diskWatcher_;
  std::map<std::string, Live> live_;
  std::vector<std::thread> workers_;
  bool stopping_ = false;
  Durations durations_;
};

}  // namespace svodag::service
