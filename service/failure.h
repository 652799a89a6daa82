#pragma once
// Why the service could not give what a request named, as a kind apart from
// its words: the catalogue and the path checks report a kind, and the server
// maps each kind to its status code in one place (httpStatus), so a reworded
// message never changes a status.
#include <string>

namespace svodag::service {

enum class FailureKind {
  NotFound,     // well-formed, but names nothing: 404
  BadName,      // not a name the service accepts (service/paths.h): 400
  InvalidFile,  // the file is there and fails validation: 500
  Unavailable,  // not the file's fault (out of descriptors, memory): 500
  Validating,   // a new or changed file not yet validated: 503, ask again later
};

struct Failure {
  FailureKind kind = FailureKind::NotFound;
  std::string message;  // names the file and why, for the client
};

// The HTTP status code of each kind: the only place that decides it.
unsigned httpStatus(FailureKind kind);

// What a client is told when the DAG `id` cannot be given (every route that
// names a DAG says it in these words).
std::string dagFailureMessage(const std::string& id, const Failure& failure);

// The status of a failed system call, by its errno: 507 (Insufficient
// Storage) for a full disk or one out of inodes or quota (isDiskFull), 500
// for anything else. The only place that decides it.
unsigned storageStatus(int err);

}  // namespace svodag::service
