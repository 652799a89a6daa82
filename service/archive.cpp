#include "service/archive.h"

#include <archive.h>
#include <archive_entry.h>
#include <fcntl.h>
#include <locale.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <memory>
#include <optional>
#include <set>
#include <string_view>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/little_endian.h"
#include "service/failure.h"

namespace svodag::service {

namespace {

[[noreturn]] void refuse(int status, const std::string& message) {
  throw ArchiveRefusal{status, message};
}

// The name a client sees: control bytes shown as '?', cut at 200 bytes.
std::string shown(std::string_view name) {
  std::string out(name.substr(0, 200));
  for (char& c : out)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = '?';
  return out + (name.size() > 200 ? "..." : "");
}

// Whether `name` can go into the job's JSON record as it is (its build
// reads the file by that name): the rule is the JSON library's own.
bool isUtf8(const std::string& name) {
  try {
    (void)nlohmann::json(name).dump();
    return true;
  } catch (const nlohmann::json::type_error&) {
    return false;
  }
}

// The components of a member's name, checked; a trailing '/' (a folder) is dropped.
std::vector<std::string> componentsOf(const std::string& name) {
  const std::string at = "archive member \"" + shown(name) + "\": ";
  if (name.empty()) refuse(400, "archive member with an empty name");
  if (!isUtf8(name)) refuse(400, at + "a name that is not UTF-8");
  if (name.size() > ArchiveLimits::kMaxNameBytes)
    refuse(400,
           at + "a name longer than " + std::to_string(ArchiveLimits::kMaxNameBytes) + " bytes");
  if (name[0] == '/') refuse(400, at + "an absolute name");
  std::vector<std::string> parts;
  size_t start = 0;
  for (;;) {
    const size_t slash = name.find('/', start);
    const std::string part = name.substr(start, slash - start);
    const bool last = slash == std::string::npos;
    if (part == "..") refuse(400, at + "a name with ..");
    if (part.empty() && !last)  // a trailing slash ends a folder's name
      refuse(400, at + "a name with an empty component");
    if (part != "." && !part.empty()) parts.push_back(part);
    if (last) break;
    start = slash + 1;
  }
  for (const std::string& part : parts)
    for (char c : part)
      if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f || c == '\\')
        refuse(400, at + "a name with a control byte or a backslash");
  if (parts.size() > size_t(ArchiveLimits::kMaxDepth))
    refuse(400, at + "more than " + std::to_string(ArchiveLimits::kMaxDepth) + " folders deep");
  return parts;
}

bool isMeshName(std::string name) {
  std::transform(name.begin(), name.end(), name.begin(),
                 [](unsigned char c) { return char(std::tolower(c)); });
  for (const char* ext : {".obj", ".ply", ".stl", ".off", ".drc", ".glb", ".gltf"})
    if (name.size() > std::strlen(ext) && name.ends_with(ext)) return true;
  return false;
}

// libarchive converts UTF-8 names (a zip's flag 11, a pax path) to the
// thread's locale; the server's is "C", where every non-ASCII name failed
// to convert and the archive was refused as malformed.
class Utf8NamesHere {
 public:
  Utf8NamesHere() : utf8_(::newlocale(LC_CTYPE_MASK, "C.UTF-8", locale_t(0))) {
    if (utf8_) previous_ = ::uselocale(utf8_);
  }
  ~Utf8NamesHere() {
    if (!utf8_) return;
    ::uselocale(previous_);
    ::freelocale(utf8_);
  }
  Utf8NamesHere(const Utf8NamesHere&) = delete;
  Utf8NamesHere& operator=(const Utf8NamesHere&) = delete;

