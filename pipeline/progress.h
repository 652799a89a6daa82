#pragma once
// Progress of a long build, reported on stderr while it runs. The stages bump
// shared counters from any thread (one relaxed atomic add, so the hot loops
// pay nothing measurable); a reporter thread turns them into a line once per
// interval, human-readable or one JSON object per line for tools to follow.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <mutex>
#include <string>
#include <thread>

namespace svodag {

enum class ProgressFormat { Human, Json, None };

// "human" | "json" | "none"; anything else is a usage error.
ProgressFormat parseProgressFormat(const std::string& name);

// Resident memory of this process now and its peak, in bytes, from
// /proc/self/status (VmRSS, VmHWM); 0 where that cannot be read.
struct MemoryUse {
  uint64_t resident = 0;
  uint64_t peak = 0;
};
MemoryUse currentMemoryUse();

class Progress {
 public:
  // Human and Json start the reporter thread at once; None prints nothing
  // and starts no thread, so every call below is then almost free.
  explicit Progress(ProgressFormat format, std::FILE* out = stderr,
                    std::chrono::milliseconds interval = std::chrono::seconds(1));
  ~Progress();  // stops the thread; a stage still running gets no end line
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  // Starts a stage and prints its first line. `total` is the work in `unit`s
  // (triangles, tiles, levels); 0 means unknown: no percent and no ETA.
  // A stage still running is ended first. The counters restart at 0, so
  // no thread may still be advancing the previous stage.
  void beginStage(const std::string& name, uint64_t total, const std::string& unit);

  void advance(uint64_t amount = 1) { done_.fetch_add(amount, std::memory_order_relaxed); }
  void addTriangles(uint64_t n) { triangles_.fetch_add(n, std::memory_order_relaxed); }
  void addVoxels(uint64_t n) { voxels_.fetch_add(n, std::memory_order_relaxed); }

  // Prints the stage's last line: the done count as counted, elapsed time,
  // throughput over the whole stage. Does nothing outside a stage.
  void endStage();
  // The last line, after ending a running stage: {"event":"done", ...} with
  // the fields of `summaryJsonObject` (a JSON object, "" for none) merged in,
  // or a one-line summary for humans. A malformed summary is a bug: Internal.
  void finish(const std::string& summaryJsonObject);

  ProgressFormat format() const { return format_; }

 private:
  enum class Event { Begin, Tick, End };
  void report();
  void printLocked(Event event);  // caller holds lock_
  void endStageLocked();

  const ProgressFormat format_;
  std::FILE* const out_;
  const std::chrono::milliseconds interval_;
  const std::chrono::steady_clock::time_point created_ = std::chrono::steady_clock::now();

  std::atomic<uint64_t> done_{0};
  std::atomic<uint64_t> triangles_{0};
  std::atomic<uint64_t> voxels_{0};

  // Everything below is guarded by lock_, which also keeps lines whole.
  std::mutex lock_;
  std::condition_variable wake_;
  bool stopping_ = false;
  bool inStage_ = false;
  uint64_t stageSerial_ = 0;  // bumped by begin and end, so the reporter restarts its wait
  std::string stage_;
  std::string unit_;
  uint64_t total_ = 0;
  std::chrono::steady_clock::time_point stageStart_;

  std::thread reporter_;  // last: it starts once the rest is initialised
};

}  // namespace svodag
