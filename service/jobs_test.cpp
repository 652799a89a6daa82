// jobs.h first: it must compile without SQLite's header (jobs.cpp's alone).
#include "service/jobs.h"
#if defined(SQLITE_VERSION_NUMBER)
#error "service/jobs.h exposes <sqlite3.h>"
#endif

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <thread>
#include <utility>
#include <vector>

#include "core/error.h"
#include "tests/support/scratch_dir.h"

namespace svodag::service {
namespace {

namespace fs = std::filesystem;

// A stand-in for `svodag build INPUT -o OUTPUT ... --work DIR ...` that does
// what the file MODE in the test's folder says when it starts:
//   ok    writes OUTPUT and exits 0;
//   fail  says why on stderr (naming INPUT) and exits 3;
//   hold  reports a stage, marks the folder `held` and stops itself, until
//         the runner's SIGTERM and SIGCONT end it;
//   nospace  makes its work directory and fails as a full disk does (exit 5);
//   ioerror  fails with exit 5 for another reason than the disk's room,
//            its message holding a full disk's words (a file's name).
constexpr const char* kFakeSvodag = R"SH(#!/bin/sh
dir=$(dirname "$0")
input=$2 output=$4 work=${12}
case "$(cat "$dir/mode")" in
  ok) printf 'x' > "$output"; exit 0 ;;
  fail) echo "svodag: error: $input: not a mesh" >&2; exit 3 ;;
  nospace) mkdir -p "$work/tiles"; : > "$work/tiles/0000000000000001.svdag"
        echo "svodag: error: $work/tiles/0000000000000002.svdag: write failed at byte 0: No space left on device (the disk is full)" >&2
        echo "svodag: failure-kind: disk-full" >&2; exit 5 ;;
  ioerror) mkdir -p "$work"; echo "svodag: error: $input.No space left on device: cannot open: Permission denied" >&2; exit 5 ;;
  hold) echo '{"event":"progress","stage":"voxelize","percent":50,"eta_s":7}' >&2
        : > "$dir/held"; kill -STOP $$; exit 0 ;;
esac
exit 9
)SH";

class JobsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    fs::create_directories(dir + "/root");
    std::ofstream(dir + "/svodag") << kFakeSvodag;
    fs::permissions(dir + "/svodag", fs::perms::owner_all);
    std::ofstream(dir + "/mesh.ply") << "ply";
    setMode("ok");
  }

  void setMode(const std::string& mode) { std::ofstream(dir + "/mode") << mode; }

  RunnerConfig config(int maxQueued = 8) {
    RunnerConfig c;
    c.root = dir + "/root";
    c.svodagBinary = dir + "/svodag";
    c.maxQueued = maxQueued;
    return c;
  }

  BuildRequest request() {
    BuildRequest r;
    r.inputPath = dir + "/mesh.ply";
    r.inputName = "scans/mesh.ply";
    r.depth = 9;
    r.mode = "thin";
    r.fill = "solid";
    return r;
  }

  // Waits for `done` (a state the runner reaches by itself); the limit only
  // bounds a failing test.
  static bool eventually(const std::function<bool()>& done) {
    const auto limit = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (!done()) {
      if (std::chrono::steady_clock::now() > limit) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return true;
  }

  testing::ScratchDir scratch{"svodag-jobs"};
  std::string dir = scratch.path().string();

  static bool reaches(JobRunner& jobs, const std::string& id, JobState state) {
    return eventually([&] { return jobs.status(id)->state == state; });
  }
};

TEST_F(JobsTest, ASubmittedJobWaitsWithItsRequest) {
  JobRunner jobs(config());
  const auto id = jobs.submit(request());
  ASSERT_TRUE(id);
  EXPECT_EQ(id->size(), 16u);
  const auto job = jobs.status(*id);
  ASSERT_TRUE(job);
  EXPECT_EQ(job->state, JobState::Queued);
  EXPECT_EQ(job->request.inputPath, dir + "/mesh.ply");
  EXPECT_EQ(job->request.inputName, "scans/mesh.ply");
  EXPECT_EQ(job->request.depth, 9);
  EXPECT_EQ(job->request.mode, "thin");
  EXPECT_EQ(job->request.fill, "solid");
  EXPECT_GT(job->created, 0);
  EXPECT_EQ(job->started, 0);
  EXPECT_EQ(jobs.queued(), 1u);
  EXPECT_EQ(jobs.countsByState()["queued"], 1u);
  EXPECT_EQ(jobs.countsByState()["done"], 0u);
  EXPECT_FALSE(jobs.status("0000000000000000"));
}

