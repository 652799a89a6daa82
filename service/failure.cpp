#include "service/failure.h"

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

}  // namespace svodag::service
