#include "pipeline/build_checks.h"

#include <sys/resource.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>

#include "core/error.h"
#include "core/morton.h"
#include "formats/file_io.h"
#include "pipeline/build.h"
#include "pipeline/workdir.h"

namespace svodag {

namespace {

// The bytes this user may still write on dir's file system.
// SVODAG_TEST_FREE_BYTES stands in for it, for tests only (tests/limits_test.sh:
// a full disk without a mount).
std::optional<uint64_t> freeBytes(const std::string& dir) {
  if (const char* fake = std::getenv("SVODAG_TEST_FREE_BYTES"))
    return std::strtoull(fake, nullptr, 10);
  struct statvfs fs {};
  if (::statvfs(dir.c_str(), &fs) != 0)
    return std::nullopt;  // cannot tell: the writes will report it
  return uint64_t(fs.f_bavail) * fs.f_frsize;
}

}  // namespace

// Refuses a write that would fill the disk, before it starts.
void checkFreeSpace(const std::string& dir, uint64_t needed, const std::string& stage) {
  const std::optional<uint64_t> free = freeBytes(dir);
  if (free && *free < needed)
    throw Error(ErrorKind::Io,
                std::to_string(*free) + " bytes left on the file system of " + dir +
                    ", the build needs about " + std::to_string(needed) + " more for " + stage +
                    " (nothing finished was lost; free some space and run the same command again)",
                ENOSPC);  // the write it prevents would have failed so
}

// --max-disk: refuses a stage that would take the work directory, which
// holds `used` bytes, past the limit; `where` is "at tile T", "before ...".
void checkDiskLimit(uint64_t maxDisk, uint64_t used, uint64_t needed, const std::string& stage) {
  if (maxDisk > 0 && used + needed > maxDisk)
    throw Error(
        ErrorKind::Limit,
        "the build exceeded its limit of " + std::to_string(maxDisk) +
            " bytes in its work directory " + stage + " (it holds " + std::to_string(used) +
            " bytes" + (needed > 0 ? " and needs about " + std::to_string(needed) + " more" : "") +
            "; its finished work is kept: run it again with a larger --max-disk to continue)");
}

uint64_t filesBytes(const std::vector<std::string>& paths) {
  uint64_t total = 0;
  for (const auto& p : paths) {
    std::error_code error;
    const uint64_t bytes = std::filesystem::file_size(p, error);
    if (!error) total += bytes;  // a missing file holds nothing (file_size gives -1)
  }
  return total;
}

// The files a build holds open at once, whatever the number of tiles: the
// work directory's lock, the journal, the bins, an input's vertex file, the
// output or a merged level, two scratch files, and one tile per thread; the
// standard streams and a margin for the libraries; and every input, each
// held open for the whole build. A soft limit below that is raised up to
// the hard one.
void checkOpenFileLimit(int threads, size_t inputs) {
  struct rlimit limit {};
  if (::getrlimit(RLIMIT_NOFILE, &limit) != 0 || limit.rlim_cur == RLIM_INFINITY) return;
  const uint64_t needed = 3 + 8 + uint64_t(threads) + 8 + inputs;
  if (limit.rlim_cur < needed && (limit.rlim_max == RLIM_INFINITY || limit.rlim_max >= needed)) {
    struct rlimit raised = limit;
    raised.rlim_cur = needed;
    if (::setrlimit(RLIMIT_NOFILE, &raised) == 0) return;
  }
  if (limit.rlim_cur < needed)
    throw Error(
        ErrorKind::Usage,
        "the build needs up to " + std::to_string(needed) + " open files on " +
            std::to_string(threads) + " threads" +
            (inputs > 1 ? " with " + std::to_string(inputs) + " inputs (each held open)" : "") +
            ", and ulimit -n is " + std::to_string(limit.rlim_cur) +
            ": raise it or give fewer --threads" + (inputs > 1 ? " or inputs" : ""));
}

// An input saved over during the build (in place, or by a rename as
// editors and exporters do) would give an output of neither file: refused
// before anything is written; the work directory stays for the rerun.
void checkUnchanged(const std::vector<InputFile>& inputs, const WorkDir& work) {
  for (const InputFile& input : inputs)
    if (const std::string change = input.changeSinceOpened(); !change.empty())
      throw Error(ErrorKind::Input, input.path() + ": changed during the build (" + change +
                                        "); nothing was written, " + work.root() +
                                        " is kept (give --force to build the file as it is now)");
}

// A folder the output cannot be written in is found before the work, not
// by the write at its end. A folder that does not exist yet is made with
// the default work directory, as before.
void checkOutputFolderWritable(const std::string& output) {
  const std::string folder = std::filesystem::path(output).parent_path().string();
  if (::access(folder.empty() ? "." : folder.c_str(), W_OK | X_OK) != 0 && errno != ENOENT)
    throwIoError(folder.empty() ? "." : folder, "cannot write " + output + " in it", errno);
}

// What is wrong with tiles of depth `tileDepth` in a grid of `depth`; ""
// when nothing is. A build checks --tile-depth, a shard or merge the plan's.
std::string tileDepthProblem(int tileDepth, int depth) {
  if (tileDepth < kMinDepth || tileDepth > depth)
    return "must lie in [" + std::to_string(kMinDepth) + ", " + std::to_string(depth) +
           "] (the grid's depth)";
  if (depth - tileDepth > 7) return "too many tiles; give at least " + std::to_string(depth - 7);
  return "";
}

// --depth or --voxel-size, and a voxel size that is a size: NaN, negative or
// infinite is named as given, not passed on as "no voxel size".
void checkGridChoice(const BuildOptions& options) {
  if (options.voxelSize != 0.0 && !(options.voxelSize > 0 && std::isfinite(options.voxelSize))) {
    char text[32];
    std::snprintf(text, sizeof text, "%g", options.voxelSize);
    throw Error(ErrorKind::Usage,
                std::string("--voxel-size ") + text + ": must be a positive finite number");
  }
  if ((options.depth == 0) == (options.voxelSize == 0.0))
    throw Error(ErrorKind::Usage, "build: give exactly one of --depth and --voxel-size");
}

}  // namespace svodag
