#pragma once
// An uploaded archive (zip, or tar, plain or gzipped) of a mesh and its side
// files, unpacked by libarchive into the job's own upload folder with every
// member checked first: a relative name in UTF-8 (read as UTF-8 whatever
// the locale) of at most kMaxNameBytes bytes, kMaxDepth components and none
// `..` or empty; a regular file or a folder
// (no symlink, hardlink, device or FIFO); at most kMaxMembers members, whose
// unpacked bytes together stay within the upload limit (a member that
// inflates past it stops there, not after). svodag-free: the build then reads
// the folder under --side-files-under.
#include <cstdint>
#include <optional>
#include <string>

namespace svodag::service {

enum class ArchiveFormat { Zip, Tar };

struct ArchiveLimits {
  uint64_t maxBytes = 0;  // unpacked, all members together (--max-upload)
  // What the disk may take before the running builds' reserve (--disk-reserve):
  // members past it are refused 507.
  uint64_t roomBytes = UINT64_MAX;
  static constexpr uint64_t kMaxMembers = 1000;
  static constexpr size_t kMaxNameBytes = 1024;
  static constexpr int kMaxDepth = 16;
  // A tar member's own records (its header, pax and long-name records) as
  // they inflate: a gzipped pax record of 1 MB costs 1 KB of upload, so
  // 1000 of them were 1 GB to inflate and parse for one upload.
  static constexpr uint64_t kMaxRecordBytes = 65536;
  // A zip's central directory, which libarchive reads whole, about 150 bytes
  // of memory an entry, before the first member: room for kMaxMembers
  // entries of the longest names and 1 KiB of extra fields each.
  static constexpr uint64_t kMaxDirectoryBytes = 2 << 20;
};

// What went wrong, as the client is answered: 400 (a member refused, no mesh
// or several), 413 (past maxBytes) or 507 (past roomBytes, or a full disk);
// the message names the member.
struct ArchiveRefusal {
  int status = 400;
  std::string message;
};

// Unpacks `archive` into `folder` (existing, empty) and returns the member
// name of the mesh: `mesh` when given (it must be a member that is a regular
// file), else the one member whose name ends in a mesh extension (.obj .ply
// .stl .off .drc .glb .gltf, any case); none or several are refused, the
// several named. Throws ArchiveRefusal; what was unpacked stays in `folder`
// for the caller to remove.
std::string unpackArchive(const std::string& archive, ArchiveFormat format,
                          const std::string& folder, const ArchiveLimits& limits,
                          const std::optional<std::string>& mesh);

}  // namespace svodag::service
