#include "formats/svdag.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#include <xxhash.h>

#include <bit>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <optional>
#include <nlohmann/json.hpp>
#include <memory>
#include <vector>

#include "core/crash_point.h"
#include "core/error.h"
#include "formats/compact.h"
#include "formats/file_io.h"
#include "formats/svdag_layout.h"
#include "formats/svdag_prefix.h"

namespace svodag {

using namespace svdag;

namespace {

template <class T>
std::span<const uint8_t> asBytes(std::span<const T> items) {
  return {reinterpret_cast<const uint8_t*>(items.data()), items.size_bytes()};
}

uint64_t checksum(std::span<const uint8_t> bytes) {
  return XXH3_64bits(bytes.data(), bytes.size());
}

std::string metadataSizeFault(uint64_t bytes) {
  return "metadata of " + std::to_string(bytes) + " bytes is larger than the limit of " +
         std::to_string(kMaxMetadataBytes);
}

// The offset of the first byte that is NUL or not part of well-formed UTF-8
// (RFC 3629: no overlong forms, no surrogates, nothing above U+10FFFF);
// text.size() when there is none.
size_t firstBadUtf8Byte(std::string_view text) {
  const auto* s = reinterpret_cast<const unsigned char*>(text.data());
  const size_t n = text.size();
  for (size_t i = 0; i < n;) {
    const unsigned lead = s[i];
    if (lead == 0) return i;
    if (lead < 0x80) {
      ++i;
      continue;
    }
    // The second byte's range carries the overlong, surrogate and range rules.
    size_t length = 0;
    unsigned lo = 0x80, hi = 0xbf;
    if (lead >= 0xc2 && lead <= 0xdf)
      length = 2;
    else if (lead >= 0xe0 && lead <= 0xef)
      length = 3, lo = lead == 0xe0 ? 0xa0 : 0x80, hi = lead == 0xed ? 0x9f : 0xbf;
    else if (lead >= 0xf0 && lead <= 0xf4)
      length = 4, lo = lead == 0xf0 ? 0x90 : 0x80, hi = lead == 0xf4 ? 0x8f : 0xbf;
    else
      return i;
    if (length > n - i || s[i + 1] < lo || s[i + 1] > hi) return i;
    for (size_t k = 2; k < length; ++k)
      if (s[i + k] < 0x80 || s[i + k] > 0xbf) return i;
    i += length;
  }
  return n;
}

// Walks the JSON's events without building it, so nothing deeper or larger
// than the limits is ever held; the first fault stops the parse.
class MetadataShape final : public nlohmann::json_sax<nlohmann::json> {
 public:
  std::string fault;

  bool null() override { return value(); }
  bool boolean(bool) override { return value(); }
  bool number_integer(number_integer_t) override { return value(); }
  bool number_unsigned(number_unsigned_t) override { return value(); }
  bool number_float(number_float_t, const string_t&) override { return value(); }
  bool string(string_t&) override { return value(); }
  bool binary(binary_t&) override { return value(); }
  bool key(string_t&) override { return count(); }
  bool start_object(std::size_t) override { return open(true); }
  bool start_array(std::size_t) override { return open(false); }
  bool end_object() override { return close(); }
  bool end_array() override { return close(); }
  bool parse_error(std::size_t byte, const std::string&,
                   const nlohmann::detail::exception&) override {
    // nlohmann counts bytes from 1; the byte it stopped at is byte - 1 from 0.
    fault =
        ended_
            ? "metadata is not one JSON object: text follows it at byte " + std::to_string(byte - 1)
            : "metadata is not a JSON object: invalid JSON at byte " + std::to_string(byte - 1);
    return false;
  }

