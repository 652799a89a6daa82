#include "pipeline/progress.h"

#include <cinttypes>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>

#include "core/error.h"

namespace svodag {

namespace {

// Ordered, so that "event" and "stage" lead each line for a human skimming it.
using Json = nlohmann::ordered_json;

double seconds(std::chrono::steady_clock::duration d) { return std::chrono::duration<double>(d).count(); }

// Divides by the integer count of steps, so 65.1 prints as 65.1, not 65.10000000000001.
double roundTo(double value, double stepsPerUnit) { return std::round(value * stepsPerUnit) / stepsPerUnit; }

uint64_t perSecond(double rate) { return static_cast<uint64_t>(std::llround(rate)); }

std::string formatted(const char* pattern, auto... args) {
  char buffer[128];
  std::snprintf(buffer, sizeof buffer, pattern, args...);
  return buffer;
}

// Three significant digits with an SI prefix: "1.20 Mtri/s", "850 ktri/s".
std::string humanRate(double perSecond, const char* unit) {
  const char* prefix = "";
  if (perSecond >= 1e9) {
    perSecond /= 1e9, prefix = "G";
  } else if (perSecond >= 1e6) {
    perSecond /= 1e6, prefix = "M";
  } else if (perSecond >= 1e3) {
    perSecond /= 1e3, prefix = "k";
  }
  const char* pattern = perSecond < 10 ? "%.2f %s%s/s" : perSecond < 100 ? "%.1f %s%s/s" : "%.0f %s%s/s";
  return formatted(pattern, perSecond, prefix, unit);
}

std::string humanBytes(uint64_t bytes) {
  if (bytes >= 10'000'000'000ull) return formatted("%.1f GB", bytes / 1e9);
  return formatted("%.0f MB", bytes / 1e6);
}

// Seconds while they are short, then minutes and hours, which read faster.
std::string humanSeconds(double s) {
  if (s < 60) return formatted("%.1fs", s);
  const auto whole = static_cast<uint64_t>(s);
  if (whole < 3600) return formatted("%" PRIu64 "m%02" PRIu64 "s", whole / 60, whole % 60);
  return formatted("%" PRIu64 "h%02" PRIu64 "m%02" PRIu64 "s", whole / 3600, whole / 60 % 60, whole % 60);
}

std::string humanMemory(const MemoryUse& memory) {
  if (memory.resident == 0) return "";
  return "  RSS " + humanBytes(memory.resident) + " (peak " + humanBytes(memory.peak) + ")";
}

// A stage name or summary string that is not UTF-8 must not throw, least of
// all on the reporter thread: such bytes print as U+FFFD.
std::string dumpLine(const Json& line) { return line.dump(-1, ' ', false, Json::error_handler_t::replace) + "\n"; }

}  // namespace

ProgressFormat parseProgressFormat(const std::string& name) {
  if (name == "human") return ProgressFormat::Human;
  if (name == "json") return ProgressFormat::Json;
  if (name == "none") return ProgressFormat::None;
  throw Error(ErrorKind::Usage, "--progress: expected human, json or none, not '" + name + "'");
}

MemoryUse currentMemoryUse() {
  MemoryUse use;
  std::FILE* status = std::fopen("/proc/self/status", "r");
  if (!status) return use;
  char line[256];
  while (std::fgets(line, sizeof line, status)) {
    unsigned long long kib = 0;
    if (std::sscanf(line, "VmRSS: %llu kB", &kib) == 1) use.resident = kib * 1024;
    if (std::sscanf(line, "VmHWM: %llu kB", &kib) == 1) use.peak = kib * 1024;
  }
  std::fclose(status);
  // Both are sampled by the kernel at slightly different moments.
  if (use.peak < use.resident) use.peak = use.resident;
  return use;
}

Progress::Progress(ProgressFormat format, std::FILE* out, std::chrono::milliseconds interval)
    : format_(format), out_(out), interval_(interval) {
  if (format_ != ProgressFormat::None) reporter_ = std::thread(&Progress::report, this);
}

Progress::~Progress() {
  {
    std::lock_guard guard(lock_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (reporter_.joinable()) reporter_.join();
}

void Progress::beginStage(const std::string& name, uint64_t total, const std::string& unit) {
  if (format_ == ProgressFormat::None) return;
  {
    std::lock_guard guard(lock_);
    if (inStage_) endStageLocked();
    stage_ = name;
    unit_ = unit;
    total_ = total;
    done_.store(0, std::memory_order_relaxed);
    triangles_.store(0, std::memory_order_relaxed);
    voxels_.store(0, std::memory_order_relaxed);
    stageStart_ = std::chrono::steady_clock::now();
    inStage_ = true;
    ++stageSerial_;
    printLocked(Event::Begin);
  }
  wake_.notify_all();
}

void Progress::endStage() {
  if (format_ == ProgressFormat::None) return;
  {
    std::lock_guard guard(lock_);
    if (!inStage_) return;
    endStageLocked();
  }
  wake_.notify_all();
}

void Progress::endStageLocked() {
  printLocked(Event::End);
  inStage_ = false;
  ++stageSerial_;
}

void Progress::finish(const std::string& summaryJsonObject) {
  if (format_ == ProgressFormat::None) return;
  Json summary = Json::object();
  if (!summaryJsonObject.empty()) {
    try {
      summary = Json::parse(summaryJsonObject);
    } catch (const Json::exception& e) {
      throw Error(ErrorKind::Internal, std::string("progress summary is not JSON: ") + e.what());
    }
    if (!summary.is_object()) throw Error(ErrorKind::Internal, "progress summary is not a JSON object");
  }
  {
    std::lock_guard guard(lock_);
    if (inStage_) endStageLocked();
    const double elapsed = seconds(std::chrono::steady_clock::now() - created_);
    const MemoryUse memory = currentMemoryUse();
    std::string line;
    if (format_ == ProgressFormat::Json) {
      Json done = {{"event", "done"}};
      for (const auto& [key, value] : summary.items())
        if (key != "event") done[key] = value;
      if (!done.contains("elapsed_s")) done["elapsed_s"] = roundTo(elapsed, 1000);
      if (!done.contains("peak_rss_bytes")) done["peak_rss_bytes"] = memory.peak;
      line = dumpLine(done);
    } else {
      line = "[done] in " + humanSeconds(elapsed);
      if (memory.peak) line += "  peak RSS " + humanBytes(memory.peak);
      for (const auto& [key, value] : summary.items()) {
        line += "  " + key + " ";
        line += value.is_string() ? value.get<std::string>()
                                  : value.dump(-1, ' ', false, Json::error_handler_t::replace);
      }
      line += "\n";
    }
    std::fputs(line.c_str(), out_);
    std::fflush(out_);
  }
  wake_.notify_all();
}

void Progress::report() {
  std::unique_lock lock(lock_);
  while (!stopping_) {
    if (!inStage_) {
      wake_.wait(lock, [&] { return stopping_ || inStage_; });
      continue;
    }
    // Any begin or end restarts the wait, so a stage's first tick comes a
    // full interval after its begin line rather than on the old schedule.
    const uint64_t serial = stageSerial_;
    if (wake_.wait_for(lock, interval_, [&] { return stopping_ || stageSerial_ != serial; })) continue;
    printLocked(Event::Tick);
  }
}

void Progress::printLocked(Event event) {
  // Reporting must never be what fails a build: drop the line instead.
  try {
    const double elapsed = seconds(std::chrono::steady_clock::now() - stageStart_);
    const uint64_t done = done_.load(std::memory_order_relaxed);
    const uint64_t triangles = triangles_.load(std::memory_order_relaxed);
    const uint64_t voxels = voxels_.load(std::memory_order_relaxed);
    const MemoryUse memory = currentMemoryUse();
    const bool knowPercent = total_ > 0;
    const double percent = knowPercent ? 100.0 * static_cast<double>(done) / static_cast<double>(total_) : 0.0;
    // ETA from the stage's own rate so far; unknown until something is done.
    const bool knowEta = event == Event::Tick && knowPercent && done > 0;
    const double eta = knowEta && done < total_ ? elapsed * static_cast<double>(total_ - done) / static_cast<double>(done) : 0.0;
    const double triangleRate = elapsed > 0 ? triangles / elapsed : 0.0;
    const double voxelRate = elapsed > 0 ? voxels / elapsed : 0.0;

    std::string line;
    if (format_ == ProgressFormat::Json) {
      const char* name = event == Event::Begin ? "stage_begin" : event == Event::End ? "stage_end" : "progress";
      Json j = {{"event", name}, {"stage", stage_}, {"done", done}, {"total", total_}, {"unit", unit_}};
      j["percent"] = knowPercent ? Json(roundTo(percent, 10)) : Json(nullptr);
      j["elapsed_s"] = roundTo(elapsed, 1000);
      if (event == Event::Tick) j["eta_s"] = knowEta ? Json(roundTo(eta, 10)) : Json(nullptr);
      j["triangles_per_s"] = perSecond(triangleRate);
      j["voxels_per_s"] = perSecond(voxelRate);
      j["rss_bytes"] = memory.resident;
      j["peak_rss_bytes"] = memory.peak;
      line = dumpLine(j);
    } else if (event == Event::Begin) {
      line = "[" + stage_ + "] start";
      if (knowPercent) line += formatted("  %" PRIu64 " ", total_) + unit_;
      line += humanMemory(memory) + "\n";
    } else {
      line = "[" + stage_ + "] ";
      if (event == Event::End) line += "done ";
      if (knowPercent) {
        line += formatted("%.1f%% %" PRIu64 "/%" PRIu64 " ", percent, done, total_) + unit_;
      } else {
        line += formatted("%" PRIu64 " ", done) + unit_;
      }
      line += "  elapsed " + humanSeconds(elapsed);
      if (knowEta) line += "  ETA " + humanSeconds(eta);
      if (triangles > 0 && elapsed > 0) line += "  " + humanRate(triangleRate, "tri");
      if (voxels > 0 && elapsed > 0) line += "  " + humanRate(voxelRate, "vox");
      line += humanMemory(memory) + "\n";
    }
    std::fputs(line.c_str(), out_);
    std::fflush(out_);
  } catch (...) {
  }
}

}  // namespace svodag
