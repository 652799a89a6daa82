#pragma once
// An I/O failure (exit 5) that knows the errno of the system call behind it,
// so that a full disk is told by its cause, never by its message's words (a
// file's name, a translated strerror).
#include <cerrno>
#include <string>
#include <string_view>

#include "core/error.h"

namespace svodag {

class IoError : public Error {
 public:
  // `systemError`: the errno of the failed call (ENOSPC for a stage refused
  // for want of free space: the write it prevents would fail so).
  IoError(const std::string& message, int systemError)
      : Error(ErrorKind::Io, message), systemError_(systemError) {}
  int systemError() const { return systemError_; }

 private:
  int systemError_;
};

// The disk (or the user's quota) had no room: an IoError of ENOSPC or EDQUOT.
inline bool diskFull(const Error& e) {
  const auto* io = dynamic_cast<const IoError*>(&e);
  return io && (io->systemError() == ENOSPC || io->systemError() == EDQUOT);
}

// The CLI's last stderr line for a failure whose cause a program can act on
// (docs/cli.md): "svodag: failure-kind: disk-full". svodag-serve reads it,
// never the message's text, to tell a full disk (docs/robustness.md).
inline constexpr std::string_view kFailureKindPrefix = "svodag: failure-kind: ";
inline constexpr std::string_view kFailureKindDiskFull = "disk-full";

}  // namespace svodag
