#pragma once
// Names that come in over HTTP, checked before they touch the file system:
// DAG and job ids, and mesh paths relative to --inputs. Nothing here trusts
// the caller: `..`, absolute paths, NUL bytes, over-long names and symlinks
// that lead out of the root are refused.
#include <optional>
#include <string>
#include <string_view>

#include "service/failure.h"

namespace svodag::service {

// Opens `name` (one component) in the directory `dirFd` with `flags`, never
// following a symlink and never leaving the directory: openat2 with
// RESOLVE_BENEATH | RESOLVE_NO_SYMLINKS, or openat with O_NOFOLLOW on
// kernels without openat2. O_CLOEXEC is added. -1 with errno on failure.
int openBeneath(int dirFd, const std::string& name, int flags);

// An id is 1..128 of [A-Za-z0-9_.-], not starting with '.', so it can name
// a file in one directory and never a hidden or temporary one.
bool isValidId(std::string_view id);

struct ResolvedPath {
  std::string path;   // absolute, symlinks resolved, inside the root
  std::string error;  // why not, when path is empty
  FailureKind kind = FailureKind::BadName;  // NotFound: well-formed, but names nothing inside the root
};

// `relative` under `root`: at most 1024 bytes, components of at most 255
// bytes, no empty, "." or ".." component, not absolute, no NUL or control
// characters; then resolved (realpath) and required to be a regular file
// whose real path lies inside the root's real path.
ResolvedPath resolveUnder(const std::string& root, std::string_view relative);

// `text` with `folder` and the slash after it taken out wherever they occur,
// so a message shown to a client names files relative to the folder it knows
// (the root, the inputs), never the server's own absolute paths.
std::string relativeTo(std::string text, const std::string& folder);

}  // namespace svodag::service
