#pragma once
// One error type for the whole library. Library code never exits the process;
// it throws svodag::Error with a message that names the file and the place,
// and the command line maps the kind to a documented exit code.
#include <stdexcept>
#include <string>

namespace svodag {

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
  Error(ErrorKind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  ErrorKind kind() const { return kind_; }

 private:
  ErrorKind kind_;
};

}  // namespace svodag
