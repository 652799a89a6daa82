#include "service/failure.h"

#include "core/error.h"

namespace svodag::service {

unsigned httpStatus(FailureKind kind) {
  switch (kind) {
    case FailureKind::NotFound:
      return 404;
    case FailureKind::BadName:
      return 400;
    case FailureKind::InvalidFile:
      return 500;
    case FailureKind::Unavailable:
      return 500;  // as before the kinds: the API keeps its codes
    case FailureKind::Validating:
      return 503;
  }
  return 500;
}

std::string dagFailureMessage(const std::string& id, const Failure& failure) {
  switch (failure.kind) {
    case FailureKind::NotFound:
      return "no DAG " + id;
    case FailureKind::Validating:
      return "the DAG " + id + " is being validated; ask again in a moment";
    default:
      return "the DAG " + id + " is not valid: " + failure.message;
  }
}

unsigned storageStatus(int err) { return isDiskFull(err) ? 507 : 500; }

}  // namespace svodag::service
