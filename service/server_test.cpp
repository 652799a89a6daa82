#include "service/server.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sqlite3.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "service/catalog.h"
#include "service/jobs.h"
#include "tests/support/held_validation.h"
#include "tests/support/scratch_dir.h"

namespace svodag::service {
namespace {

namespace fs = std::filesystem;

struct Response {
  unsigned status = 0;
  std::string head, body;
  nlohmann::json json() const { return nlohmann::json::parse(body, nullptr, false); }
};

// The routes and the status each kind of failure gets, through a real
// server on a free port (no build runs: the runner is never started).
class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    fs::create_directories(dir + "/root");
    fs::create_directories(dir + "/inputs/sub");
    std::ofstream(dir + "/inputs/mesh.ply") << "ply";
    std::ofstream(dir + "/root/broken.svdag")
        << "not a DAG, and long enough to be read as the header of one ......";
    catalog = std::make_unique<Catalog>(dir + "/root");
    startServer(RunnerConfig::kDefaultDiskReserve);
  }
  // (Re)starts the server and its runner, keeping the catalog.
  void startServer(uint64_t diskReserveBytes, int validationWaitSeconds = 10) {
    server.reset();
    jobs.reset();
    RunnerConfig runner;
    runner.root = dir + "/root";
    runner.svodagBinary = "/bin/false";
    runner.diskReserveBytes = diskReserveBytes;
    jobs = std::make_unique<JobRunner>(runner);
    ServerConfig config;
    config.root = dir + "/root";
    config.inputs = dir + "/inputs";
    config.port = 0;
    config.validationWaitSeconds = validationWaitSeconds;
    server = std::make_unique<Server>(config, *catalog, *jobs);
    server->start();
  }
  void TearDown() override {
    server.reset();
    jobs.reset();
    catalog.reset();
  }

  Response request(const std::string& method, const std::string& target,
                   const std::string& body = "", const std::string& headers = "") {
    const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(uint16_t(server->port()));
    ::inet_pton(AF_INET, "127.0.0.1", &address.sin_addr);
    EXPECT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
    const std::string text =
        method + " " + target + " HTTP/1.1\r\nHost: test\r\nConnection: close\r\n" + headers +
        (body.empty() ? "" : "Content-Length: " + std::to_string(body.size()) + "\r\n") + "\r\n" +
        body;
    EXPECT_EQ(::send(fd, text.data(), text.size(), MSG_NOSIGNAL), ssize_t(text.size()));
    std::string all;
    char buffer[4096];
    for (ssize_t n; (n = ::recv(fd, buffer, sizeof buffer, 0)) > 0;) all.append(buffer, size_t(n));
    ::close(fd);
    Response r;
    const size_t end = all.find("\r\n\r\n");
    r.head = all.substr(0, end);
    r.body = end == std::string::npos ? "" : all.substr(end + 4);
    if (all.rfind("HTTP/1.1 ", 0) == 0) r.status = unsigned(std::stoul(all.substr(9, 3)));
    return r;
  }

  testing::ScratchDir scratch{"svodag-server"};
  std::string dir = scratch.path().string();
  std::unique_ptr<JobRunner> jobs;
  std::unique_ptr<Catalog> catalog;
  std::unique_ptr<Server> server;
};

TEST_F(ServerTest, TheRoutesOfTheApi) {
  EXPECT_EQ(request("GET", "/healthz").status, 200u);
  EXPECT_EQ(request("HEAD", "/metrics").status, 200u);
  catalog->await("broken");  // the listing does not wait for its validation
  const Response list = request("GET", "/v1/dags");
  EXPECT_EQ(list.status, 200u);
  EXPECT_EQ(list.json(), nlohmann::json::parse(
                             R"({"dags":[],"validating":[]})"));  // the broken file is not listed
  EXPECT_EQ(request("GET", "/v1/dags/").status, 200u);
  EXPECT_EQ(request("OPTIONS", "/anything").status, 204u);
  EXPECT_EQ(request("GET", "/nowhere").status, 404u);
  EXPECT_EQ(request("GET", "/v1/dags/x/elsewhere").status, 404u);
  const Response method = request("POST", "/v1/dags");
  EXPECT_EQ(method.status, 405u);
  EXPECT_NE(method.head.find("Allow: GET, HEAD"), std::string::npos) << method.head;
  EXPECT_EQ(request("PUT", "/v1/builds").status, 405u);
  EXPECT_EQ(request("POST", "/v1/builds/0123456789abcdef").status, 405u);
}

