#include "service/server.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <fcntl.h>
#include <microhttpd.h>
#include <poll.h>
#include <signal.h>
#include <strings.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <thread>
#include <unordered_set>
#include <vector>

#include "core/crash_point.h"
#include "core/error.h"
#include "formats/file_io.h"
#include "service/archive.h"
#include "service/catalog.h"
#include "service/child_output.h"
#include "service/failure.h"
#include "service/http.h"
#include "service/jobs.h"
#include "service/paths.h"
#include "service/viewer.h"

namespace svodag::service {

namespace {

using Json = nlohmann::json;

// What an exception no route answered itself is: 507 for a full disk (told
// by its errno, the jobs database's too), 500 for anything else.
unsigned statusOf(const std::exception& e) {
  const auto* error = dynamic_cast<const Error*>(&e);
  return storageStatus(error ? error->systemError() : 0);
}

// Unix seconds as UTC text in a strftime format.
std::string utc(double unixSeconds, const char* format) {
  const time_t t = time_t(unixSeconds);
  struct tm tm;
  gmtime_r(&t, &tm);
  char text[64];
  std::strftime(text, sizeof text, format, &tm);
  return text;
}
std::string isoDate(double unixSeconds) {
  return unixSeconds <= 0 ? "" : utc(unixSeconds, "%Y-%m-%dT%H:%M:%SZ");
}

// What a request needs between the calls libmicrohttpd makes for it.
struct Request {
  std::string route = "other";  // the route's template, for /metrics
  bool started = false;
  // POST /v1/builds
  bool upload = false;
  std::string body;        // JSON body
  std::string uploadPath;  // the mesh being received
  int uploadFd = -1;
  uint64_t received = 0;
  bool tooLarge = false;
  bool writeFailed = false;
  int writeError = 0;     // errno of the failed write
  std::string diskShort;  // or why it would have taken the disk's reserve
  unsigned status = 0;
  uint64_t bytesPlanned = 0;  // body bytes of the response
  std::atomic<int>* arriving =
      nullptr;  // the server's count of uploads arriving, while this is one
  // Set when it first waits for a DAG's validation: it is answered 503 past
  // it, or with the verdict on the file it asked for (Catalog::find).
  std::optional<std::chrono::steady_clock::time_point> waitUntil;
  std::optional<FileIdentity> askedFor;
  bool answerBeforeStop = false;  // resumed as the server stops: it waits for this answer
  ~Request() {
    if (uploadFd >= 0) ::close(uploadFd);
    if (arriving) --*arriving;
  }
};

// What the watchdog knows of an open connection (its socket context).
struct Connection {
  int fd = -1;
  std::chrono::steady_clock::time_point deadline;  // the current request must have arrived by then
  bool answering = false;                          // arrived: only the idle timeout applies
};

// A multipart/byteranges body being sent, with its own descriptor of the DAG.
struct MultipartReader {
  int fd = -1;
  http::MultipartBody body;
  ~MultipartReader() {
    if (fd >= 0) ::close(fd);
  }
};

ssize_t readMultipart(void* cls, uint64_t pos, char* buf, size_t max) {
  auto* reader = static_cast<MultipartReader*>(cls);
  const http::BodySlice slice = http::sliceAt(reader->body, pos, max);
  if (slice.bytes == 0) return MHD_CONTENT_READER_END_OF_STREAM;
  if (!slice.text.empty()) {
    std::memcpy(buf, slice.text.data(), slice.bytes);
    return ssize_t(slice.bytes);
  }
  const ssize_t got = ::pread(reader->fd, buf, slice.bytes, off_t(slice.fileOffset));
  return got > 0 ? got : MHD_CONTENT_READER_END_WITH_ERROR;
}

void freeMultipart(void* cls) { delete static_cast<MultipartReader*>(cls); }

// Percent-decoding of the URL and arguments (http::percentDecode).
size_t unescape(void*, struct MHD_Connection*, char* s) { return http::percentDecode(s); }

// Ranges up to this size are read and sent from memory.
constexpr uint64_t kSmallBody = 256 * 1024;

// How long a stopping server waits for its 503s to the requests that waited
// for a validation to be sent: they are small (in the socket's buffer at
// once); only a client that never reads is not waited for past this.
constexpr auto kStopAnswerWait = std::chrono::seconds(5);

// Error texts can quote bytes of a mesh: never let them break the JSON.
std::string dumpJson(const Json& j) {
  return j.dump(-1, ' ', false, Json::error_handler_t::replace);
}

// What a preview's child process (svodag-render preview) came to.
struct RenderOutcome {
  enum Kind { Done, Changed, Failed, Died } kind = Failed;
  std::string message;           // Failed: the renderer's error, naming the DAG; Died: why
  bool diskFull = false;         // Failed for a full disk: its last line says so (jobs.h)
  uint64_t rays = 0, steps = 0;  // Done: what it traced
};

// Renders the preview of `dag` into `output` in a child process on the
// descriptor the catalogue validated (inherited as descriptor 3), so that a
// DAG rewritten under the trace, or any fault of the render, ends the child
// and never the server. Bounded in time (killed past the limit) and in
// address space (the DAG's mapping plus config.previewMemoryBytes).
RenderOutcome renderInChild(const ServerConfig& config, const DagInfo& dag, int width, int height,
                            double azimuth, double elevation, const std::string& output) {
  const auto number = [](double x) {
    char text[32];
    std::snprintf(text, sizeof text, "%.17g", x);  // exactly the value parsed from the request
    return std::string(text);
  };
  std::vector<std::string> args = {config.renderBinary,
                                   "preview",
                                   "--fd",
                                   "3",
                                   "--name",
                                   dag.name,
                                   "--checksum",
                                   dag.checksum,
                                   "--width",
                                   std::to_string(width),
                                   "--height",
                                   std::to_string(height),
                                   "--azimuth",
                                   number(azimuth),
                                   "--elevation",
                                   number(elevation),
                                   "-o",
                                   output};
  const rlim_t addressSpace = rlim_t(dag.bytes + config.previewMemoryBytes);
  const int dagFd = dag.file->fd;
  const Child child =
      startChild(args, "the renderer", ChildPipe::StdoutAndStderr, [dagFd, addressSpace] {
        if (dagFd == 3)
          ::fcntl(3, F_SETFD, 0);  // dup2 onto itself would keep close-on-exec
        else
          ::dup2(dagFd, 3);
        const rlimit limit{addressSpace, addressSpace};
        ::setrlimit(RLIMIT_AS, &limit);
      });
  const pid_t pid = child.pid;
  // The child's stdout and stderr: its counts, or its error, in a few lines.
  std::string text;
  const bool timedOut = readChildOutput(child.output, pid, config.previewTimeLimitSeconds,
                                        [&](const char* data, size_t size) {
                                          if (text.size() < 65536) text.append(data, size);
                                        });
  ::close(child.output);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  RenderOutcome outcome;
  if (WIFSIGNALED(status)) {
    outcome.kind = RenderOutcome::Died;
    outcome.message = "the renderer failed (signal " + std::to_string(WTERMSIG(status)) +
                      (timedOut ? ": past the preview time limit of " +
                                      std::to_string(config.previewTimeLimitSeconds) + " s)"
                                : ")");
    return outcome;
  }
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 127;
  unsigned long long rays = 0, steps = 0;
  if (code == 0 && std::sscanf(text.c_str(), "rays %llu steps %llu", &rays, &steps) == 2) {
    outcome.kind = RenderOutcome::Done;
    outcome.rays = rays, outcome.steps = steps;
  } else if (code == kPreviewChangedExit) {
    outcome.kind = RenderOutcome::Changed;
  } else {
    // The last "svodag: error: " line is the renderer's own message.
    static const std::string prefix = "svodag: error: ";
    const size_t at = text.rfind(prefix);
    const size_t end = at == std::string::npos ? at : text.find('\n', at);
    outcome.message = at == std::string::npos
                          ? "the renderer failed (exit " + std::to_string(code) + ")"
                          : text.substr(at + prefix.size(),
                                        end == std::string::npos ? end : end - at - prefix.size());
    std::string last = text.substr(0, text.find_last_not_of('\n') + 1);
    last = last.substr(last.rfind('\n') + 1);  // npos + 1: the whole text
    outcome.diskFull = failedForLackOfDisk(code, last);
  }
  return outcome;
}

}  // namespace

struct Server::State {
  ServerConfig config;
  Catalog& catalog;
  JobRunner& jobs;
  ViewerFiles viewer;
  MHD_Daemon* daemon = nullptr;
  int port = 0;
  std::mutex metricsMutex;
  std::map<std::pair<std::string, unsigned>, uint64_t> requests;  // (route, status) -> count
  std::atomic<uint64_t> bytesSent{0};
  std::mutex previewMutex;                                // one preview rendered at a time
  std::atomic<int> uploadsArriving{0};                    // each may become a waiting build
  std::atomic<uint64_t> previewRays{0}, previewSteps{0};  // what the previews traced
  // Open connections, for the watchdog that closes those whose request
  // takes longer than the header or request timeout to arrive.
  std::mutex connectionsMutex;
  std::unordered_set<Connection*> connections;
  std::condition_variable stopWatchdog;
  bool stopping = false;
  std::thread watchdog;
  // Requests suspended until a DAG's validation ends or their wait runs out.
  struct Waiter {
    MHD_Connection* connection;
    Request* request;
    std::string id;
    std::chrono::steady_clock::time_point until;
  };
  std::mutex waitersMutex;
  std::vector<Waiter> waiters;
  bool closing = false;  // the server stops: no request waits any more
  // Requests resumed as the server stops whose 503 is not sent yet
  // (libmicrohttpd's stop closes a connection with its answer unsent).
  size_t stopAnswersDue = 0;
  std::condition_variable stopAnswered;