 private:
  bool count() {
    if (++items_ <= kMaxMetadataItems) return true;
    fault = "metadata holds more than " + std::to_string(kMaxMetadataItems) + " values and keys";
    return false;
  }
  bool value() {
    if (items_ == 0) return top(false);
    return count();
  }
  bool open(bool object) {
    if (items_ == 0 && !top(object)) return false;
    if (++depth_ > kMaxMetadataDepth) {
      fault = "metadata is nested deeper than " + std::to_string(kMaxMetadataDepth) +
              " objects and arrays";
      return false;
    }
    return count();
  }
  bool close() {
    ended_ = --depth_ == 0;
    return true;
  }
  bool top(bool object) {
    if (!object) fault = "metadata is not a JSON object (its top-level value is not an object)";
    return object;
  }
  int depth_ = 0;
  uint64_t items_ = 0;
  bool ended_ = false;  // the top-level object is closed
};

}  // namespace

std::string metadataFault(std::string_view text) {
  if (text.size() > kMaxMetadataBytes) return metadataSizeFault(text.size());
  if (const size_t bad = firstBadUtf8Byte(text); bad < text.size())
    return "metadata byte " + std::to_string(bad) + (text[bad] == 0 ? " is NUL" : " is not UTF-8");
  // A BOM is not part of a JSON text (RFC 8259), though nlohmann skips one.
  if (text.starts_with("\xef\xbb\xbf")) return "metadata starts with a byte order mark";
  if (text.empty()) return "metadata is not a JSON object: the section is empty";
  MetadataShape shape;
  // strict: only whitespace may follow the value, up to the last byte (no
  // NUL is left to stop the parser early).
  if (!nlohmann::json::sax_parse(text, &shape, nlohmann::json::input_format_t::json,
                                 /*strict=*/true) &&
      shape.fault.empty())
    return "metadata is not a JSON object";
  return shape.fault;
}

SvdagContents parseSvdag(std::span<const uint8_t> bytes, const std::string& name,
                         bool expandCompact) {
  // Sections are read in place as u32 and u64 arrays.
  if (reinterpret_cast<uintptr_t>(bytes.data()) % kSectionAlignment != 0)
    throw Error(ErrorKind::Internal, name + ": parseSvdag needs an 8-byte aligned buffer");
  // The prefix validator over the whole file, entry by entry and section by section.
  SvdagPrefix prefix(bytes.first(std::min(bytes.size(), sizeof(FileHeader))), bytes.size(), name);
  prefix.readTable(bytes.subspan(kTableOffset, prefix.tableEnd() - kTableOffset));
  std::vector<std::span<const uint8_t>> sections;
  for (int i = 0; i < prefix.sectionCount(); ++i) {
    prefix.checkEntry(i);
    const uint64_t from = prefix.previousEnd(i);
    sections.push_back(prefix.checkSection(i, bytes.subspan(from, prefix.sectionEnd(i) - from)));
  }
  prefix.checkEnd();
  prefix.addLevels(std::span(sections).first(size_t(prefix.levelCount())));
  const std::optional<SymDag> reduced = prefix.checkWhole();

  SvdagContents out;
  out.transform = prefix.transform();
  out.voxelCount = prefix.header().voxelCount;
  if (reduced) {
    out.symmetryGroup = prefix.symmetryGroup();
    out.compactLevels = prefix.compactLevels();
    out.dag.depth = prefix.depth();
    if (expandCompact) {
      crashPoint("svdag-expand-compact");  // tests/compact_serve_test.sh: /meta never gets here
      out.decoded = expandReducedDag(*reduced, name);
      out.dag = out.decoded->view();
    }
  } else {
    out.dag = prefix.plainLevels();
  }
  out.metadataJson = prefix.checkMetadata(sections.back());
  for (int l = 0; l < prefix.levelCount(); ++l)
    out.levelChecksums.push_back(prefix.entry(l).checksum);
  out.fileBytes = bytes.size();
  out.headerChecksum = prefix.header().headerChecksum;
  return out;
}

SvdagFile SvdagFile::open(const std::string& path, bool expandCompact) {
  struct stat st {};
  const int fd = openRegularFile(path, st);  // a FIFO or a device is refused, not waited on
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  return openDescriptor(fd, path, expandCompact);
}

SvdagFile SvdagFile::openDescriptor(int fd, const std::string& name, bool expandCompact) {
  SvdagFile file;
  file.path_ = name;
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode))
    throw Error(ErrorKind::Io, name + ": not a regular file");
  const size_t size = static_cast<size_t>(st.st_size);
  file.mapping_ = FileMapping(fd, size, name);
  try {
    file.contents_ = parseSvdag(file.bytes(), name, expandCompact);
  } catch (const Error&) {
    file.throwIfChanged();  // zero pages where the file was cut short: its change is the fault
    throw;
  }
  file.throwIfChanged();
  crashPoint("svdag-validated");  // tests/file_changed_test.sh truncates the file here, before it
                                  // is traced
  return file;
}