TEST_F(JobsTest, TheQueueIsBounded) {
  JobRunner jobs(config(2));
  EXPECT_TRUE(jobs.submit(request()));
  EXPECT_TRUE(jobs.submit(request()));
  EXPECT_FALSE(jobs.submit(request()));
  EXPECT_EQ(jobs.queued(), 2u);
}

TEST_F(JobsTest, AQueuedJobCancelsAtOnceAndItsUploadGoes) {
  JobRunner jobs(config());
  BuildRequest upload = request();
  upload.inputPath = dir + "/root/.uploads/upload-1.ply";
  upload.uploaded = true;
  std::ofstream(upload.inputPath) << "ply";
  const auto id = jobs.submit(upload);
  ASSERT_TRUE(id);
  EXPECT_TRUE(jobs.cancel(*id));
  EXPECT_EQ(jobs.status(*id)->state, JobState::Cancelled);
  EXPECT_GT(jobs.status(*id)->finished, 0);
  EXPECT_EQ(jobs.queued(), 0u);
  EXPECT_FALSE(fs::exists(upload.inputPath));
  EXPECT_TRUE(jobs.cancel(*id));  // an ended job: nothing changes
  EXPECT_EQ(jobs.status(*id)->state, JobState::Cancelled);
  EXPECT_FALSE(jobs.cancel("0000000000000000"));
}

TEST_F(JobsTest, ABuildThatSucceedsIsDoneAndLeavesNoWork) {
  JobRunner jobs(config());
  jobs.start();
  const auto id = jobs.submit(request());
  ASSERT_TRUE(id);
  ASSERT_TRUE(reaches(jobs, *id, JobState::Done));
  EXPECT_TRUE(fs::exists(dir + "/root/" + *id + ".svdag"));
  EXPECT_FALSE(fs::exists(dir + "/root/.work/" + *id));
  EXPECT_TRUE(fs::exists(dir + "/mesh.ply"));  // not an upload: not ours to delete
  const auto job = jobs.status(*id);
  EXPECT_GT(job->started, 0);
  EXPECT_GE(job->finished, job->started);
  EXPECT_EQ(job->error, "");
  // Counted just after the state is recorded.
  ASSERT_TRUE(eventually([&] { return jobs.durations().count == 1; }));
  EXPECT_EQ(jobs.durations().counts.back(), 1u);
  EXPECT_EQ(jobs.countsByState()["done"], 1u);
}

TEST_F(JobsTest, AFailedBuildKeepsItsMessageInTheClientsWords) {
  setMode("fail");
  JobRunner jobs(config());
  jobs.start();
  const auto id = jobs.submit(request());
  ASSERT_TRUE(id);
  ASSERT_TRUE(reaches(jobs, *id, JobState::Failed));
  // The input as the client named it, never the server's path.
  EXPECT_EQ(jobs.status(*id)->error, "error: scans/mesh.ply: not a mesh");
  EXPECT_FALSE(fs::exists(dir + "/root/" + *id + ".svdag"));
  EXPECT_EQ(jobs.durations().count, 0u);
}

TEST_F(JobsTest, ARunningBuildReportsItsStageAndCancels) {
  setMode("hold");
  JobRunner jobs(config());
  jobs.start();
  const auto id = jobs.submit(request());
  ASSERT_TRUE(id);
  ASSERT_TRUE(
      eventually([&] { return fs::exists(dir + "/held") && !jobs.status(*id)->stage.empty(); }));
  const auto running = jobs.status(*id);
  EXPECT_EQ(running->state, JobState::Running);
  EXPECT_EQ(running->stage, "voxelize");
  EXPECT_EQ(running->percent, 50);
  EXPECT_EQ(running->etaSeconds, 7);
  EXPECT_TRUE(jobs.cancel(*id));
  ASSERT_TRUE(reaches(jobs, *id, JobState::Cancelled));
  EXPECT_FALSE(fs::exists(dir + "/root/.work/" + *id));
  EXPECT_EQ(jobs.status(*id)->stage, "");  // only a running job has one
}

TEST_F(JobsTest, AJobLeftRunningResumesFirstUnderTheNextRunner) {
  setMode("hold");
  std::string first, second;
  {
    JobRunner jobs(config());
    jobs.start();
    first = *jobs.submit(request());
    ASSERT_TRUE(eventually([&] { return fs::exists(dir + "/held"); }));
    second = *jobs.submit(request());  // waits: one build at a time
    jobs.stop();                       // kills the build; the job stays running
    EXPECT_EQ(jobs.status(first)->state, JobState::Running);
  }
  setMode("ok");
  JobRunner jobs(config());
  EXPECT_EQ(jobs.status(first)->state, JobState::Queued);
  EXPECT_EQ(jobs.queued(), 2u);
  jobs.start();
  ASSERT_TRUE(reaches(jobs, second, JobState::Done));
  EXPECT_EQ(jobs.status(first)->state, JobState::Done);
  EXPECT_LE(jobs.status(first)->finished,
            jobs.status(second)->started);  // the resumed one went first
}

