#include "core/error.h"

#include <cstring>

namespace svodag {

int systemErrorOf(const std::error_code& error) {
  const bool posix =
      error.category() == std::system_category() || error.category() == std::generic_category();
  return posix ? error.value() : 0;
}

void throwIoError(const std::string& where, const std::string& action, int err,
                  std::string_view whenDiskFull) {
  std::string message = where + ": " + action + ": " + std::strerror(err);
  if (err == ENOSPC && !whenDiskFull.empty()) message += " (" + std::string(whenDiskFull) + ")";
  throw Error(ErrorKind::Io, message, err);
}

void throwIoError(const std::string& where, const std::string& action, const std::error_code& error,
                  std::string_view whenDiskFull) {
  const int err = systemErrorOf(error);
  if (err != 0) throwIoError(where, action, err, whenDiskFull);
  throw Error(ErrorKind::Io, where + ": " + action + ": " + error.message());
}

}  // namespace svodag