SvdagFile::SvdagFile(SvdagFile&& other) noexcept { *this = std::move(other); }

SvdagFile& SvdagFile::operator=(SvdagFile&& other) noexcept {
  std::swap(path_, other.path_);
  std::swap(mapping_, other.mapping_);
  std::swap(contents_, other.contents_);
  return *this;
}

SvdagFile::~SvdagFile() = default;

uint64_t writeSvdag(const std::string& path, const DagView& dag, const WorldTransform& transform,
                    const std::string& metadataJson, const WriteOptions& write) {
  if (dag.depth < kMinDepth || dag.depth > kMaxDepth ||
      static_cast<int>(dag.interior.size()) != dag.depth - 2)
    throw Error(ErrorKind::Internal, path + ": cannot write a DAG of depth " +
                                         std::to_string(dag.depth) + " with " +
                                         std::to_string(dag.interior.size() + 1) + " levels");
  if (dag.interior[0].empty())
    throw Error(ErrorKind::Usage, path + ": refusing to write an empty DAG (no voxels)");
  if (const std::string fault = findMinimalityFault(dag); !fault.empty())
    throw Error(ErrorKind::Internal,
                path + ": refusing to write a DAG that is not minimal: " + fault);
  std::vector<LevelSource> levels;
  for (auto words : dag.interior) levels.push_back({asBytes(words), {}, interiorNodeCount(words)});
  levels.push_back({asBytes(dag.leaves), {}, dag.leaves.size()});
  return writeSvdagLevels(path, dag.depth, levels, transform, countTree(dag).voxels, metadataJson,
                          write);
}