  State(ServerConfig c, Catalog& cat, JobRunner& j)
      : config(std::move(c)), catalog(cat), jobs(j), viewer(config.webDirectory) {}

  // --- responses ---------------------------------------------------------------

  static void addCommonHeaders(MHD_Response* r) {
    // Browsers on other origins may read DAGs (reading is public; writing
    // needs the token, which CORS does not hand out).
    MHD_add_response_header(r, "Access-Control-Allow-Origin", "*");
    MHD_add_response_header(
        r, "Access-Control-Expose-Headers",
        "ETag, Content-Range, Content-Length, Accept-Ranges, Last-Modified, Location");
    // No answer, errors included, is sniffed into a page or runs anything;
    // the viewer's pages bring their own policy.
    if (!MHD_get_response_header(r, "X-Content-Type-Options"))
      MHD_add_response_header(r, "X-Content-Type-Options", "nosniff");
    if (!MHD_get_response_header(r, "Content-Security-Policy"))
      MHD_add_response_header(r, "Content-Security-Policy",
                              "default-src 'none'; frame-ancestors 'none'");
  }

  MHD_Result send(MHD_Connection* c, Request& req, unsigned status, MHD_Response* r,
                  uint64_t bodyBytes) {
    addCommonHeaders(r);
    enter(connectionOf(c), Phase::Answering);
    req.status = status;
    req.bytesPlanned = bodyBytes;
    const MHD_Result result = MHD_queue_response(c, status, r);
    MHD_destroy_response(r);
    return result;
  }

  using Headers = std::initializer_list<std::pair<const char*, std::string>>;

  MHD_Result sendText(MHD_Connection* c, Request& req, unsigned status, const std::string& body,
                      const char* type, Headers headers = {}) {
    MHD_Response* r = MHD_create_response_from_buffer(body.size(), const_cast<char*>(body.data()),
                                                      MHD_RESPMEM_MUST_COPY);
    MHD_add_response_header(r, "Content-Type", type);
    MHD_add_response_header(r, "Cache-Control", "no-store");
    for (const auto& [name, value] : headers) MHD_add_response_header(r, name, value.c_str());
    return send(c, req, status, r, body.size());
  }

  MHD_Result sendJson(MHD_Connection* c, Request& req, unsigned status, const Json& body,
                      Headers headers = {}) {
    return sendText(c, req, status, dumpJson(body) + "\n", "application/json", headers);
  }

  MHD_Result sendError(MHD_Connection* c, Request& req, unsigned status, const std::string& message,
                       Headers headers = {}) {
    // Clients see files named under the root and the inputs, as they name them.
    const std::string shown = relativeTo(relativeTo(message, config.root), config.inputs);
    return sendJson(c, req, status, Json{{"error", shown}, {"status", status}}, headers);
  }

  // Retry-After for a DAG still being validated: about what a large one takes.
  static constexpr const char* kValidatingRetryAfter = "5";

  MHD_Result sendViewer(MHD_Connection* c, Request& req, const ViewerReply& reply) {
    if (reply.failure && reply.failure->kind == FailureKind::Validating)
      return sendError(c, req, httpStatus(reply.failure->kind), reply.failure->message,
                       {{"Retry-After", kValidatingRetryAfter}});
    if (reply.failure)
      return sendError(c, req, httpStatus(reply.failure->kind), reply.failure->message);
    MHD_Response* r = MHD_create_response_from_buffer(
        reply.body.size(), const_cast<char*>(reply.body.data()), MHD_RESPMEM_MUST_COPY);
    MHD_add_response_header(r, "Content-Type", reply.contentType.c_str());
    for (const auto& [name, value] : reply.headers)
      MHD_add_response_header(r, name.c_str(), value.c_str());
    return send(c, req, MHD_HTTP_OK, r, reply.body.size());
  }

  // A DAG route's failure: its status, and for a DAG being validated
  // Retry-After and "validating": true beside the error.
  MHD_Result sendFailure(MHD_Connection* c, Request& req, const std::string& id,
                         const Failure& failure) {
    const unsigned status = httpStatus(failure.kind);
    if (failure.kind != FailureKind::Validating)
      return sendError(c, req, status, dagFailureMessage(id, failure));
    return sendJson(
        c, req, status,
        Json{{"error", dagFailureMessage(id, failure)}, {"status", status}, {"validating", true}},
        {{"Retry-After", kValidatingRetryAfter}});
  }

  // --- waiting for a validation ---------------------------------------------------

  // The DAG `id` from the catalogue. One being validated suspends the
  // connection (`suspended`: its HTTP thread goes back to the others) until
  // the validation ends or the request's wait runs out; libmicrohttpd then
  // calls the handler again, which asks again. Past the wait, or while the
  // server stops, the failure is Validating (503).
  std::optional<DagInfo> findDag(MHD_Connection* c, Request& req, const std::string& id,
                                 Failure& failure, bool& suspended) {
    auto dag = catalog.find(id, &failure, &req.askedFor);
    if (dag || failure.kind != FailureKind::Validating) return dag;
    const auto now = std::chrono::steady_clock::now();
    if (!req.waitUntil)
      req.waitUntil = now + std::chrono::seconds(std::max(0, config.validationWaitSeconds));
    if (now >= *req.waitUntil) return dag;
    std::lock_guard lock(waitersMutex);
    // Asked again under the lock: a validation that ended after the first
    // answer has called resumeWaiting already, or calls it after this.
    dag = catalog.find(id, &failure, &req.askedFor);
    if (dag || failure.kind != FailureKind::Validating || closing) return dag;
    MHD_suspend_connection(c);
    waiters.push_back({c, &req, id, *req.waitUntil});
    suspended = true;
    return dag;
  }

  // Resumes the waiting requests `which` picks (each is handled again).
  template <class Pick>
  void resumeWaiting(Pick which) {
    std::lock_guard lock(waitersMutex);
    std::erase_if(waiters, [&](const Waiter& w) {
      if (!which(w)) return false;
      MHD_resume_connection(w.connection);
      return true;
    });
  }

  // --- routes ------------------------------------------------------------------

