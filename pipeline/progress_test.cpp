#include "pipeline/progress.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "core/error.h"
#include "core/parallel.h"

namespace svodag {

namespace {

using namespace std::chrono_literals;
using nlohmann::json;

// A real file as `out`: the reporter flushes each line, so the test can read
// what is there so far from its own stream while the reporter still runs.
class Capture {
 public:
  explicit Capture(const std::string& name)
      : path_((std::filesystem::temp_directory_path() /
               ("svodag-test-" + std::to_string(::getpid()) + "-" + name))
                  .string()),
        file_(std::fopen(path_.c_str(), "w")) {}
  ~Capture() {
    std::fclose(file_);
    std::filesystem::remove(path_);
  }
  std::FILE* file() const { return file_; }

  std::string text() const {
    std::ifstream in(path_);
    std::stringstream all;
    all << in.rdbuf();
    return all.str();
  }

  // The whole lines written so far.
  std::vector<std::string> lines() const {
    std::vector<std::string> result;
    const std::string text = this->text();
    for (size_t start = 0, end; (end = text.find('\n', start)) != std::string::npos;
         start = end + 1)
      result.push_back(text.substr(start, end - start));
    return result;
  }

  std::vector<json> jsonLines() const {
    std::vector<json> result;
    for (const auto& line : lines())
      result.push_back(json::parse(line));  // throws if any is not whole
    return result;
  }

  // Polls until `found` holds for some line; generous, for loaded machines.
  template <class Found>
  bool waitFor(Found found) const {
    for (auto deadline = std::chrono::steady_clock::now() + 10s;
         std::chrono::steady_clock::now() < deadline;) {
      for (const auto& line : lines())
        if (found(line)) return true;
      std::this_thread::sleep_for(5ms);
    }
    return false;
  }

 private:
  std::string path_;
  std::FILE* file_;
};

bool isEvent(const std::string& line, const std::string& event) {
  return line.find("\"event\":\"" + event + "\"") != std::string::npos;
}

}  // namespace

TEST(Progress, ParsesFormatNames) {
  EXPECT_EQ(parseProgressFormat("human"), ProgressFormat::Human);
  EXPECT_EQ(parseProgressFormat("json"), ProgressFormat::Json);
  EXPECT_EQ(parseProgressFormat("none"), ProgressFormat::None);
  try {
    parseProgressFormat("loud");
    FAIL() << "accepted 'loud'";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Usage);
    EXPECT_NE(std::string(e.what()).find("--progress"), std::string::npos);
  }
}

TEST(Progress, ReadsMemoryUse) {
  const MemoryUse use = currentMemoryUse();
  EXPECT_GT(use.resident, 0u);
  EXPECT_GE(use.peak, use.resident);
}

TEST(Progress, JsonLinesCarryStageCountsAndSummary) {
  Capture capture("progress-json");
  {
    Progress progress(ProgressFormat::Json, capture.file(), 20ms);
    progress.beginStage("tiles", 100, "tiles");
    progress.advance(50);
    progress.addTriangles(1'000'000);
    progress.addVoxels(5'000'000);
    ASSERT_TRUE(capture.waitFor([](const std::string& line) {
      return isEvent(line, "progress") && line.find("\"done\":50,") != std::string::npos;
    }));
    progress.advance(50);
    progress.endStage();
    progress.finish(R"({"dag_nodes":12,"event":"ignored"})");
  }
  const auto lines = capture.jsonLines();
  ASSERT_GE(lines.size(), 4u);

  EXPECT_EQ(lines.front()["event"], "stage_begin");
  EXPECT_EQ(lines.front()["stage"], "tiles");
  EXPECT_EQ(lines.front()["done"], 0);
  EXPECT_EQ(lines.front()["total"], 100);
  EXPECT_EQ(lines.front()["unit"], "tiles");

  // A loaded machine may tick before advance(50); take the first tick after.
  const auto half =
      std::find_if(lines.begin(), lines.end(), [](const json& j) { return j["done"] == 50; });
  ASSERT_NE(half, lines.end());
  const json& tick = *half;
  EXPECT_EQ(tick["event"], "progress");
  EXPECT_EQ(tick["done"], 50);
  EXPECT_DOUBLE_EQ(tick["percent"].get<double>(), 50.0);
  EXPECT_TRUE(tick["eta_s"].is_number());
  EXPECT_GT(tick["elapsed_s"].get<double>(), 0.0);
  EXPECT_GT(tick["triangles_per_s"].get<double>(), 0.0);
  EXPECT_GT(tick["voxels_per_s"].get<double>(), tick["triangles_per_s"].get<double>());
  EXPECT_GT(tick["rss_bytes"].get<uint64_t>(), 0u);
  EXPECT_GE(tick["peak_rss_bytes"].get<uint64_t>(), tick["rss_bytes"].get<uint64_t>());

  const json& end = lines[lines.size() - 2];
  EXPECT_EQ(end["event"], "stage_end");
  EXPECT_EQ(end["done"], 100);
  EXPECT_DOUBLE_EQ(end["percent"].get<double>(), 100.0);

  const json& done = lines.back();
  EXPECT_EQ(done["event"], "done");
  EXPECT_EQ(done["dag_nodes"], 12);
  EXPECT_TRUE(done.contains("elapsed_s"));
  EXPECT_TRUE(done.contains("peak_rss_bytes"));
}