uint64_t writeSvdagLevels(const std::string& path, int depth,
                          const std::vector<LevelSource>& levels, const WorldTransform& transform,
                          uint64_t voxelCount, const std::string& metadataJson,
                          const WriteOptions& write) {
  if (depth < kMinDepth || depth > kMaxDepth || static_cast<int>(levels.size()) != depth - 1)
    throw Error(ErrorKind::Internal, path + ": cannot write a DAG of depth " +
                                         std::to_string(depth) + " with " +
                                         std::to_string(levels.size()) + " levels");
  if (levels[0].nodes == 0)
    throw Error(ErrorKind::Usage, path + ": refusing to write an empty DAG (no voxels)");
  if (!write.colourLevels.empty())
    throw Error(ErrorKind::Usage, path + ": colour attributes are not written yet");
  if (!transform.isValid())
    throw Error(ErrorKind::Usage,
                path + ": the world transform is not finite or voxel size not positive");
  if (const std::string fault = metadataFault(metadataJson); !fault.empty())
    throw Error(ErrorKind::Internal,
                path + ": refusing to write metadata the reader would refuse: " + fault);

  FileHeader header{};
  std::memcpy(header.magic, kMagic, sizeof kMagic);
  header.version = write.symmetryGroup ? kVersionCompact : kVersion;
  header.depth = static_cast<uint32_t>(depth);
  header.sectionCount = static_cast<uint32_t>(levels.size() + 1);
  for (int a = 0; a < 3; ++a) header.origin[a] = transform.origin[a];
  header.voxelSize = transform.voxelSize;
  header.voxelCount = voxelCount;

  std::vector<SectionEntry> table(levels.size() + 1);
  uint64_t offset = kTableOffset + table.size() * sizeof(SectionEntry);
  for (size_t i = 0; i < table.size(); ++i) {
    const bool isMeta = i == levels.size();
    const bool isLeaf = i + 1 == levels.size();
    offset = (offset + kSectionAlignment - 1) / kSectionAlignment * kSectionAlignment;
    table[i].kind = isMeta ? kMetadata : isLeaf ? kLeafLevel : kInteriorLevel;
    if (write.symmetryGroup && !isMeta)
      table[i].kind = isLeaf ? kCompactLeafLevel : kCompactInteriorLevel;
    table[i].level = isMeta ? 0 : static_cast<uint32_t>(i);
    table[i].offset = offset;
    if (isMeta) {
      table[i].length = table[i].itemCount = metadataJson.size();
      table[i].checksum = checksum(asBytes(std::span<const char>(metadataJson)));
    } else if (levels[i].file.empty()) {
      table[i].length = levels[i].bytes.size();
      table[i].itemCount = levels[i].nodes;
      table[i].checksum = checksum(levels[i].bytes);
    } else {
      // Its size now; its checksum while it is copied (read once).
      std::error_code error;
      table[i].length = std::filesystem::file_size(levels[i].file, error);
      if (error)
        throw Error(ErrorKind::Io, levels[i].file + ": cannot read its size: " + error.message());
      table[i].itemCount = levels[i].nodes;
    }
    if (!isMeta && table[i].length % (isLeaf ? 8 : write.symmetryGroup ? 1 : 4) != 0)
      throw Error(ErrorKind::Internal,
                  path + ": level " + std::to_string(i) + " is not a whole number of words");
    offset += table[i].length;
  }

  // The header and table go in last, over zeros, once every checksum is known.
  AtomicFileWriter out(path, write.flushToDisk);
  out.padTo(kTableOffset + table.size() * sizeof(SectionEntry));
  std::unique_ptr<XXH3_state_t, XXH_errorcode (*)(XXH3_state_t*)> state(XXH3_createState(),
                                                                        XXH3_freeState);
  for (size_t i = 0; i < table.size(); ++i) {
    out.padTo(table[i].offset);
    if (i == levels.size()) {
      out.write(metadataJson.data(), metadataJson.size());
    } else if (levels[i].file.empty()) {
      out.write(levels[i].bytes.data(), levels[i].bytes.size());
    } else {
      XXH3_64bits_reset(state.get());
      const uint64_t copied = readFileInChunks(levels[i].file, [&](const char* data, size_t bytes) {
        XXH3_64bits_update(state.get(), data, bytes);
        out.write(data, bytes);
      });
      if (copied != table[i].length)
        throw Error(ErrorKind::Io, levels[i].file + ": changed while it was copied");
      table[i].checksum = XXH3_64bits_digest(state.get());
    }
    if (write.afterSection) write.afterSection();
  }
  header.tableChecksum = XXH3_64bits(table.data(), table.size() * sizeof(SectionEntry));
  header.headerChecksum = XXH3_64bits(&header, offsetof(FileHeader, headerChecksum));
  out.overwrite(0, &header, sizeof header);
  out.overwrite(kTableOffset, table.data(), table.size() * sizeof(SectionEntry));
  if (out.written() != offset)
    throw Error(ErrorKind::Internal, path + ": wrote " + std::to_string(out.written()) +
                                         " bytes, laid out " + std::to_string(offset));
  if (write.beforeRename) write.beforeRename(header.headerChecksum, out.written());
  out.commit();
  return header.headerChecksum;
}

}  // namespace svodag
