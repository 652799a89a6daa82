#pragma once
// The browser viewer's files, served by svodag-serve: GET / (the DAGs with
// their previews), GET /view/{id} (one DAG, streamed root level first and
// traced in WebGL2) and GET /web/{name} (the scripts and shaders those pages
// load). The files are installed with svodag-serve (share/svodag/web) and
// read per request beneath the folder's descriptor, following no symlink;
// names are one component of [a-z0-9_.-] with a known extension, so no path
// can leave the folder. No libmicrohttpd here: server.cpp sends the reply.
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "service/failure.h"

namespace svodag::service {

class Catalog;

// What the viewer answers: a file, or a failure whose kind gives the status
// (service/failure.h) and whose message names no server path.
struct ViewerReply {
  std::optional<Failure> failure;
  std::string contentType;
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
};

class ViewerFiles {
 public:
  // `directory` "": no viewer (its routes answer 404 and say so). Throws
  // svodag::Error when a directory is named but cannot be opened.
  explicit ViewerFiles(const std::string& directory);
  ~ViewerFiles();
  ViewerFiles(const ViewerFiles&) = delete;
  ViewerFiles& operator=(const ViewerFiles&) = delete;

  // The route template of `url` for /metrics ("/", "/view/{id}",
  // "/web/{name}"), or nullopt when the url is none of the viewer's.
  static std::optional<std::string> routeOf(const std::string& url);
  // The answer to GET (or HEAD) of a url routeOf() knows.
  ViewerReply answer(const std::string& url, Catalog& catalog) const;

 private:
  ViewerReply file(const std::string& name) const;
  int directoryFd_ = -1;
};

}  // namespace svodag::service