  MHD_Result handle(MHD_Connection* c, const std::string& url, const std::string& method,
                    Request& req) {
    if (method == "OPTIONS") {
      req.route = "OPTIONS";
      MHD_Response* r = MHD_create_response_from_buffer(0, nullptr, MHD_RESPMEM_PERSISTENT);
      MHD_add_response_header(r, "Access-Control-Allow-Methods",
                              "GET, HEAD, POST, DELETE, OPTIONS");
      MHD_add_response_header(
          r, "Access-Control-Allow-Headers",
          "Authorization, Content-Type, Range, If-None-Match, If-Modified-Since, If-Range");
      MHD_add_response_header(r, "Access-Control-Max-Age", "86400");
      return send(c, req, MHD_HTTP_NO_CONTENT, r, 0);
    }
    auto only = [&](std::initializer_list<const char*> methods) {
      for (const char* m : methods)
        if (method == m) return true;
      return false;
    };
    auto notAllowed = [&](const char* allow) {
      return sendError(c, req, MHD_HTTP_METHOD_NOT_ALLOWED,
                       "method " + method + " is not allowed here", {{"Allow", allow}});
    };
    if (url == "/healthz") {
      req.route = "/healthz";
      if (!only({"GET", "HEAD"})) return notAllowed("GET, HEAD");
      return sendJson(c, req, MHD_HTTP_OK, Json{{"status", "ok"}});
    }
    if (url == "/metrics") {
      req.route = "/metrics";
      if (!only({"GET", "HEAD"})) return notAllowed("GET, HEAD");
      return sendText(c, req, MHD_HTTP_OK, metrics(), "text/plain; version=0.0.4");
    }
    if (url == "/v1/dags" || url == "/v1/dags/") {
      req.route = "/v1/dags";
      if (!only({"GET", "HEAD"})) return notAllowed("GET, HEAD");
      Json list = Json::array();
      const Catalog::Listing listing = catalog.list();  // never waits for a validation
      for (const DagInfo& d : listing.dags)
        list.push_back({{"id", d.id},
                        {"bytes", d.bytes},
                        {"depth", d.depth},
                        {"voxels", d.voxels},
                        {"created", isoDate(double(d.mtimeNs) / 1e9)},
                        {"source", Json::parse(d.sourceJson)},
                        {"checksum", d.checksum},
                        {"url", "/v1/dags/" + d.id}});
      return sendJson(c, req, MHD_HTTP_OK,
                      Json{{"dags", list}, {"validating", listing.validating}});
    }
    if (url.rfind("/v1/dags/", 0) == 0) {
      std::string rest = url.substr(9);
      std::string suffix;
      if (const size_t slash = rest.find('/'); slash != std::string::npos)
        suffix = rest.substr(slash), rest = rest.substr(0, slash);
      if (suffix.empty()) {
        req.route = "/v1/dags/{id}";
        if (!only({"GET", "HEAD"})) return notAllowed("GET, HEAD");
      } else if (suffix == "/meta") {
        req.route = "/v1/dags/{id}/meta";
        if (!only({"GET", "HEAD"})) return notAllowed("GET, HEAD");
      } else if (suffix == "/preview.png") {
        req.route = "/v1/dags/{id}/preview.png";
        if (!only({"GET", "HEAD"})) return notAllowed("GET, HEAD");
      } else {
        return sendError(c, req, MHD_HTTP_NOT_FOUND, "no such resource");
      }
      if (!isValidId(rest))
        return sendError(c, req, MHD_HTTP_BAD_REQUEST,
                         "not a valid DAG id (1..128 of A-Z a-z 0-9 _ . -, not starting with '.')");
      Failure failure;
      bool suspended = false;
      const auto dag = findDag(c, req, rest, failure, suspended);
      if (suspended) return MHD_YES;
      if (!dag) return sendFailure(c, req, rest, failure);
      if (suffix == "/meta")
        return sendText(c, req, MHD_HTTP_OK, dag->metaJson + "\n", "application/json");
      if (suffix == "/preview.png") return preview(c, req, *dag);
      return serveFile(c, req, *dag);
    }
    if (const auto route = ViewerFiles::routeOf(url)) {
      req.route = *route;
      if (!only({"GET", "HEAD"})) return notAllowed("GET, HEAD");
      // A page of a DAG being validated waits for it as the DAG's routes do.
      if (const std::string id = *route == "/view/{id}" ? url.substr(6) : ""; isValidId(id)) {
        Failure failure;
        bool suspended = false;
        if (!findDag(c, req, id, failure, suspended)) {
          if (suspended) return MHD_YES;
          if (failure.kind == FailureKind::Validating) return sendFailure(c, req, id, failure);
        }
      }
      return sendViewer(c, req, viewer.answer(url, catalog));
    }
    if (url == "/v1/builds" || url == "/v1/builds/") {
      req.route = "/v1/builds";
      if (!only({"POST"})) return notAllowed("POST");
      return startBuild(c, req);
    }
    if (url.rfind("/v1/builds/", 0) == 0) {
      req.route = "/v1/builds/{id}";
      if (!only({"GET", "HEAD", "DELETE"})) return notAllowed("GET, HEAD, DELETE");
      // The method, then the token, then the id (RFC 9110's order: 405, 401, 400).
      if (method == "DELETE" && !authorized(c)) return unauthorized(c, req);
      const std::string id = url.substr(11);
      if (!isValidId(id)) return sendError(c, req, MHD_HTTP_BAD_REQUEST, "not a valid build id");
      if (method == "DELETE" && !jobs.cancel(id))
        return sendError(c, req, MHD_HTTP_NOT_FOUND, "no build " + id);
      const auto job = jobs.status(id);
      if (!job) return sendError(c, req, MHD_HTTP_NOT_FOUND, "no build " + id);
      return sendJson(c, req, MHD_HTTP_OK, jobJson(*job));
    }
    return sendError(c, req, MHD_HTTP_NOT_FOUND, "no such resource");
  }

  static Json jobJson(const JobStatus& j) {
    Json out = {{"id", j.id},
                {"state", jobStateName(j.state)},
                {"input", j.request.inputName},
                {"depth", j.request.depth},
                {"mode", j.request.mode},
                {"fill", j.request.fill},
                {"colour", j.request.colour && j.request.fill != "solid"},
                {"colour_error", j.request.colourError},
                {"created", isoDate(j.created)},
                {"url", "/v1/builds/" + j.id}};
    if (j.started > 0) out["started"] = isoDate(j.started);
    if (j.finished > 0) out["finished"] = isoDate(j.finished);
    if (j.state == JobState::Running) {
      out["stage"] = j.stage;
      out["percent"] = j.percent ? Json(*j.percent) : Json(nullptr);
      out["eta_s"] = j.etaSeconds ? Json(*j.etaSeconds) : Json(nullptr);
    }
    if (!j.error.empty()) out["error"] = j.error;
    if (j.state == JobState::Done) out["dag"] = "/v1/dags/" + j.id;
    return out;
  }

  bool authorized(MHD_Connection* c) const {
    // Without a token a browser page on any origin could start builds
    // (a POST of text/plain needs no preflight): refuse writes that a
    // browser sent, i.e. that carry an Origin header.
    if (config.token.empty())
      return MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Origin") == nullptr;
    const char* header = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Authorization");
    return header && http::bearerTokenMatches(header, config.token);
  }

  MHD_Result unauthorized(MHD_Connection* c, Request& req) {
    return sendError(c, req, MHD_HTTP_UNAUTHORIZED,
                     config.token.empty()
                         ? "builds from a browser need the server to run with --token-file"
                         : "a bearer token is needed to build",
                     {{"WWW-Authenticate", "Bearer"}});
  }

  // --- the DAG file --------------------------------------------------------------

