// svodag-serve --root DIR [--inputs DIR] [--port P] [--token-file F] ...
// Serves the DAGs under --root and builds new ones (docs/serving.md,
// docs/openapi.yaml). Prints "svodag-serve: listening on http://HOST:PORT"
// on stdout once it accepts connections; stops on SIGINT or SIGTERM (builds
// running then resume when it starts again).
#include <signal.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "apps/commands.h"
#include "core/error.h"
#include "pipeline/build.h"  // parseByteSize: the sizes svodag build takes
#include "service/catalog.h"
#include "service/jobs.h"
#include "service/server.h"

namespace {

std::string readToken(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw svodag::Error(svodag::ErrorKind::Io, path + ": cannot read the token file");
  std::stringstream text;
  text << in.rdbuf();
  std::string token = text.str();
  token.erase(token.find_last_not_of(" \t\r\n") + 1);
  token.erase(0, token.find_first_not_of(" \t\r\n"));
  if (token.empty())
    throw svodag::Error(svodag::ErrorKind::Usage, path + ": the token file is empty");
  if (token.find_first_of(" \t\r\n") != std::string::npos)
    throw svodag::Error(svodag::ErrorKind::Usage, path + ": the token has white space in it");
  return token;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"svodag-serve: serves .svdag files over HTTP and builds new ones"};
  svodag::service::ServerConfig server;
  svodag::service::RunnerConfig runner;
  std::string tokenFile, maxUpload = "1G", previewMemory = "2G", diskReserve;
  app.add_option("--root", server.root,
                 "the DAGs (ROOT/ID.svdag); jobs, uploads and work directories live in it too")
      ->required();
  app.add_option("--inputs", server.inputs,
                 "meshes that POST /v1/builds may name (paths relative to this folder)");
  app.add_option("--host", server.host, "IPv4 address to listen on (default 127.0.0.1)");
  app.add_option("--port", server.port, "port (default 8080; 0: any free port)");
  app.add_option("--token-file", tokenFile,
                 "a file holding the bearer token that POST and DELETE need");
  app.add_option("--max-builds", runner.maxRunning, "builds at once, the rest queue (default 1)");
  app.add_option("--max-queued", runner.maxQueued,
                 "builds that may wait to run; past them a build is refused 503 (default 64)");
  app.add_option("--build-threads", runner.threadsPerBuild,
                 "--threads of each build (default: one per core)");
  app.add_option("--build-memory", runner.memoryPerBuild,
                 "--memory of each build (default: the build's own)");
  app.add_option("--build-time-limit", runner.timeLimitSeconds,
                 "seconds one build may run before it is killed and its job fails (default " +
                     std::to_string(svodag::service::RunnerConfig::kDefaultBuildTimeLimitSeconds) +
                     "; 0: no limit)")
      ->check(CLI::NonNegativeNumber);
  std::string buildMaxDisk;
  app.add_option("--build-max-voxels", runner.maxVoxelsPerBuild,
                 "--max-voxels of each build: past it the job fails (default " +
                     std::to_string(svodag::service::RunnerConfig::kDefaultBuildMaxVoxels) +
                     "; 0: no limit)");
  app.add_option("--build-max-disk", buildMaxDisk,
                 "--max-disk of each build's work directory, e.g. 20G (default 64G; 0: no limit)");
  app.add_option("--max-upload", maxUpload, "largest mesh upload (default 1G)");
  app.add_option("--disk-reserve", diskReserve,
                 "free space of the root kept for the running builds, e.g. 5G: uploads and new "
                 "builds that would take it are refused 507 (default 1G; 0: none)");
  app.add_option("--max-connections", server.maxConnections, "connections at once (default 1024)");
  app.add_option("--timeout", server.timeoutSeconds,
                 "seconds a connection may stay idle (default 30)");
  app.add_option("--max-connections-per-ip", server.maxConnectionsPerIp,
                 "connections at once from one client address (default 32)");
  app.add_option("--header-timeout", server.headerTimeoutSeconds,
                 "seconds a request's line and headers may take to arrive, from the connection's "
                 "opening or the last response (default 10)");
  app.add_option("--request-timeout", server.requestTimeoutSeconds,
                 "seconds a request's headers and body may take to arrive (default 300)");
  app.add_flag("--reuse-port", server.reusePort,
               "share the port with other servers (SO_REUSEPORT: the kernel splits the "
               "connections); without it a port in use is an error");
  app.add_option("--threads", server.threads, "HTTP threads (default 2)");
  int validationThreads = 1;
  app.add_option("--validation-threads", validationThreads,
                 "threads that validate new and changed DAG files, apart from the HTTP threads "
                 "(default 1)")
      ->check(CLI::PositiveNumber);
  app.add_option("--validation-wait", server.validationWaitSeconds,
                 "seconds a request for a DAG being validated waits for the verdict before it is "
                 "answered 503 with Retry-After; no HTTP thread is held meanwhile (default 10; 0: "
                 "answered at once)")
      ->check(CLI::NonNegativeNumber);
  app.add_option(
      "--max-previews", server.maxPreviewFiles,
      "preview pictures kept on disk, the oldest evicted first (default 256, and at most 256 MB)");
  app.add_option("--preview-time-limit", server.previewTimeLimitSeconds,
                 "seconds one preview's renderer may run before it is killed and the preview fails "
                 "500 (default " +
                     std::to_string(server.previewTimeLimitSeconds) + "; 0: no limit)")
      ->check(CLI::NonNegativeNumber);
  app.add_option(
      "--preview-memory", previewMemory,
      "address space one preview's renderer may take beyond the DAG's bytes (default 2G)");
  app.add_option(
      "--svodag-render", server.renderBinary,
      "the svodag-render binary that renders previews (default: the one beside svodag-serve)");
  app.add_option("--web", server.webDirectory,
                 "the browser viewer's files (default: " SVODAG_DATADIR
                 "/svodag/web beside the folder of svodag-serve; "
                 "without them GET / and /view/{id} answer 404)");
  app.add_option("--svodag", runner.svodagBinary,
                 "the svodag binary that builds (default: the one beside svodag-serve)");
  CLI11_PARSE(app, argc, argv);
  try {
    std::error_code error;
    server.root = std::filesystem::canonical(server.root, error).string();
    if (error || !std::filesystem::is_directory(server.root, error))
      throw svodag::Error(svodag::ErrorKind::Usage, "--root: not a directory");
    if (!server.inputs.empty()) {
      server.inputs = std::filesystem::canonical(server.inputs, error).string();
      if (error || !std::filesystem::is_directory(server.inputs, error))
        throw svodag::Error(svodag::ErrorKind::Usage, "--inputs: not a directory");
    }
    if (!tokenFile.empty()) server.token = readToken(tokenFile);
    server.maxUploadBytes = svodag::parseByteSize(maxUpload, "--max-upload");
    if (!buildMaxDisk.empty())
      runner.maxDiskPerBuild =
          buildMaxDisk == "0" ? 0 : svodag::parseByteSize(buildMaxDisk, "--build-max-disk");
    server.previewMemoryBytes = svodag::parseByteSize(previewMemory, "--preview-memory");
    if (!diskReserve.empty())
      runner.diskReserveBytes =
          diskReserve == "0" ? 0 : svodag::parseByteSize(diskReserve, "--disk-reserve");
    if (server.headerTimeoutSeconds < 1 ||
        server.requestTimeoutSeconds < server.headerTimeoutSeconds)
      throw svodag::Error(
          svodag::ErrorKind::Usage,
          "--header-timeout must be at least 1 and --request-timeout at least --header-timeout");
    runner.root = server.root;
    if (runner.svodagBinary.empty()) runner.svodagBinary = svodag::siblingExecutable("svodag");
    if (::access(runner.svodagBinary.c_str(), X_OK) != 0)
      throw svodag::Error(svodag::ErrorKind::Usage,
                          runner.svodagBinary + ": cannot run it (give --svodag)");
    if (server.webDirectory.empty()) {
      // Installed: PREFIX/bin/svodag-serve and PREFIX/share/svodag/web; the build tree mirrors it.
      const std::filesystem::path web =
          std::filesystem::path(svodag::siblingExecutable("svodag-serve"))
              .parent_path()
              .parent_path() /
          SVODAG_DATADIR / "svodag" / "web";
      if (std::filesystem::is_directory(web, error)) server.webDirectory = web.string();
    }
    if (server.renderBinary.empty())
      server.renderBinary = svodag::siblingExecutable("svodag-render");
    if (::access(server.renderBinary.c_str(), X_OK) != 0)
      throw svodag::Error(svodag::ErrorKind::Usage,
                          server.renderBinary + ": cannot run it (give --svodag-render)");

    // Signals are taken by sigwait below, not by a handler.
    sigset_t stop;
    sigemptyset(&stop);
    sigaddset(&stop, SIGINT);
    sigaddset(&stop, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &stop, nullptr);
    ::signal(SIGPIPE, SIG_IGN);

    svodag::service::Catalog catalog(server.root, validationThreads);
    svodag::service::JobRunner jobs(runner);
    svodag::service::Server http(server, catalog, jobs);
    http.start();
    jobs.start();
    std::printf("svodag-serve: listening on http://%s:%d\n", server.host.c_str(), http.port());
    std::fflush(stdout);
    // The DAGs already in the root, validated in the background from now:
    // the first requests for them wait less, or not at all.
    catalog.list();
    int signal = 0;
    sigwait(&stop, &signal);
    std::fprintf(stderr,
                 "svodag-serve: stopping (signal %d); running builds resume at the next start\n",
                 signal);
    jobs.stop();  // first: a build must not end "failed" while the server winds down
    return 0;
  } catch (const svodag::Error& e) {
    std::fprintf(stderr, "svodag-serve: %s\n", e.what());
    return static_cast<int>(e.kind());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "svodag-serve: %s\n", e.what());
    return 70;
  }
}