TEST_F(ServerTest, EachFailureKindHasItsStatus) {
  const Response missing = request("GET", "/v1/dags/missing");
  EXPECT_EQ(missing.status, 404u);
  EXPECT_EQ(missing.json()["error"], "no DAG missing");
  EXPECT_EQ(missing.json()["status"], 404);
  for (const char* suffix : {"", "/meta", "/preview.png"}) {
    const Response broken = request("GET", std::string("/v1/dags/broken") + suffix);
    EXPECT_EQ(broken.status, 500u) << suffix;
    const std::string error = broken.json()["error"];
    EXPECT_EQ(error.rfind("the DAG broken is not valid: broken.svdag", 0), 0u)
        << error;  // named relative to the root
  }
  EXPECT_EQ(request("GET", "/v1/dags/.hidden").status, 400u);
  EXPECT_EQ(request("GET", "/v1/builds/0123456789abcdef").status, 404u);
  EXPECT_EQ(request("DELETE", "/v1/builds/0123456789abcdef").status, 404u);
  EXPECT_EQ(request("GET", "/v1/builds/.x").status, 400u);
  const auto build = [&](const std::string& input) {
    return request("POST", "/v1/builds", nlohmann::json{{"input", input}}.dump(),
                   "Content-Type: application/json\r\n");
  };
  const Response absent = build("absent.ply");
  EXPECT_EQ(absent.status, 404u);
  EXPECT_EQ(absent.json()["error"], "input \"absent.ply\": no such file");
  EXPECT_EQ(build("sub").status, 404u);
  EXPECT_EQ(build("../inputs/mesh.ply").status, 400u);
  EXPECT_EQ(build("/etc/passwd").status, 400u);
  const Response accepted = build("mesh.ply");
  EXPECT_EQ(accepted.status, 202u);
  const std::string id = accepted.json()["id"];
  const Response job = request("GET", "/v1/builds/" + id);
  EXPECT_EQ(job.status, 200u);
  EXPECT_EQ(job.json()["state"], "queued");
  EXPECT_EQ(job.json()["input"], "mesh.ply");
}

// A job whose record fails for another reason than a full disk is not 507:
// a database another connection holds (BEGIN EXCLUSIVE) is 503 with
// Retry-After, one whose table is not the server's (damaged) 500; each says
// why, and an upload goes with its answer.
TEST_F(ServerTest, AJobRecordThatFailsButNotForDiskIsNot507) {
  sqlite3* other = nullptr;
  ASSERT_EQ(sqlite3_open((dir + "/root/.svodag-serve/jobs.db").c_str(), &other), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(other, "BEGIN EXCLUSIVE;", nullptr, nullptr, nullptr), SQLITE_OK);
  const Response locked =
      request("POST", "/v1/builds?format=ply", "ply upload", "Content-Type: text/plain\r\n");
  EXPECT_EQ(locked.status, 503u) << locked.body;
  EXPECT_NE(locked.head.find("Retry-After: "), std::string::npos) << locked.head;
  const std::string why = locked.json()["error"];
  EXPECT_EQ(why.rfind("cannot record the job: another process holds the jobs database", 0), 0u)
      << why;
  EXPECT_TRUE(fs::is_empty(dir + "/root/.uploads"));
  ASSERT_EQ(sqlite3_exec(other, "ROLLBACK; DROP TABLE jobs; CREATE TABLE jobs (x);", nullptr,
                         nullptr, nullptr),
            SQLITE_OK);
  const Response damaged =
      request("POST", "/v1/builds", nlohmann::json{{"input", "mesh.ply"}}.dump(),
              "Content-Type: application/json\r\n");
  EXPECT_EQ(damaged.status, 500u) << damaged.body;
  const std::string broken = damaged.json()["error"];
  EXPECT_EQ(broken.rfind("cannot record the job: jobs database: ", 0), 0u) << broken;
  sqlite3_close(other);
}

// A server whose disk reserve exceeds the free space refuses every new
// build 507, naming the reserve: an upload by its declared length before its
// body is read, a build from --inputs at once; neither leaves a file.
TEST_F(ServerTest, BuildsThatWouldTakeTheDiskReserveAre507) {
  startServer(uint64_t{1} << 62);  // a reserve more than any disk has free
  const Response upload =
      request("POST", "/v1/builds?format=ply", "ply upload", "Content-Type: text/plain\r\n");
  EXPECT_EQ(upload.status, 507u) << upload.body;
  const std::string why = upload.json()["error"];
  EXPECT_NE(why.find("cannot store the upload: "), std::string::npos) << why;
  EXPECT_NE(why.find(" for the running builds (--disk-reserve), 10 more do not fit"),
            std::string::npos)
      << why;
  const Response input = request("POST", "/v1/builds", nlohmann::json{{"input", "mesh.ply"}}.dump(),
                                 "Content-Type: application/json\r\n");
  EXPECT_EQ(input.status, 507u) << input.body;
  const std::string refused = input.json()["error"];
  EXPECT_EQ(refused.rfind("cannot take the build: ", 0), 0u) << refused;
  EXPECT_TRUE(fs::is_empty(dir + "/root/.uploads"));
  EXPECT_EQ(jobs->queued(), 0u);
}