  MHD_Result serveFile(MHD_Connection* c, Request& req, DagInfo dag) {
    // The catalogue holds the validated file open: read that inode. A body
    // that libmicrohttpd sends later gets its own descriptor (it closes it).
    const int held = dag.file->fd;
    auto ownDescriptor = [&] { return ::fcntl(held, F_DUPFD_CLOEXEC, 0); };
    const std::string etag = http::strongEntityTag(dag.checksum);
    const int64_t modified = dag.mtimeNs / 1000000000;
    const std::string lastModified = http::formatHttpDate(modified);
    auto headers = [&](MHD_Response* r) {
      MHD_add_response_header(r, "ETag", etag.c_str());
      MHD_add_response_header(r, "Last-Modified", lastModified.c_str());
      MHD_add_response_header(r, "Cache-Control",
                              "public, no-cache");  // cache, but revalidate: ids can be rebuilt
      MHD_add_response_header(r, "Accept-Ranges", "bytes");
    };
    http::Preconditions conditions;
    // If-None-Match is a list: all its lines, as one (libmicrohttpd's lookup gives the first).
    MHD_get_connection_values(
        c, MHD_HEADER_KIND,
        [](void* cls, MHD_ValueKind, const char* key, const char* value) -> MHD_Result {
          auto& list = static_cast<http::Preconditions*>(cls)->ifNoneMatch;
          if (strcasecmp(key, "If-None-Match") == 0)
            list = (list ? *list + ", " : std::string()) + (value ? value : "");
          return MHD_YES;
        },
        &conditions);
    const auto field = [&](const char* name) {
      const char* value = MHD_lookup_connection_value(c, MHD_HEADER_KIND, name);
      return value ? std::optional<std::string>(value) : std::nullopt;
    };
    conditions.ifModifiedSince = field("If-Modified-Since");
    conditions.range = field("Range");
    conditions.ifRange = field("If-Range");
    const http::Answer answer = http::evaluate(conditions, etag, modified);
    if (answer == http::Answer::NotModified) {
      MHD_Response* r = MHD_create_response_from_buffer(0, nullptr, MHD_RESPMEM_PERSISTENT);
      headers(r);
      return send(c, req, MHD_HTTP_NOT_MODIFIED, r, 0);
    }
    if (answer == http::Answer::Whole) {
      const int fd = ownDescriptor();
      if (fd < 0) return sendError(c, req, MHD_HTTP_SERVICE_UNAVAILABLE, "out of file descriptors");
      MHD_Response* r = MHD_create_response_from_fd64(dag.bytes, fd);
      MHD_add_response_header(r, "Content-Type", "application/octet-stream");
      headers(r);
      return send(c, req, MHD_HTTP_OK, r, dag.bytes);
    }
    std::string why;
    const auto ranges = http::parseRanges(*conditions.range, dag.bytes, why);
    if (!ranges || ranges->empty()) {
      const unsigned status = ranges ? MHD_HTTP_RANGE_NOT_SATISFIABLE : MHD_HTTP_BAD_REQUEST;
      return sendError(
          c, req, status,
          ranges ? "no range lies inside the file (" + std::to_string(dag.bytes) + " bytes)" : why,
          {{"Content-Range", http::unsatisfiedRange(dag.bytes)}});
    }
    if (ranges->size() == 1) {
      const http::ByteRange& b = ranges->front();
      const uint64_t length = b.last - b.first + 1;
      MHD_Response* r = nullptr;
      if (length <= kSmallBody) {
        // A small range goes out from memory: headers and body in one write,
        // where sendfile would take a second system call and packet.
        void* data = std::malloc(size_t(length));
        if (data && ::pread(held, data, size_t(length), off_t(b.first)) == ssize_t(length)) {
          r = MHD_create_response_from_buffer(size_t(length), data, MHD_RESPMEM_MUST_FREE);
        } else {
          std::free(data);
          return sendError(c, req, MHD_HTTP_INTERNAL_SERVER_ERROR, "cannot read the DAG " + dag.id);
        }
      } else {
        const int fd = ownDescriptor();
        if (fd < 0)
          return sendError(c, req, MHD_HTTP_SERVICE_UNAVAILABLE, "out of file descriptors");
        r = MHD_create_response_from_fd_at_offset64(length, fd, b.first);
      }
      MHD_add_response_header(r, "Content-Type", "application/octet-stream");
      MHD_add_response_header(r, "Content-Range", http::contentRange(b, dag.bytes).c_str());
      headers(r);
      return send(c, req, MHD_HTTP_PARTIAL_CONTENT, r, length);
    }
    // Several ranges: multipart/byteranges.
    http::MultipartBody body =
        http::multipartByteranges(*ranges, dag.bytes, "svodag-" + dag.checksum);
    auto* reader = new MultipartReader;
    reader->fd = ownDescriptor();
    if (reader->fd < 0) {
      delete reader;
      return sendError(c, req, MHD_HTTP_SERVICE_UNAVAILABLE, "out of file descriptors");
    }
    reader->body = std::move(body);
    const uint64_t total = reader->body.bytes;
    const std::string type = reader->body.contentType;
    MHD_Response* r =
        MHD_create_response_from_callback(total, 64 * 1024, &readMultipart, reader, &freeMultipart);
    MHD_add_response_header(r, "Content-Type", type.c_str());
    headers(r);
    return send(c, req, MHD_HTTP_PARTIAL_CONTENT, r, total);
  }

  // --- previews ------------------------------------------------------------------

  // Keeps the cache within its limits (any client can ask for new
  // parameters): the oldest pictures go first, never the one just written.
  // Runs under previewMutex, the only writer. Best effort: a folder that
  // cannot be listed is said on stderr, and the picture is still answered
  // (it failed the request, the picture cached); the next preview tries again.
  void prunePreviews(const std::string& dir, const std::string& keep) {
    struct Cached {
      std::filesystem::file_time_type written;
      uint64_t bytes;
      std::string path;
    };
    std::vector<Cached> cached;
    uint64_t total = 0;
    std::vector<std::string> entries;
    try {
      crashPoint("preview-prune");  // tests/serve_attacksvc_test.sh: the listing fails
      entries = folderEntries(dir);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "svodag-serve: the previews in %s are not pruned: %s\n", dir.c_str(),
                   e.what());
      return;
    }
    for (const std::string& path : entries) {
      std::error_code e;
      if (!std::filesystem::is_regular_file(path, e)) continue;
      const uint64_t bytes = std::filesystem::file_size(path, e);
      if (e) continue;
      cached.push_back({std::filesystem::last_write_time(path, e), bytes, path});
      total += bytes;
    }
    std::sort(cached.begin(), cached.end(),
              [](const Cached& a, const Cached& b) { return a.written < b.written; });
    size_t count = cached.size();
    for (const Cached& old : cached) {
      if (count <= size_t(std::max(1, config.maxPreviewFiles)) && total <= config.maxPreviewBytes)
        break;
      if (old.path == keep) continue;
      std::error_code e;
      if (std::filesystem::remove(old.path, e)) --count, total -= old.bytes;
    }
  }