TEST_F(JobsTest, OneRunnerPerRoot) {
  JobRunner jobs(config());
  try {
    JobRunner other(config());
    FAIL() << "a second runner took the root";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Usage);
    EXPECT_NE(
        std::string(e.what()).find("another svodag-serve (pid " + std::to_string(::getpid()) + ")"),
        std::string::npos)
        << e.what();
  }
}

TEST_F(JobsTest, AStartingRunnerRemovesWhatNoWaitingJobOwns) {
  std::string waiting;
  BuildRequest upload = request();
  {
    JobRunner jobs(config());
    upload.inputPath = fs::absolute(dir + "/root/.uploads/upload-kept.ply").string();
    upload.uploaded = true;
    std::ofstream(upload.inputPath) << "ply";
    waiting = *jobs.submit(upload);
  }
  std::ofstream(dir + "/root/.uploads/upload-stray") << "cut short";
  fs::create_directories(dir + "/root/.work/" + waiting);
  fs::create_directories(dir + "/root/.work/0123456789abcdef");
  JobRunner jobs(config());
  EXPECT_TRUE(fs::exists(upload.inputPath));
  EXPECT_FALSE(fs::exists(dir + "/root/.uploads/upload-stray"));
  EXPECT_TRUE(fs::exists(dir + "/root/.work/" + waiting));
  EXPECT_FALSE(fs::exists(dir + "/root/.work/0123456789abcdef"));
}

// An upload is its folder (the mesh and an archive's other members): kept
// whole while its job waits, removed whole when it ends, and a folder no
// job owns goes at the start.
TEST_F(JobsTest, AnUploadFolderIsKeptWhileItsJobWaitsAndGoesWhole) {
  const std::string folder = fs::absolute(dir + "/root/.uploads/upload-a.d").string();
  BuildRequest upload = request();
  upload.uploaded = true;
  upload.uploadFolder = upload.sideFilesUnder = folder;
  upload.inputPath = folder + "/sub/m.obj";
  std::string waiting;
  {
    JobRunner jobs(config());
    fs::create_directories(folder + "/sub");
    std::ofstream(upload.inputPath) << "v 0 0 0\n";
    std::ofstream(folder + "/sub/m.mtl") << "newmtl m\n";
    waiting = *jobs.submit(upload);
  }
  fs::create_directories(dir + "/root/.uploads/upload-stray.d/deep");
  std::ofstream(dir + "/root/.uploads/upload-stray.d/deep/x.obj") << "cut short";
  JobRunner jobs(config());
  EXPECT_TRUE(fs::exists(folder + "/sub/m.mtl"));
  EXPECT_FALSE(fs::exists(dir + "/root/.uploads/upload-stray.d"));
  const auto status = jobs.status(waiting);
  ASSERT_TRUE(status);
  EXPECT_EQ(status->request.uploadFolder, folder);
  EXPECT_EQ(status->request.sideFilesUnder, folder);
  EXPECT_TRUE(jobs.cancel(waiting));
  EXPECT_FALSE(fs::exists(folder));
}

// A build that fails for lack of disk keeps its work directory and upload
// and waits for disk, across a restart of the runner, until cancelled; one
// that fails with the same exit status for another reason fails as before.
TEST_F(JobsTest, ABuildShortOfDiskWaitsForItWithItsWorkKept) {
  RunnerConfig c = config();
  c.diskReserveBytes = uint64_t{1} << 60;  // no disk grows by that: the job stays waiting
  const std::string folder = fs::absolute(dir + "/root/.uploads/upload-w.d").string();
  BuildRequest upload = request();
  upload.uploaded = true;
  upload.uploadFolder = upload.sideFilesUnder = folder;
  upload.inputPath = folder + "/upload.ply";
  std::string id;
  setMode("nospace");
  {
    JobRunner jobs(c);
    fs::create_directories(folder);
    std::ofstream(upload.inputPath) << "ply";
    jobs.start();
    id = *jobs.submit(upload);
    ASSERT_TRUE(reaches(jobs, id, JobState::WaitingForDisk));
    const std::string error = jobs.status(id)->error;
    EXPECT_EQ(error.rfind("error: .work/" + id + "/tiles/0000000000000002.svdag: write failed", 0),
              0u)
        << error;
    EXPECT_NE(error.find("the job waits for disk"), std::string::npos) << error;
    EXPECT_EQ(jobs.status(id)->finished, 0);
    EXPECT_EQ(jobs.queued(), 1u);  // it holds its place: its upload is on the disk
    EXPECT_EQ(jobs.countsByState()["waiting_for_disk"], 1u);
  }
  JobRunner jobs(c);  // a server started again
  EXPECT_EQ(jobs.status(id)->state, JobState::WaitingForDisk);
  EXPECT_TRUE(fs::exists(dir + "/root/.work/" + id + "/tiles/0000000000000001.svdag"));
  EXPECT_TRUE(fs::exists(upload.inputPath));
  EXPECT_TRUE(jobs.cancel(id));
  EXPECT_EQ(jobs.status(id)->state, JobState::Cancelled);
  EXPECT_FALSE(fs::exists(dir + "/root/.work/" + id));
  EXPECT_FALSE(fs::exists(folder));
  EXPECT_EQ(jobs.queued(), 0u);

  setMode("ioerror");
  jobs.start();
  const std::string other = *jobs.submit(request());
  ASSERT_TRUE(reaches(jobs, other, JobState::Failed));
  EXPECT_TRUE(eventually([&] { return !fs::exists(dir + "/root/.work/" + other); }));
}