 private:
  locale_t utf8_;
  locale_t previous_ = LC_GLOBAL_LOCALE;
};

// The bytes of a zip's central directory as libarchive walks them: from the
// end-of-directory record (the last one in the file's last 64 KiB + 22 bytes
// whose directory fits before it, as libarchive finds it) back by its size,
// or by the zip64 record's where a locator names one; none: no such record,
// which every whole zip ends with (libarchive's streaming reader unpacked a
// zip cut inside its directory).
std::optional<uint64_t> zipDirectoryBytes(int fd) {
  struct stat st {};
  if (::fstat(fd, &st) != 0 || st.st_size < 22) return std::nullopt;
  const uint64_t size = uint64_t(st.st_size);
  const uint64_t tailStart = size > 65557 ? size - 65557 : 0;
  std::vector<unsigned char> tail(size - tailStart);
  if (::pread(fd, tail.data(), tail.size(), off_t(tailStart)) != ssize_t(tail.size()))
    return std::nullopt;
  for (size_t at = tail.size() - 22 + 1; at-- > 0;) {
    const unsigned char* p = &tail[at];
    if (std::memcmp(p, "PK\5\6", 4) != 0) continue;
    const uint64_t eocd = tailStart + at;
    // A zip64 locator just before it names the zip64 record, whose size is the one read.
    unsigned char locator[20], record[56];
    if (eocd >= 20 && ::pread(fd, locator, 20, off_t(eocd - 20)) == 20 &&
        std::memcmp(locator, "PK\6\7", 4) == 0 &&
        ::pread(fd, record, 56, off_t(loadLittle(locator + 8, 8))) == 56 &&
        std::memcmp(record, "PK\6\6", 4) == 0)
      return loadLittle(record + 40, 8);
    const uint64_t bytes = loadLittle(p + 12, 4);
    if (bytes + loadLittle(p + 16, 4) > eocd) continue;  // libarchive's own sanity check
    return bytes;
  }
  return std::nullopt;
}

struct ArchiveCloser {
  void operator()(archive* a) const { archive_read_free(a); }
};

// A file descriptor closed at scope's end.
struct Fd {
  int fd = -1;
  explicit Fd(int f) : fd(f) {}
  Fd(Fd&& other) noexcept : fd(std::exchange(other.fd, -1)) {}
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

// libarchive's words for its last fault; it may set none (a zip cut before
// its central directory), and a null string appended crashed the server.
std::string reasonOf(archive* a) {
  const char* reason = archive_error_string(a);
  return reason ? reason : "libarchive gives no reason";
}

}  // namespace

std::string unpackArchive(const std::string& archivePath, ArchiveFormat format,
                          const std::string& folder, const ArchiveLimits& limits,
                          const std::optional<std::string>& mesh) {
  const Utf8NamesHere utf8Names;  // before the reader, which keeps its conversions
  if (format == ArchiveFormat::Zip) {
    const Fd upload{::open(archivePath.c_str(), O_RDONLY | O_CLOEXEC)};
    if (upload.fd < 0) refuse(500, "cannot open the upload");
    const std::optional<uint64_t> directory = zipDirectoryBytes(upload.fd);
    if (!directory)
      refuse(400,
             "the upload is not a zip archive: it has no end of central directory "
             "record (a zip cut short, or another kind of file)");
    if (*directory > ArchiveLimits::kMaxDirectoryBytes)
      refuse(400, "the zip archive's central directory takes " + std::to_string(*directory) +
                      " bytes (at most " + std::to_string(ArchiveLimits::kMaxDirectoryBytes) + ")");
  }
  std::unique_ptr<archive, ArchiveCloser> a(archive_read_new());
  if (format == ArchiveFormat::Zip) {
    archive_read_support_format_zip(a.get());
  } else {
    archive_read_support_format_tar(a.get());
    archive_read_support_format_gnutar(a.get());
    archive_read_support_filter_gzip(a.get());
  }
  const char* kind = format == ArchiveFormat::Zip ? "zip" : "tar";
  if (archive_read_open_filename(a.get(), archivePath.c_str(), 1 << 16) != ARCHIVE_OK)
    refuse(400, std::string("the upload is not a ") + kind + " archive: " + reasonOf(a.get()));
  Fd root{::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC)};
  if (root.fd < 0) refuse(500, "cannot open the upload's folder");
  std::set<std::string> files, folders;  // the names unpacked, as "a/b"
  std::vector<std::string> meshes;
  uint64_t members = 0, bytes = 0;
  archive_entry* entry = nullptr;
  for (;;) {
    const la_int64_t before = archive_filter_bytes(a.get(), 0);  // the tar stream, inflated
    const int r = archive_read_next_header(a.get(), &entry);
    if (r == ARCHIVE_EOF) break;
    if (r != ARCHIVE_OK)
      refuse(400, std::string("the ") + kind + " archive is malformed after " +
                      std::to_string(members) + " members: " + reasonOf(a.get()));
    // A zip's first header reads its central directory: bytes of the upload, not inflated.
    const uint64_t records = uint64_t(archive_filter_bytes(a.get(), 0) - before);
    if (format == ArchiveFormat::Tar && records > ArchiveLimits::kMaxRecordBytes)
      refuse(400, "the tar archive's records before member " + std::to_string(members + 1) +
                      " take " + std::to_string(records) + " bytes (at most " +
                      std::to_string(ArchiveLimits::kMaxRecordBytes) + ")");
    if (++members > ArchiveLimits::kMaxMembers)
      refuse(400, "the archive has more than " + std::to_string(ArchiveLimits::kMaxMembers) +
                      " members");
    const char* raw = archive_entry_pathname(entry);
    const std::string name = raw ? raw : "";
    const std::vector<std::string> parts = componentsOf(name);
    const std::string at = "archive member \"" + shown(name) + "\": ";
    const mode_t type = archive_entry_filetype(entry);
    if (parts.empty() && type == AE_IFDIR) continue;  // "./", the archive's own folder
    if (parts.empty()) refuse(400, at + "names no file");
    if (archive_entry_hardlink(entry)) refuse(400, at + "a hard link");
    if (type == AE_IFLNK) refuse(400, at + "a symlink");
    if (type != AE_IFREG && type != AE_IFDIR)
      refuse(400, at + "not a regular file or a folder (a device, FIFO or socket)");
    // Its folders, made as they are named (mode 0700: the server's alone).
    int dir = root.fd;
    std::vector<Fd> opened;
    std::string path;
    const size_t folderCount = type == AE_IFDIR ? parts.size() : parts.size() - 1;
    for (size_t k = 0; k < folderCount; ++k) {
      path += (k ? "/" : "") + parts[k];
      if (files.count(path)) refuse(400, at + "a folder where a file is");
      if (folders.insert(path).second && ::mkdirat(dir, parts[k].c_str(), 0700) != 0) {
        const int err = errno;
        refuse(storageStatus(err), at + "cannot make its folder: " + std::strerror(err));
      }
      const int next =
          ::openat(dir, parts[k].c_str(), O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
      if (next < 0) refuse(500, at + "cannot open its folder: " + std::strerror(errno));
      opened.emplace_back(next);
      dir = next;
    }
    if (type == AE_IFDIR) continue;
    path += (path.empty() ? "" : "/") + parts.back();
    if (folders.count(path) || !files.insert(path).second)
      refuse(400, at + "named twice in the archive");
    Fd out{::openat(dir, parts.back().c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC,
                    0600)};
    if (out.fd < 0) {
      const int err = errno;
      refuse(storageStatus(err), at + "cannot write it: " + std::strerror(err));
    }
    char buffer[1 << 16];
    for (;;) {
      const la_ssize_t n = archive_read_data(a.get(), buffer, sizeof buffer);
      if (n == 0) break;
      if (n < 0) refuse(400, at + "cannot be unpacked: " + reasonOf(a.get()));
      bytes += uint64_t(n);
      if (bytes > limits.maxBytes)
        refuse(413, at + "the archive unpacks to more than " + std::to_string(limits.maxBytes) +
                        " bytes (--max-upload)");
      if (bytes > limits.roomBytes)
        refuse(507, at + "cannot store it: the server's disk keeps its free space for the running "
                         "builds (--disk-reserve); try again later");
      for (const char* p = buffer; p < buffer + n;) {
        const ssize_t w = ::write(out.fd, p, size_t(buffer + n - p));
        if (w < 0 && errno == EINTR) continue;
        if (w <= 0) {
          const int err = w < 0 ? errno : ENOSPC;  // a write of nothing: no room
          refuse(storageStatus(err), at + "cannot store it: " + std::strerror(err));
        }
        p += w;
      }
    }
    if (isMeshName(parts.back())) meshes.push_back(path);
  }
  if (mesh) {
    std::string named;
    for (const std::string& part : componentsOf(*mesh)) named += (named.empty() ? "" : "/") + part;
    if (!files.count(named)) refuse(400, "mesh \"" + shown(*mesh) + "\" is no file of the archive");
    return named;
  }
  if (meshes.empty())
    refuse(400,
           "the archive holds no mesh (.obj .ply .stl .off .drc .glb .gltf); its mesh names the "
           "others");
  if (meshes.size() > 1) {
    std::string list;
    for (size_t k = 0; k < meshes.size() && k < 5; ++k) list += (k ? ", " : "") + shown(meshes[k]);
    refuse(400, "the archive holds " + std::to_string(meshes.size()) + " meshes (" + list +
                    (meshes.size() > 5 ? ", ..." : "") + "): name the one to build with mesh=NAME");
  }
  return meshes.front();
}

}  // namespace svodag::service