  MHD_Result preview(MHD_Connection* c, Request& req, const DagInfo& dag) {
    int width = 512, height = 512;
    double azimuth = 35, elevation = 20;
    std::string bad;
    struct Args {
      int *width, *height;
      double *azimuth, *elevation;
      std::string* bad;
    } args{&width, &height, &azimuth, &elevation, &bad};
    MHD_get_connection_values(
        c, MHD_GET_ARGUMENT_KIND,
        [](void* cls, MHD_ValueKind, const char* key, const char* value) -> MHD_Result {
          auto* a = static_cast<Args*>(cls);
          const std::string k = key, v = value ? value : "";
          char* end = nullptr;
          const double x = std::strtod(v.c_str(), &end);
          const bool number = !v.empty() && end && *end == 0 && std::isfinite(x);
          if (k == "width" || k == "height") {
            if (!number || x != std::floor(x) || x < 1 || x > 4096)
              *a->bad = k + " must be a whole number 1..4096";
            else
              *(k == "width" ? a->width : a->height) = int(x);
          } else if (k == "azimuth" || k == "elevation") {
            const double limit = k == "azimuth" ? 360 : 90;
            if (!number || x < -limit || x > limit)
              *a->bad = k + " must be a number in -" + std::to_string(int(limit)) + ".." +
                        std::to_string(int(limit));
            else
              *(k == "azimuth" ? a->azimuth : a->elevation) = x;
          } else {
            *a->bad = "unknown parameter " + k;
          }
          return MHD_YES;
        },
        &args);
    if (!bad.empty()) return sendError(c, req, MHD_HTTP_BAD_REQUEST, bad);
    if (int64_t(width) * height > config.maxPreviewPixels)
      return sendError(c, req, MHD_HTTP_BAD_REQUEST,
                       "at most " + std::to_string(config.maxPreviewPixels) + " pixels");
    // Cached per DAG checksum and parameters: a rebuilt DAG gets new pictures.
    char name[160];
    std::snprintf(name, sizeof name, "%s-%dx%d-%g-%g.png", dag.checksum.c_str(), width, height,
                  azimuth, elevation);
    const std::string dir = config.root + "/.svodag-serve/previews";
    const std::string path = dir + "/" + name;
    // Cached? A path that cannot be looked at is the request's error naming it.
    if (!pathExists(path)) {
      // One render at a time, and never on every HTTP thread: a second one
      // is told to come back.
      std::unique_lock lock(previewMutex, std::try_to_lock);
      if (!lock.owns_lock()) {
        return sendError(c, req, MHD_HTTP_SERVICE_UNAVAILABLE,
                         "another preview is being rendered; try again in a second",
                         {{"Retry-After", "1"}});
      }
      if (!pathExists(path)) {
        try {
          createFolder(dir);
          // Rendered by a child on the descriptor the catalogue opened for
          // this request (never the path, which may lead elsewhere by now),
          // which validates it again as it is read.
          crashPoint("preview-render");  // tests change the file here
          const std::string rendering = dir + "/.rendering-" + std::to_string(::getpid()) + ".png";
          const RenderOutcome outcome =
              renderInChild(config, dag, width, height, azimuth, elevation, rendering);
          if (outcome.kind != RenderOutcome::Done) {
            std::error_code ignored;
            std::filesystem::remove(rendering, ignored);
          }
          // Changed in place since the catalogue validated it: its picture
          // must not be cached under the checksum of the bytes it replaced.
          if (outcome.kind == RenderOutcome::Changed)
            return sendError(
                c, req, MHD_HTTP_SERVICE_UNAVAILABLE,
                "the DAG " + dag.id + " changed while its preview was rendered; try again",
                {{"Retry-After", "1"}});
          if (outcome.kind != RenderOutcome::Done)
            return sendError(
                c, req,
                outcome.diskFull ? MHD_HTTP_INSUFFICIENT_STORAGE : MHD_HTTP_INTERNAL_SERVER_ERROR,
                "preview: " + outcome.message);
          std::error_code renamed;
          crashPoint("preview-rename", renamed);  // tests/serve_io_test.sh: a full disk here
          if (!renamed) std::filesystem::rename(rendering, path, renamed);
          if (renamed) {
            std::error_code ignored;
            std::filesystem::remove(rendering, ignored);  // nothing is cached
            throwIoError(rendering, "cannot rename to " + path, renamed);
          }
          previewRays += outcome.rays;
          previewSteps += outcome.steps;
          prunePreviews(dir, path);
        } catch (const std::exception& e) {
          return sendError(c, req, statusOf(e), std::string("preview: ") + e.what());
        }
      }
    }
    const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
    struct stat st;
    if (fd < 0 && errno == ENOENT)  // pruned since it was looked for
      return sendError(c, req, MHD_HTTP_SERVICE_UNAVAILABLE,
                       "the preview was just evicted; try again", {{"Retry-After", "1"}});
    if (fd < 0 || ::fstat(fd, &st) != 0) {
      if (fd >= 0) ::close(fd);
      return sendError(c, req, MHD_HTTP_INTERNAL_SERVER_ERROR,
                       "preview: cannot read the cached picture");
    }
    MHD_Response* r = MHD_create_response_from_fd64(uint64_t(st.st_size), fd);
    MHD_add_response_header(r, "Content-Type", "image/png");
    MHD_add_response_header(r, "ETag", http::strongEntityTag(name).c_str());
    MHD_add_response_header(r, "Cache-Control", "public, max-age=3600");
    return send(c, req, MHD_HTTP_OK, r, uint64_t(st.st_size));
  }

  // --- builds --------------------------------------------------------------------

  // Parameters from a JSON body or from the query string of an upload.
  std::optional<std::string> readParameters(const Json& j, BuildRequest& r) {
    static const char* known[] = {"input",  "depth",  "mode",         "fill",
                                  "format", "colour", "colour_error", "mesh"};
    for (const auto& [k, v] : j.items()) {
      if (std::find_if(std::begin(known), std::end(known), [&](const char* n) { return k == n; }) ==
          std::end(known))
        return "unknown parameter \"" + k + "\"";
    }
    if (j.contains("depth")) {
      if (!j["depth"].is_number_integer() || j["depth"].get<int64_t>() < 3 ||
          j["depth"].get<int64_t>() > 20)
        return std::string("depth must be a whole number 3..20");
      r.depth = j["depth"].get<int>();
    }
    if (j.contains("mode")) {
      const std::string m = j["mode"].is_string() ? j["mode"].get<std::string>() : "";
      if (m != "conservative" && m != "thin" && m != "sample" && m != "exact")
        return std::string("mode must be conservative, thin, sample or exact");
      r.mode = m;
    }
    if (j.contains("fill")) {
      const std::string f = j["fill"].is_string() ? j["fill"].get<std::string>() : "";
      if (f != "surface" && f != "solid") return std::string("fill must be surface or solid");
      r.fill = f;
    }
    if (j.contains("colour")) {
      if (!j["colour"].is_boolean()) return std::string("colour must be true or false");
      r.colour = j["colour"].get<bool>();
      // The build refuses the two together: inside voxels have no surface.
      if (r.colour && r.fill == "solid")
        return std::string(
            "colour is for fill surface (a solid fill's inside voxels have no "
            "surface to take a colour from)");
    }
    if (j.contains("colour_error")) {
      if (!j["colour_error"].is_number_integer() || j["colour_error"].get<int64_t>() < 0 ||
          j["colour_error"].get<int64_t>() > 255)
        return std::string("colour_error must be a whole number 0..255");
      if (!r.colour) return std::string("colour_error is for builds with colour");
      r.colourError = j["colour_error"].get<int>();
    }
    return std::nullopt;
  }