TEST(Progress, UnknownTotalHasNoPercentOrEta) {
  Capture capture("progress-unknown");
  {
    Progress progress(ProgressFormat::Json, capture.file(), 20ms);
    progress.beginStage("scan", 0, "triangles");
    progress.advance(7);
    ASSERT_TRUE(capture.waitFor([](const std::string& line) { return isEvent(line, "progress"); }));
  }
  const auto lines = capture.jsonLines();
  ASSERT_GE(lines.size(), 2u);
  EXPECT_EQ(lines[1]["done"], 7);
  EXPECT_TRUE(lines[1]["percent"].is_null());
  EXPECT_TRUE(lines[1]["eta_s"].is_null());
  // Destroyed mid-stage: no end line claims the stage finished.
  for (const auto& line : lines) EXPECT_NE(line["event"], "stage_end");
}

TEST(Progress, NoneWritesNothing) {
  Capture capture("progress-none");
  {
    Progress progress(ProgressFormat::None, capture.file(), 1ms);
    progress.beginStage("tiles", 10, "tiles");
    progress.advance(5);
    std::this_thread::sleep_for(20ms);
    progress.endStage();
    progress.finish(R"({"dag_nodes":1})");
  }
  std::fflush(capture.file());
  EXPECT_EQ(capture.text(), "");
}

TEST(Progress, WakesPromptlyOnEndAndDestruction) {
  Capture capture("progress-prompt");
  const auto start = std::chrono::steady_clock::now();
  {
    Progress progress(ProgressFormat::Json, capture.file(), std::chrono::minutes(10));
    progress.beginStage("merge", 3, "levels");
    progress.advance(3);
    progress.endStage();
    progress.beginStage("write", 1, "files");
  }
  EXPECT_LT(std::chrono::steady_clock::now() - start, 5s);
  const auto lines = capture.jsonLines();
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[0]["event"], "stage_begin");
  EXPECT_EQ(lines[1]["event"], "stage_end");
  EXPECT_EQ(lines[2]["event"], "stage_begin");
  EXPECT_EQ(lines[2]["stage"], "write");
}

TEST(Progress, BeginningAStageEndsTheRunningOne) {
  Capture capture("progress-next");
  {
    Progress progress(ProgressFormat::Json, capture.file(), std::chrono::minutes(10));
    progress.beginStage("scan", 0, "triangles");
    progress.advance(4);
    progress.beginStage("partition", 2, "passes");
  }
  const auto lines = capture.jsonLines();
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[1]["event"], "stage_end");
  EXPECT_EQ(lines[1]["stage"], "scan");
  EXPECT_EQ(lines[1]["done"], 4);
  EXPECT_EQ(lines[2]["stage"], "partition");
  EXPECT_EQ(lines[2]["done"], 0);
}

TEST(Progress, CountsFromManyThreadsInWholeLines) {
  Capture capture("progress-threads");
  {
    Progress progress(ProgressFormat::Json, capture.file(), 1ms);
    progress.beginStage("tiles", 80'000, "tiles");
    onThreads(8, [&](int) {
      for (int i = 0; i < 10'000; ++i) {
        progress.advance();
        progress.addVoxels(3);
      }
    });
    progress.endStage();
  }
  const auto lines = capture.jsonLines();  // every line parses: none was torn
  ASSERT_GE(lines.size(), 2u);
  uint64_t last = 0;
  for (const auto& line : lines) {
    EXPECT_GE(line["done"].get<uint64_t>(), last);
    last = line["done"].get<uint64_t>();
  }
  EXPECT_EQ(lines.back()["event"], "stage_end");
  EXPECT_EQ(lines.back()["done"], 80'000);
}

TEST(Progress, HumanLinesReadAsDocumented) {
  Capture capture("progress-human");
  {
    Progress progress(ProgressFormat::Human, capture.file(), 20ms);
    progress.beginStage("tiles", 278, "tiles");
    progress.advance(120);
    progress.addTriangles(2'000'000);
    ASSERT_TRUE(capture.waitFor(
        [](const std::string& line) { return line.find("120/278") != std::string::npos; }));
    progress.advance(158);
    progress.finish(R"({"dag_nodes":12,"output":"out.svdag"})");
  }
  const auto lines = capture.lines();
  ASSERT_GE(lines.size(), 4u);
  EXPECT_EQ(lines[0].rfind("[tiles] start  278 tiles  RSS ", 0), 0u) << lines[0];
  const auto tick = std::find_if(lines.begin(), lines.end(), [](const std::string& line) {
    return line.find("120/278") != std::string::npos;
  });
  ASSERT_NE(tick, lines.end());
  EXPECT_EQ(tick->rfind("[tiles] 43.2% 120/278 tiles  elapsed ", 0), 0u) << *tick;
  EXPECT_NE(tick->find("  ETA "), std::string::npos) << *tick;
  EXPECT_NE(tick->find("tri/s"), std::string::npos) << *tick;
  EXPECT_EQ(tick->find("vox/s"), std::string::npos) << *tick;  // no voxels counted
  EXPECT_NE(tick->find(" MB (peak "), std::string::npos) << *tick;
  const auto& end = lines[lines.size() - 2];
  EXPECT_EQ(end.rfind("[tiles] done 100.0% 278/278 tiles  elapsed ", 0), 0u) << end;
  EXPECT_EQ(end.find("ETA"), std::string::npos) << end;
  EXPECT_EQ(lines.back().rfind("[done] in ", 0), 0u) << lines.back();
  EXPECT_NE(lines.back().find("  dag_nodes 12  output out.svdag"), std::string::npos)
      << lines.back();
}

TEST(Progress, RejectsASummaryThatIsNotAnObject) {
  Capture capture("progress-summary");
  Progress progress(ProgressFormat::Json, capture.file(), 20ms);
  for (const char* summary : {"[1,2]", "{\"a\":"}) {
    try {
      progress.finish(summary);
      FAIL() << "accepted " << summary;
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::Internal);
    }
  }
}

}  // namespace svodag