TEST_F(ServerTest, AJsonBodyIsToldByItsMediaTypeInAnyCase) {
  const std::string body = nlohmann::json{{"input", "absent.ply"}}.dump();
  // Read as JSON (the input is looked for: 404), not as an upload (400: no format).
  EXPECT_EQ(request("POST", "/v1/builds", body, "Content-Type: Application/JSON; charset=utf-8\r\n")
                .status,
            404u);
  EXPECT_EQ(request("POST", "/v1/builds", body, "Content-Type: application/jsonx\r\n").status,
            400u);
}

using testing::gatedDescriber;
using testing::ValidationGate;

// The value of the metric line that starts with `name ` in /metrics.
std::string metric(const std::string& metrics, const std::string& name) {
  const size_t at = metrics.find("\n" + name + " ");
  if (at == std::string::npos) return "";
  const size_t from = at + name.size() + 2;
  return metrics.substr(from, metrics.find('\n', from) - from);
}

// Requests for a DAG being validated wait for its one validation with no
// HTTP thread held: twelve of them on a server of two threads, and the
// server still answers everything else; once it ends, all twelve get the
// DAG. Each validated it on its own HTTP thread: three clients were all
// the threads and the listing waited for them.
TEST_F(ServerTest, RequestsForADagBeingValidatedWaitWithoutAThread) {
  testing::writeFullDag(dir + "/root/held.svdag", 4);
  server.reset();
  auto gate = std::make_shared<ValidationGate>();
  catalog = std::make_unique<Catalog>(dir + "/root", 2, gatedDescriber(gate, "held"));
  startServer(RunnerConfig::kDefaultDiskReserve,
              300);  // longer than any test: they wait for the gate
  std::vector<std::thread> clients;
  std::vector<Response> answers(12);
  for (size_t k = 0; k < answers.size(); ++k)
    clients.emplace_back([&, k] { answers[k] = request("GET", "/v1/dags/held/meta"); });
  // Until all twelve wait (each poll is itself answered meanwhile).
  std::string metrics;
  for (int polls = 0; polls < 6000; ++polls) {
    metrics = request("GET", "/metrics").body;
    if (metric(metrics, "svodag_validation_waiting_requests") == "12") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_EQ(metric(metrics, "svodag_validation_waiting_requests"), "12") << metrics;
  EXPECT_EQ(request("GET", "/healthz").status, 200u);
  EXPECT_EQ(request("GET", "/v1/dags/broken").status, 500u);  // another file's verdict meanwhile
  const Response list = request("GET", "/v1/dags");
  EXPECT_EQ(list.status, 200u);
  EXPECT_EQ(list.json()["validating"], nlohmann::json::parse(R"(["held"])")) << list.body;
  // One validation of held, however many asked.
  EXPECT_EQ(gate->enteredSoFar(), 1);
  EXPECT_EQ(catalog->counts().queued, 0u);
  gate->release();
  for (std::thread& t : clients) t.join();
  for (const Response& r : answers) {
    EXPECT_EQ(r.status, 200u) << r.body;
    EXPECT_EQ(r.json()["id"], "held");
  }
  EXPECT_EQ(gate->enteredSoFar(), 1);
}

// Past its wait a request for a DAG still being validated is answered 503
// with Retry-After, saying so, and the DAG is not listed yet.
TEST_F(ServerTest, ADagStillBeingValidatedPastTheWaitIs503) {
  testing::writeFullDag(dir + "/root/held.svdag", 4);
  server.reset();
  auto gate = std::make_shared<ValidationGate>();
  catalog = std::make_unique<Catalog>(dir + "/root", 1, gatedDescriber(gate, "held"));
  for (int wait : {0, 1}) {
    startServer(RunnerConfig::kDefaultDiskReserve, wait);
    for (const char* suffix : {"", "/meta", "/preview.png"}) {
      const Response r = request("GET", std::string("/v1/dags/held") + suffix);
      EXPECT_EQ(r.status, 503u) << suffix << " " << r.body;
      EXPECT_NE(r.head.find("Retry-After: "), std::string::npos) << r.head;
      EXPECT_EQ(r.json()["error"], "the DAG held is being validated; ask again in a moment");
      EXPECT_EQ(r.json()["validating"], true);
    }
  }
  EXPECT_EQ(request("GET", "/v1/dags").json()["dags"], nlohmann::json::array());
  EXPECT_EQ(gate->enteredSoFar(), 1);
  gate->release();
  catalog->await("held");
  EXPECT_EQ(request("GET", "/v1/dags/held/meta").status, 200u);
}

TEST_F(ServerTest, MetricsCountByRouteTemplate) {
  request("GET", "/v1/dags/missing");
  request("GET", "/v1/dags/other");
  const std::string metrics = request("GET", "/metrics").body;
  EXPECT_NE(metrics.find("svodag_http_requests_total{route=\"/v1/dags/{id}\",status=\"404\"} 2\n"),
            std::string::npos)
      << metrics;
}

}  // namespace
}  // namespace svodag::service