  MHD_Result startBuild(MHD_Connection* c, Request& req) {
    // The upload's file, and its folder unless a job keeps it, go before any
    // answer is sent (an exception on the way, too: a folder was left behind
    // by a 500), the one place that removes them; a removal that fails does
    // not replace the answer (`done` and the next start try again).
    struct UploadUnlessKept {
      Request& req;
      std::string folder;
      bool kept = false;
      ~UploadUnlessKept() {
        std::error_code e;
        if (!req.uploadPath.empty()) std::filesystem::remove(req.uploadPath, e);
        req.uploadPath.clear();
        if (!kept && !folder.empty()) std::filesystem::remove_all(folder, e);
      }
    } uploadFolder{req, {}};
    if (req.tooLarge)
      return sendError(c, req, MHD_HTTP_CONTENT_TOO_LARGE,
                       "the body is larger than " +
                           std::to_string(req.upload ? config.maxUploadBytes : 65536) + " bytes");
    BuildRequest build;
    if (!req.upload) {
      const Json j = Json::parse(req.body, nullptr, false);
      if (j.is_discarded() || !j.is_object())
        return sendError(c, req, MHD_HTTP_BAD_REQUEST, "the body is not a JSON object");
      if (auto bad = readParameters(j, build)) return sendError(c, req, MHD_HTTP_BAD_REQUEST, *bad);
      if (j.contains("format") || j.contains("mesh"))
        return sendError(c, req, MHD_HTTP_BAD_REQUEST,
                         std::string(j.contains("format") ? "format" : "mesh") + " is for uploads");
      if (!j.contains("input") || !j["input"].is_string())
        return sendError(c, req, MHD_HTTP_BAD_REQUEST,
                         "input must be the path of a mesh under --inputs");
      if (config.inputs.empty())
        return sendError(c, req, MHD_HTTP_BAD_REQUEST,
                         "this server builds from uploads only (no --inputs)");
      const std::string input = j["input"];
      if (input.find('\0') != std::string::npos)
        return sendError(c, req, MHD_HTTP_BAD_REQUEST, "NUL in the input path");
      const ResolvedPath resolved = resolveUnder(config.inputs, input);
      if (resolved.path.empty())
        return sendError(c, req, httpStatus(resolved.kind),
                         "input \"" + input + "\": " + resolved.error);
      build.inputPath = resolved.path;
      build.inputName = input;
      build.sideFilesUnder = std::filesystem::absolute(config.inputs).string();
      if (auto shortBy = jobs.diskShortFor(0))
        return sendError(c, req, MHD_HTTP_INSUFFICIENT_STORAGE,
                         "cannot take the build: " + *shortBy);
    } else {
      if (req.writeFailed) {
        if (req.diskShort.empty() && req.writeError)
          return cannotStoreUpload(c, req, req.writeError);
        return sendError(
            c, req, MHD_HTTP_INSUFFICIENT_STORAGE,
            "cannot store the upload: " +
                (!req.diskShort.empty() ? req.diskShort : std::string("a short write")));
      }
      Json j = Json::object();
      std::string bad;
      struct Collect {
        Json* j;
        std::string* bad;
      } collect{&j, &bad};
      MHD_get_connection_values(
          c, MHD_GET_ARGUMENT_KIND,
          [](void* cls, MHD_ValueKind, const char* key, const char* value) -> MHD_Result {
            auto* a = static_cast<Collect*>(cls);
            const std::string k = key, v = value ? value : "";
            if (k == "depth" || k == "colour_error") {
              char* end = nullptr;
              const long x = std::strtol(v.c_str(), &end, 10);
              if (v.empty() || *end != 0)
                *a->bad = k == "depth" ? "depth must be a whole number 3..20"
                                       : "colour_error must be a whole number 0..255";
              else
                (*a->j)[k] = x;
            } else if (k == "colour") {
              if (v != "true" && v != "false")
                *a->bad = "colour must be true or false";
              else
                (*a->j)[k] = v == "true";
            } else {
              (*a->j)[k] = v;
            }
            return MHD_YES;
          },
          &collect);
      if (!bad.empty()) return sendError(c, req, MHD_HTTP_BAD_REQUEST, bad);
      if (j.contains("input"))
        return sendError(c, req, MHD_HTTP_BAD_REQUEST,
                         "input is for builds from --inputs (a JSON body)");
      if (auto problem = readParameters(j, build))
        return sendError(c, req, MHD_HTTP_BAD_REQUEST, *problem);
      const std::string format = j.contains("format") ? j["format"].get<std::string>() : "";
      const bool archive = format == "zip" || format == "tar";
      if (format != "ply" && format != "obj" && format != "stl" && format != "off" &&
          format != "drc" && format != "glb" && !archive)
        return sendError(
            c, req, MHD_HTTP_BAD_REQUEST,
            "format must be ply, obj, stl, off, drc or glb (the upload's mesh format), "
            "or zip or tar (an archive of a mesh and the files it names)");
      if (j.contains("mesh") && !archive)
        return sendError(c, req, MHD_HTTP_BAD_REQUEST,
                         "mesh is for archive uploads (format zip or tar)");
      if (req.received == 0) return sendError(c, req, MHD_HTTP_BAD_REQUEST, "the upload is empty");
      // The upload's own folder: its mesh and the side files an archive brings,
      // all the build may read (--side-files-under), removed with the job.
      const std::string folder = req.uploadPath + ".d";
      if (::mkdir(folder.c_str(), 0700) != 0) return cannotStoreUpload(c, req, errno);
      uploadFolder.folder = folder;           // from here on, gone with any answer but the job's
      std::string mesh = "upload." + format;  // the build reads the format from the extension
      if (archive) {
        try {
          mesh = unpackArchive(
              req.uploadPath, format == "zip" ? ArchiveFormat::Zip : ArchiveFormat::Tar, folder,
              {.maxBytes = config.maxUploadBytes, .roomBytes = jobs.spareBytes()},
              j.contains("mesh") ? std::optional<std::string>(j["mesh"].get<std::string>())
                                 : std::nullopt);
        } catch (const ArchiveRefusal& refusal) {
          return sendError(c, req, unsigned(refusal.status), refusal.message);
        }
        std::error_code e;
        std::filesystem::remove(req.uploadPath, e);  // unpacked: the archive's bytes go now
        req.uploadPath.clear();
      } else {
        if (::rename(req.uploadPath.c_str(), (folder + "/" + mesh).c_str()) != 0)
          return cannotStoreUpload(c, req, errno);
        req.uploadPath.clear();  // moved into the folder
      }
      build.inputPath = folder + "/" + mesh;
      build.inputName = mesh;
      build.uploaded = true;
      build.uploadFolder = folder;
      build.sideFilesUnder = folder;
    }
    std::optional<std::string> submitted;
    try {
      submitted = jobs.submit(build);
    } catch (const Error& e) {
      // The job's record failed: its upload goes with the answer (uploadFolder),
      // whose status says by what (a full disk, a database another process holds).
      const auto* database = dynamic_cast<const JobsDatabaseError*>(&e);
      if (database && e.diskFull())
        return sendError(c, req, MHD_HTTP_INSUFFICIENT_STORAGE,
                         std::string("cannot record the job: the disk is full: ") + e.what());
      // Any other call of the submission that met a full disk (by its errno).
      if (e.diskFull())
        return sendError(c, req, MHD_HTTP_INSUFFICIENT_STORAGE,
                         std::string("cannot take the build: ") + e.what());
      if (database && database->busy())
        return sendError(c, req, MHD_HTTP_SERVICE_UNAVAILABLE,
                         std::string("cannot record the job: another process holds the jobs "
                                     "database; try again later: ") +
                             e.what(),
                         {{"Retry-After", "5"}});
      return sendError(c, req, MHD_HTTP_INTERNAL_SERVER_ERROR,
                       std::string("cannot record the job: ") + e.what());
    }
    if (!submitted) return queueFull(c, req);
    uploadFolder.kept = true;
    const std::string& id = *submitted;
    const std::string location = "/v1/builds/" + id;
    return sendJson(c, req, MHD_HTTP_ACCEPTED,
                    Json{{"id", id}, {"url", location}, {"dag", "/v1/dags/" + id}},
                    {{"Location", location}});
  }

  // An upload's file or folder that cannot be made: its errno says why, and
  // a full disk (or one out of inodes: ENOSPC) is 507. It was 507 with no reason.
  MHD_Result cannotStoreUpload(MHD_Connection* c, Request& req, int err) {
    return sendError(c, req, storageStatus(err),
                     std::string("cannot store the upload: ") + std::strerror(err));
  }

  MHD_Result queueFull(MHD_Connection* c, Request& req) {
    return sendError(c, req, MHD_HTTP_SERVICE_UNAVAILABLE,
                     "too many builds are waiting to run (--max-queued " +
                         std::to_string(jobs.maxQueued()) + "); try again later",
                     {{"Retry-After", "60"}});
  }

