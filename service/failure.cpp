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
  }
  return 500;
}

unsigned storageStatus(int err) { return isDiskFull(err) ? 507 : 500; }

}  // namespace svodag::service
