#pragma once
// One error type for the whole library. Library code never exits the process;
// it throws svodag::Error with a message that names the file and the place,
// and the command line maps the kind to a documented exit code.
#include <cerrno>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>

namespace svodag {

// The errno of a disk (or a user's quota) with no room: ENOSPC or EDQUOT.
inline bool isDiskFull(int err) { return err == ENOSPC || err == EDQUOT; }

enum class ErrorKind {
  Usage = 2,      // bad command line or parameters
  Input = 3,      // a malformed mesh or volume given as input
  Format = 4,     // a .svdag file that fails validation
  Io = 5,         // reading or writing the disk failed
  Limit = 7,      // a build exceeded a limit set for it (--max-voxels, --max-disk)
  Cancelled = 8,  // SIGINT or SIGTERM stopped a build at its next check (core/interrupter.h)
  Busy = 9,       // another process holds the lock (a work directory): try again when it ends
  Internal = 70   // a broken invariant: a bug in svodag
};

class Error : public std::runtime_error {
 public:
  // `systemError`: the errno of the failed system call behind it (0: none), so
  // that a full disk is told by its cause, never by the message's words (a
  // file's name, a translated strerror). A rethrow that adds words keeps it.
  Error(ErrorKind kind, const std::string& message, int systemError = 0)
      : std::runtime_error(message), kind_(kind), systemError_(systemError) {}
  ErrorKind kind() const { return kind_; }
  int systemError() const { return systemError_; }
  // The disk (or the user's quota) had no room.
  bool diskFull() const { return isDiskFull(systemError_); }

 private:
  ErrorKind kind_;
  int systemError_;
};

// The errno an error code stands for (0 when it is of another category).
int systemErrorOf(const std::error_code& error);

// Error(Io) "WHERE: ACTION: <strerror(err)>", followed by " (WHEN_DISK_FULL)"
// when err is ENOSPC, with err kept (Error::systemError). Every throw for a
// failed system call, std::filesystem's error codes included, goes through it.
[[noreturn]] void throwIoError(const std::string& where, const std::string& action, int err,
                               std::string_view whenDiskFull = "the disk is full");
[[noreturn]] void throwIoError(const std::string& where, const std::string& action,
                               const std::error_code& error,
                               std::string_view whenDiskFull = "the disk is full");

// The CLI's last stderr line for a failure whose cause a program can act on
// (docs/cli.md): "svodag: failure-kind: disk-full". svodag-serve reads it,
// never the message's text, to tell a full disk (docs/robustness.md).
inline constexpr std::string_view kFailureKindPrefix = "svodag: failure-kind: ";
inline constexpr std::string_view kFailureKindDiskFull = "disk-full";

}  // namespace svodag
