#pragma once
// svodag-serve's HTTP side (libmicrohttpd: epoll, a small thread pool,
// sendfile for file bodies, its connection limit and inactivity timeout).
// The routes are in docs/openapi.yaml; the server follows it.
#include <cstdint>
#include <memory>
#include <string>

namespace svodag::service {

class Catalog;
class JobRunner;

// svodag-render preview's exit status when the DAG's checksum is no longer
// the one the catalogue validated (the file was rewritten in place): 503.
constexpr int kPreviewChangedExit = 75;

struct ServerConfig {
  std::string root;    // the DAGs: ROOT/ID.svdag
  std::string inputs;  // meshes a build may name; "" : builds from uploads only
  std::string host = "127.0.0.1";
  int port = 8080;    // 0: any free port (Server::port() says which)
  std::string token;  // bearer token for POST and DELETE; "" : none needed
  uint64_t maxUploadBytes = uint64_t{1} << 30;
  bool reusePort = false;  // share the port with other processes (SO_REUSEPORT)
  int maxConnections = 1024;
  int maxConnectionsPerIp = 32;
  int timeoutSeconds = 30;  // a connection idle this long is closed
  // A request's line and headers must arrive within headerTimeoutSeconds,
  // its body too within requestTimeoutSeconds, counted from the connection's
  // opening or the previous response's end: a client that trickles bytes
  // holds a connection for seconds.
  int headerTimeoutSeconds = 10;
  int requestTimeoutSeconds = 300;
  size_t maxRequestHeaderBytes = 16384;  // request line and headers; more: 431
  int threads = 2;
  // A request for a DAG being validated (new or changed) waits this long
  // for the verdict, its connection suspended (no HTTP thread held), then
  // is answered 503 with Retry-After. 0: answered at once.
  int validationWaitSeconds = 10;
  int maxPreviewPixels = 2048 * 2048;
  // Cached previews kept on disk (ROOT/.svodag-serve/previews); past either
  // limit the least recently written go first.
  int maxPreviewFiles = 256;
  uint64_t maxPreviewBytes = uint64_t{256} << 20;
  // Previews are rendered by this executable (svodag-render preview) in a
  // child process, killed past the time limit (0: none) and bounded to the
  // DAG's bytes plus previewMemoryBytes of address space (RLIMIT_AS).
  std::string renderBinary;
  int previewTimeLimitSeconds = 60;
  uint64_t previewMemoryBytes = uint64_t{2} << 30;
  // The browser viewer's files (service/viewer.h); "" : no viewer.
  std::string webDirectory;
};

class Server {
 public:
  Server(ServerConfig config, Catalog& catalog, JobRunner& jobs);
  ~Server();
  void start();  // throws svodag::Error when the port cannot be bound (in use: says so)
  int port() const;

  struct State;

 private:
  std::unique_ptr<State> state_;
};

}  // namespace svodag::service