  // Called for each piece of a POST body; false: stop reading it.
  void receive(MHD_Connection* c, Request& req, const char* data, size_t size) {
    if (req.tooLarge || req.writeFailed) return;
    req.received += size;
    if (!req.upload) {
      if (req.received > 65536) return void(req.tooLarge = true);
      req.body.append(data, size);
      return;
    }
    if (req.received > config.maxUploadBytes) {
      req.tooLarge = true;
      ::close(req.uploadFd);
      req.uploadFd = -1;
      return;
    }
    // The reserve of the running builds is not the uploads' to take.
    if (auto shortBy = jobs.diskShortFor(size)) {
      req.writeFailed = true;
      req.diskShort = *shortBy;
      ::close(req.uploadFd);
      req.uploadFd = -1;
      return;
    }
    while (size > 0) {
      const ssize_t n = ::write(req.uploadFd, data, size);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        req.writeFailed = true;
        req.writeError = n < 0 ? errno : 0;
        ::close(req.uploadFd);
        req.uploadFd = -1;
        return;
      }
      data += n, size -= size_t(n);
    }
  }

  // --- metrics -------------------------------------------------------------------

  std::string metrics() {
    std::string out;
    out +=
        "# HELP svodag_http_requests_total HTTP requests by route and status.\n# TYPE "
        "svodag_http_requests_total counter\n";
    {
      std::lock_guard lock(metricsMutex);
      for (const auto& [key, count] : requests)
        out += "svodag_http_requests_total{route=\"" + key.first + "\",status=\"" +
               std::to_string(key.second) + "\"} " + std::to_string(count) + "\n";
    }
    out +=
        "# HELP svodag_http_response_bytes_total Body bytes of the responses sent in full.\n# TYPE "
        "svodag_http_response_bytes_total counter\n";
    out += "svodag_http_response_bytes_total " + std::to_string(bytesSent.load()) + "\n";
    out +=
        "# HELP svodag_preview_rays_total Rays the rendered previews traced.\n# TYPE "
        "svodag_preview_rays_total counter\n";
    out += "svodag_preview_rays_total " + std::to_string(previewRays.load()) + "\n";
    out +=
        "# HELP svodag_preview_steps_total Traversal steps of those rays (their cost).\n# TYPE "
        "svodag_preview_steps_total counter\n";
    out += "svodag_preview_steps_total " + std::to_string(previewSteps.load()) + "\n";
    const ValidationCounts validations = catalog.counts();
    size_t waiting = 0;
    {
      std::lock_guard lock(waitersMutex);
      waiting = waiters.size();
    }
    out +=
        "# HELP svodag_validations_started_total Validations of DAG files begun.\n# TYPE "
        "svodag_validations_started_total counter\n";
    out += "svodag_validations_started_total " + std::to_string(validations.started) + "\n";
    out +=
        "# HELP svodag_validations DAG files queued for a validator, and being validated.\n# "
        "TYPE svodag_validations gauge\n";
    out += "svodag_validations{state=\"queued\"} " + std::to_string(validations.queued) + "\n";
    out += "svodag_validations{state=\"running\"} " + std::to_string(validations.running) + "\n";
    out +=
        "# HELP svodag_validation_waiting_requests Requests waiting for a validation's verdict.\n# "
        "TYPE svodag_validation_waiting_requests gauge\n";
    out += "svodag_validation_waiting_requests " + std::to_string(waiting) + "\n";
    out += "# HELP svodag_builds Builds by state.\n# TYPE svodag_builds gauge\n";
    for (const auto& [state, count] : jobs.countsByState())
      out += "svodag_builds{state=\"" + state + "\"} " + std::to_string(count) + "\n";
    const JobRunner::Durations d = jobs.durations();
    out +=
        "# HELP svodag_build_duration_seconds Wall time of the builds this server finished.\n# "
        "TYPE svodag_build_duration_seconds histogram\n";
    for (size_t b = 0; b < d.bounds.size(); ++b) {
      char le[32];
      std::snprintf(le, sizeof le, "%g", d.bounds[b]);
      out += "svodag_build_duration_seconds_bucket{le=\"" + std::string(le) + "\"} " +
             std::to_string(d.counts[b]) + "\n";
    }
    out += "svodag_build_duration_seconds_bucket{le=\"+Inf\"} " + std::to_string(d.counts.back()) +
           "\n";
    char sum[64];
    std::snprintf(sum, sizeof sum, "%.6f", d.sum);
    out += "svodag_build_duration_seconds_sum " + std::string(sum) +
           "\nsvodag_build_duration_seconds_count " + std::to_string(d.count) + "\n";
    return out;
  }

  void completed(Request& req, MHD_RequestTerminationCode how) {
    if (req.status == 0) return;
    std::lock_guard lock(metricsMutex);
    ++requests[{req.route, req.status}];
    if (how == MHD_REQUEST_TERMINATED_COMPLETED_OK) bytesSent += req.bytesPlanned;
  }

  // --- libmicrohttpd's callbacks -------------------------------------------------

  // The connection's record, or null for one the watchdog does not track.
  static Connection* connectionOf(MHD_Connection* c) {
    const MHD_ConnectionInfo* info = MHD_get_connection_info(c, MHD_CONNECTION_INFO_SOCKET_CONTEXT);
    return info ? static_cast<Connection*>(info->socket_context) : nullptr;
  }

  enum class Phase { Headers, Body, Answering };
  // A request's headers are due headerTimeoutSeconds after it may start
  // (the connection opened or the last response ended), its body
  // requestTimeoutSeconds after; once it is in, only the idle timeout holds.
  void enter(Connection* connection, Phase phase) {
    if (!connection) return;
    std::lock_guard lock(connectionsMutex);
    connection->answering = phase == Phase::Answering;
    if (phase == Phase::Headers)
      connection->deadline =
          std::chrono::steady_clock::now() + std::chrono::seconds(config.headerTimeoutSeconds);
    if (phase == Phase::Body)
      connection->deadline +=
          std::chrono::seconds(config.requestTimeoutSeconds - config.headerTimeoutSeconds);
  }

  // Closes the connections whose request is overdue. shutdown(), not
  // close(): libmicrohttpd sees the end of the stream and frees the
  // connection itself (its record leaves the set before the socket closes).
  void watch() {
    std::unique_lock lock(connectionsMutex);
    while (!stopWatchdog.wait_for(lock, std::chrono::milliseconds(200), [&] { return stopping; })) {
      const auto now = std::chrono::steady_clock::now();
      for (Connection* connection : connections)
        if (!connection->answering && connection->deadline < now)
          ::shutdown(connection->fd, SHUT_RDWR);
      lock.unlock();
      // Past their wait for a validation: answered 503 now.
      resumeWaiting([&](const Waiter& w) { return w.until <= now; });
      lock.lock();
    }
  }

  static void notifyConnection(void* cls, MHD_Connection* c, void** socketContext,
                               MHD_ConnectionNotificationCode code) {
    auto* self = static_cast<State*>(cls);
    if (code == MHD_CONNECTION_NOTIFY_STARTED) {
      const MHD_ConnectionInfo* info =
          MHD_get_connection_info(c, MHD_CONNECTION_INFO_CONNECTION_FD);
      if (!info) return;
      auto* connection = new Connection;
      connection->fd = info->connect_fd;
      {
        std::lock_guard lock(self->connectionsMutex);
        self->connections.insert(connection);
      }
      self->enter(connection, Phase::Headers);
      *socketContext = connection;
    } else if (auto* connection = static_cast<Connection*>(*socketContext)) {
      std::lock_guard lock(self->connectionsMutex);
      self->connections.erase(connection);
      delete connection;
      *socketContext = nullptr;
    }
  }

  // The checks libmicrohttpd leaves to the application, before any body
  // byte is read: a refusal here closes the connection (the framing of what
  // follows cannot be trusted).
  std::optional<http::Refusal> refuseMessage(MHD_Connection* c, const char* version) {
    const MHD_ConnectionInfo* size =
        MHD_get_connection_info(c, MHD_CONNECTION_INFO_REQUEST_HEADER_SIZE);
    if (size && size->header_size > config.maxRequestHeaderBytes)
      return http::Refusal{MHD_HTTP_REQUEST_HEADER_FIELDS_TOO_LARGE,
                           "the request line and headers exceed " +
                               std::to_string(config.maxRequestHeaderBytes) + " bytes"};
    http::HeaderList headers;
    // With their sizes: a NUL inside a value must not cut it short here.
    MHD_get_connection_values_n(
        c, MHD_HEADER_KIND,
        [](void* cls, MHD_ValueKind, const char* key, size_t keySize, const char* value,
           size_t valueSize) -> MHD_Result {
          static_cast<http::HeaderList*>(cls)->emplace_back(
              std::string(key, keySize), value ? std::string(value, valueSize) : "");
          return MHD_YES;
        },
        &headers);
    return http::checkFraming(headers, version ? version : "");
  }

  static MHD_Result access(void* cls, MHD_Connection* c, const char* url, const char* method,
                           const char* version, const char* uploadData, size_t* uploadSize,
                           void** context) {
    auto* self = static_cast<State*>(cls);
    auto* req = static_cast<Request*>(*context);
    const std::string m = method;
    const std::string path = url;
    if (!req) {
      req = new Request;
      *context = req;
      self->enter(connectionOf(c), Phase::Body);
      if (auto refusal = self->refuseMessage(c, version))
        return self->sendError(c, *req, refusal->status, refusal->message,
                               {{"Connection", "close"}});
      if (m == "POST" && (path == "/v1/builds" || path == "/v1/builds/")) {
        if (!self->authorized(c)) return self->unauthorized(c, *req);
        // Before the body: a refused build stores no upload. Uploads still
        // arriving count too, or as many as there are connections would.
        if (self->jobs.queued() + size_t(self->uploadsArriving.load()) >=
            size_t(std::max(0, self->jobs.maxQueued())))
          return self->queueFull(c, *req);
        const char* type = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Content-Type");
        req->upload = !(type && http::isMediaType(type, "application/json"));
        // A declared length over the limit is refused before a byte is read.
        if (const char* length =
                MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Content-Length")) {
          const uint64_t limit = req->upload ? self->config.maxUploadBytes : 65536;
          const auto n = http::contentLength(length);
          if (n && *n > limit)
            return self->sendError(c, *req, MHD_HTTP_CONTENT_TOO_LARGE,
                                   "the body is larger than " + std::to_string(limit) + " bytes");
          if (auto shortBy = n && req->upload ? self->jobs.diskShortFor(*n) : std::nullopt)
            return self->sendError(c, *req, MHD_HTTP_INSUFFICIENT_STORAGE,
                                   "cannot store the upload: " + *shortBy);
        }
        if (req->upload) {
          const std::string dir = self->config.root + "/.uploads";
          std::string path = dir + "/upload-XXXXXX";
          const int fd = ::mkostemp(path.data(), O_CLOEXEC);  // not inherited by the builds
          if (fd < 0) return self->cannotStoreUpload(c, *req, errno);
          req->uploadFd = fd;
          ++self->uploadsArriving;
          req->arriving = &self->uploadsArriving;
          req->uploadPath = path;
        }
      }
      return MHD_YES;
    }
    if (req->status != 0) {  // answered already (a refusal before the body): drop the rest
      *uploadSize = 0;
      return MHD_YES;
    }
    if (*uploadSize > 0) {
      self->receive(c, *req, uploadData, *uploadSize);
      *uploadSize = 0;
      // Past the limit (a chunked body declares none): 413 now, not after
      // reading the rest; where libmicrohttpd cannot answer mid-body, its
      // MHD_NO closes the connection.
      if (req->tooLarge) return self->startBuild(c, *req);
      return MHD_YES;
    }
    if (req->uploadFd >= 0) {
      ::close(req->uploadFd);
      req->uploadFd = -1;
    }
    self->enter(connectionOf(c), Phase::Answering);
    try {
      return self->handle(c, url, m, *req);
    } catch (const std::exception& e) {
      return self->sendError(c, *req, statusOf(e), e.what());
    }
  }

  static void done(void* cls, MHD_Connection* c, void** context, MHD_RequestTerminationCode how) {
    auto* self = static_cast<State*>(cls);
    self->enter(connectionOf(c), Phase::Headers);  // the next request's time starts
    auto* req = static_cast<Request*>(*context);
    if (!req) return;
    self->completed(*req, how);
    if (req->answerBeforeStop) {
      std::lock_guard lock(self->waitersMutex);
      --self->stopAnswersDue;
      self->stopAnswered.notify_all();
    }
    if (!req->uploadPath.empty()) {
      std::error_code ignored;
      std::filesystem::remove(req->uploadPath, ignored);  // an upload never handed to a job
    }
    delete req;
    *context = nullptr;
  }
};