// The real svodag meeting a full disk where it clears its work directory or
// reads its manifest (a crash point in mode enospc, core/crash_point.h):
// the errno reaches its failure-kind line, and the job waits for disk.
TEST_F(JobsTest, ARealBuildThatMeetsAFullDiskInItsWorkDirectoryWaitsForDisk) {
  std::ofstream(dir + "/mesh.obj") << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
  const std::vector<std::pair<std::string, std::string>> places = {
      {"workdir-remove", "/bins: cannot remove: No space left on device"},
      {"resume-read", "/manifest.json: cannot read: No space left on device"}};
  for (const auto& [point, message] : places) {
    RunnerConfig c = config();
    c.diskReserveBytes = uint64_t{1} << 60;  // no disk grows by that: the job stays waiting
    c.svodagBinary = dir + "/svodag-" + point;
    std::ofstream(c.svodagBinary) << "#!/bin/sh\nSVODAG_CRASH_AT=" << point << ":1:enospc exec '"
                                  << SVODAG_CLI << "' \"$@\"\n";
    fs::permissions(c.svodagBinary, fs::perms::owner_all);
    JobRunner jobs(c);
    jobs.start();
    BuildRequest r = request();
    r.inputPath = dir + "/mesh.obj";
    r.inputName = "mesh.obj";
    r.depth = 5;
    const std::string id = *jobs.submit(r);
    ASSERT_TRUE(reaches(jobs, id, JobState::WaitingForDisk))
        << point << ": " << jobs.status(id)->error;
    const std::string error = jobs.status(id)->error;
    EXPECT_NE(error.find(".work/" + id + message), std::string::npos) << error;
    EXPECT_TRUE(jobs.cancel(id));
  }
}

TEST(JobStates, ShortOfDiskIsTheBuildsExitStatusAndItsFailureKindLine) {
  EXPECT_TRUE(failedForLackOfDisk(5, "svodag: failure-kind: disk-full"));
  // The words of a full disk in the message (a file's name, a strerror) are not its sign.
  EXPECT_FALSE(failedForLackOfDisk(
      5, "svodag: error: x.bin: write failed at byte 4: No space left on device"));
  EXPECT_FALSE(failedForLackOfDisk(5, "svodag: error: x.bin: flush failed: Disk quota exceeded"));
  EXPECT_FALSE(failedForLackOfDisk(
      5, "svodag: error: 4096 bytes left on the file system of .work/1, the build needs 9 more"));
  EXPECT_FALSE(failedForLackOfDisk(5, "svodag: failure-kind: disk-full (the disk is full)"));
  EXPECT_FALSE(failedForLackOfDisk(5, "svodag: error: x svodag: failure-kind: disk-full"));
  EXPECT_FALSE(failedForLackOfDisk(7, "svodag: failure-kind: disk-full"));  // another kind
}

TEST(JobStates, Names) {
  EXPECT_EQ(jobStateName(JobState::Queued), "queued");
  EXPECT_EQ(jobStateName(JobState::Running), "running");
  EXPECT_EQ(jobStateName(JobState::Done), "done");
  EXPECT_EQ(jobStateName(JobState::Failed), "failed");
  EXPECT_EQ(jobStateName(JobState::Cancelled), "cancelled");
  EXPECT_EQ(jobStateName(JobState::WaitingForDisk), "waiting_for_disk");
}

}  // namespace
}  // namespace svodag::service