Server::Server(ServerConfig config, Catalog& catalog, JobRunner& jobs)
    : state_(std::make_unique<State>(std::move(config), catalog, jobs)) {}

Server::~Server() {
  State& s = *state_;
  s.catalog.onValidated(nullptr);
  {
    // No connection stays suspended (libmicrohttpd cannot stop with one):
    // each is answered 503 now, and the daemon stops once those answers
    // are sent (or a client that does not read them has had kStopAnswerWait).
    std::unique_lock lock(s.waitersMutex);
    s.closing = true;
    for (const State::Waiter& w : s.waiters) {
      w.request->answerBeforeStop = true;
      MHD_resume_connection(w.connection);
    }
    s.stopAnswersDue += s.waiters.size();
    s.waiters.clear();
    s.stopAnswered.wait_for(lock, kStopAnswerWait, [&] { return s.stopAnswersDue == 0; });
  }
  if (s.watchdog.joinable()) {
    {
      std::lock_guard lock(s.connectionsMutex);
      s.stopping = true;
    }
    s.stopWatchdog.notify_all();
    s.watchdog.join();
  }
  if (s.daemon) MHD_stop_daemon(s.daemon);
}

// The listening socket, bound here so that a port in use is an error that
// says so: with SO_REUSEPORT (libmicrohttpd's address reuse) a second server
// would start and the kernel would split the connections between the two.
static int listenOn(const ServerConfig& config) {
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(uint16_t(config.port));
  if (::inet_pton(AF_INET, config.host.c_str(), &address.sin_addr) != 1)
    throw Error(ErrorKind::Usage, "--host " + config.host + ": not an IPv4 address");
  const std::string where = config.host + ":" + std::to_string(config.port);
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0)
    throw Error(ErrorKind::Io, "cannot open a socket: " + std::string(std::strerror(errno)), errno);
  const int one = 1;
  // SO_REUSEADDR lets a restarted server bind past its old connections in
  // TIME_WAIT; on Linux it never lets two servers listen on one port.
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (config.reusePort && ::setsockopt(fd, SOL_SOCKET, SO_REUSEPORT, &one, sizeof one) != 0) {
    const int e = errno;
    ::close(fd);
    throw Error(ErrorKind::Io, "--reuse-port: " + std::string(std::strerror(e)), e);
  }
  if (::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0 ||
      ::listen(fd, SOMAXCONN) != 0) {
    const int e = errno;
    ::close(fd);
    if (e == EADDRINUSE)
      throw Error(ErrorKind::Io,
                  "cannot listen on " + where +
                      ": address in use (another server listens there; --reuse-port "
                      "shares the port on purpose)",
                  e);
    throw Error(ErrorKind::Io, "cannot listen on " + where + ": " + std::strerror(e), e);
  }
  return fd;
}

void Server::start() {
  State& s = *state_;
  const int fd = listenOn(s.config);
  s.daemon = MHD_start_daemon(
      MHD_USE_EPOLL_INTERNAL_THREAD | MHD_USE_ERROR_LOG | MHD_USE_TURBO | MHD_ALLOW_SUSPEND_RESUME,
      0, nullptr, nullptr, &State::access, &s, MHD_OPTION_LISTEN_SOCKET, fd,
      MHD_OPTION_THREAD_POOL_SIZE, unsigned(std::max(1, s.config.threads)),
      MHD_OPTION_CONNECTION_LIMIT, unsigned(s.config.maxConnections),
      MHD_OPTION_PER_IP_CONNECTION_LIMIT, unsigned(std::max(1, s.config.maxConnectionsPerIp)),
      MHD_OPTION_CONNECTION_TIMEOUT, unsigned(s.config.timeoutSeconds),
      // Room for the request's headers and the response's; past the limit
      // refuseMessage says 431, far past it libmicrohttpd does.
      MHD_OPTION_CONNECTION_MEMORY_LIMIT, size_t(2 * s.config.maxRequestHeaderBytes + 16384),
      MHD_OPTION_NOTIFY_COMPLETED, &State::done, &s, MHD_OPTION_NOTIFY_CONNECTION,
      &State::notifyConnection, &s, MHD_OPTION_UNESCAPE_CALLBACK, &unescape, nullptr,
      MHD_OPTION_END);
  if (!s.daemon) {
    ::close(fd);
    throw Error(ErrorKind::Io,
                "cannot serve on " + s.config.host + ":" + std::to_string(s.config.port));
  }
  const MHD_DaemonInfo* info = MHD_get_daemon_info(s.daemon, MHD_DAEMON_INFO_BIND_PORT);
  s.port = info ? int(info->port) : s.config.port;
  s.watchdog = std::thread([&s] { s.watch(); });
  // A validation's end answers the requests waiting for it.
  s.catalog.onValidated([&s](const std::string& id) {
    s.resumeWaiting([&](const State::Waiter& w) { return w.id == id; });
  });
}

int Server::port() const { return state_->port; }

}  // namespace svodag::service
