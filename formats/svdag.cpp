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
#include "formats/colour_attribute.h"
#include "formats/compact.h"
#include "formats/file_io.h"
#include "formats/svdag_layout.h"
#include "formats/svdag_prefix.h"
#include "formats/xxh3_stream.h"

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

namespace {
[[noreturn]] void fail(const std::string& name, const std::string& where,
                       const std::string& fault) {
  throw Error(ErrorKind::Format, name + ": " + where + ": " + fault);
}
}  // namespace

std::shared_ptr<const ColourAttribute> parseColour(
    const DagView& dag, const std::vector<std::span<const uint8_t>>& sections,
    const SvdagPrefix& prefix, const std::string& name) {
  std::vector<uint32_t> countEntry(size_t(prefix.levelCount()), 0),
      dataEntry(size_t(prefix.depth()) + 1, 0);
  uint32_t directoryEntry = 0;
  for (int i = 0; i < prefix.sectionCount(); ++i) {
    const ExpectedSection& e = prefix.expected(i);
    if (e.kind == colourfile::kDirectory) directoryEntry = uint32_t(i);
    if (e.kind == colourfile::kCounts) countEntry[e.level] = uint32_t(i);
    if (e.kind == colourfile::kData) dataEntry[e.level] = uint32_t(i);
  }
  const std::span<const uint8_t> dir = sections[directoryEntry];
  const std::string where = "attribute directory";
  if (dir.size() != 8 + sizeof(colourfile::DirectoryEntry))
    fail(name, where,
         "section of " + std::to_string(dir.size()) +
             " bytes where one attribute (colour) takes 72 (this reader knows one attribute)");
  uint32_t count, zero;
  std::memcpy(&count, dir.data(), 4);
  std::memcpy(&zero, dir.data() + 4, 4);
  if (count != 1 || zero != 0 || prefix.entry(int(directoryEntry)).itemCount != 1)
    fail(name, where,
         "names " + std::to_string(count) + " attributes (item count " +
             std::to_string(prefix.entry(int(directoryEntry)).itemCount) + ", word 1 " +
             std::to_string(zero) + ") where 1 (colour) with a zero word is expected");
  colourfile::DirectoryEntry entry;
  std::memcpy(&entry, dir.data() + 8, sizeof entry);
  const char expectedName[32] = "colour";
  if (std::memcmp(entry.name, expectedName, sizeof expectedName) != 0)
    fail(name, where, "attribute 0 is not named 'colour' (NUL-padded to 32 bytes)");
  if (entry.type != colourfile::kTypeRgb8)
    fail(name, where,
         "colour has type " + std::to_string(entry.type) + " where 1 (RGB8) is expected");
  const bool lossless = entry.encoding == colourfile::kLossless && entry.maxError == 0;
  const bool bounded = entry.encoding == colourfile::kBoundedError && entry.maxError >= 1 &&
                       entry.maxError <= uint32_t(colourfile::kMaxError);
  if (!lossless && !bounded)
    fail(name, where,
         "colour encoding " + std::to_string(entry.encoding) + " with error " +
             std::to_string(entry.maxError) + " is neither 1 (lossless, error 0) nor 2 (error 1.." +
             std::to_string(colourfile::kMaxError) + ")");
  for (uint8_t b : entry.reserved)
    if (b != 0) fail(name, where, "reserved bytes of attribute 0 are not zero");
  std::vector<std::span<const uint8_t>> counts(countEntry.size()), data;
  std::vector<uint64_t> items;
  for (size_t l = 1; l < countEntry.size(); ++l) {
    if (!countEntry[l]) continue;
    // One record per node of its level (whose item count is checked against its nodes).
    const uint64_t items = prefix.entry(int(countEntry[l])).itemCount,
                   nodes = prefix.entry(prefix.levelEntry(int(l))).itemCount;
    if (items != nodes)
      fail(name, "colour counts of level " + std::to_string(l),
           "holds " + std::to_string(items) + " nodes, the level has " + std::to_string(nodes));
    counts[l] = sections[countEntry[l]];
  }
  for (uint32_t i : dataEntry)
    data.push_back(sections[i]), items.push_back(prefix.entry(int(i)).itemCount);
  const std::vector<std::span<const uint8_t>> noLevels;
  return std::make_shared<const ColourAttribute>(
      ColourAttribute::parse(dag, prefix.compact() ? prefix.compactLevels() : noLevels,
                             dir.subspan(8), counts, data, items, name));
}

SvdagContents parseSvdag(std::span<const uint8_t> bytes, const std::string& name,
                         bool expandCompact, CompactCheck check) {
  if (expandCompact && check != CompactCheck::Whole)
    throw Error(ErrorKind::Internal, name + ": a compact file is expanded only once checked whole");
  // Sections are read in place as u32 and u64 arrays.
  if (reinterpret_cast<uintptr_t>(bytes.data()) % kSectionAlignment != 0)
    throw Error(ErrorKind::Internal, name + ": parseSvdag needs an 8-byte aligned buffer");
  // The prefix validator over the whole file, entry by entry and section by section.
  SvdagPrefix prefix(bytes.first(std::min(bytes.size(), sizeof(FileHeader))), bytes.size(), name);
  const std::vector<std::span<const uint8_t>> sections = checkSections(prefix, bytes);
  std::vector<std::span<const uint8_t>> levels;
  for (int l = 0; l < prefix.levelCount(); ++l)
    levels.push_back(sections[size_t(prefix.levelEntry(l))]);
  prefix.addLevels(levels);
  const std::optional<SymDag> reduced =
      prefix.compact() && check == CompactCheck::StructureOnly ? std::nullopt : prefix.checkWhole();

  SvdagContents out;
  out.transform = prefix.transform();
  out.voxelCount = prefix.header().voxelCount;
  if (prefix.compact()) {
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
  if (prefix.colour()) out.colour = parseColour(out.dag, sections, prefix, name);
  out.metadataJson = prefix.checkMetadata(sections[size_t(prefix.metadataEntry())]);
  for (int l = 0; l < prefix.levelCount(); ++l)
    out.levelChecksums.push_back(prefix.entry(prefix.levelEntry(l)).checksum);
  out.sections = sections;
  for (int i = 0; i < prefix.sectionCount(); ++i)
    out.sectionChecksums.push_back(prefix.entry(i).checksum);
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

SvdagFile SvdagFile::read(const std::string& path, bool expandCompact,
                          const std::function<void(uint64_t bytes)>& beforeCopy) {
  crashPoint("svdag-copy");     // tests/compact_cli_test.sh replaces the file here
  const InputFile input(path);  // the file copied is this one, whatever its path leads to later
  if (beforeCopy) beforeCopy(input.bytes());
  SvdagFile file;
  file.path_ = path;
  file.copyBytes_ = input.bytes();
  file.copy_.assign(size_t((file.copyBytes_ + 7) / 8) + 1, 0);  // never empty: bytes() picks it
  // Cut short or rewritten while it was copied: the copy may be of two
  // versions, or end early. Either is the file's change, not its corruption.
  const auto changed = [&] {
    struct stat now {};
    return ::fstat(input.fd(), &now) != 0 || uint64_t(now.st_size) != input.bytes() ||
           int64_t(now.st_mtim.tv_sec) * 1000000000 + now.st_mtim.tv_nsec != input.mtimeNs();
  };
  try {
    readExactlyAt(input.fd(), path, file.copy_.data(), size_t(file.copyBytes_), 0);
  } catch (const Error&) {
    if (changed()) throw Error(ErrorKind::Io, fileChangedMessage(path));
    throw;
  }
  if (changed()) throw Error(ErrorKind::Io, fileChangedMessage(path));
  file.contents_ = parseSvdag(file.bytes(), path, expandCompact);
  crashPoint("svdag-validated");
  return file;
}

void SvdagFile::throwIfContentChanged() const {
  throwIfChanged();
  const SvdagContents& c = contents_;
  for (size_t i = 0; i < c.sections.size(); ++i)
    if (checksum(c.sections[i]) != c.sectionChecksums[i])
      throw Error(ErrorKind::Io, fileChangedMessage(path_));
}

SvdagFile SvdagFile::openDescriptor(int fd, const std::string& name, bool expandCompact,
                                    CompactCheck check) {
  SvdagFile file;
  file.path_ = name;
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode))
    throw Error(ErrorKind::Io, name + ": not a regular file");
  const size_t size = static_cast<size_t>(st.st_size);
  file.mapping_ = FileMapping(fd, size, name);
  try {
    file.contents_ = parseSvdag(file.bytes(), name, expandCompact, check);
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
  std::swap(copy_, other.copy_);
  std::swap(copyBytes_, other.copyBytes_);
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

namespace {

// A level given as a file, mapped for the colour counts (which need the
// DAG's structure) and read again when copied.
struct MappedLevel {
  FileMapping mapping;
  std::span<const uint8_t> bytes;
};

std::span<const uint8_t> levelBytes(const LevelSource& level, MappedLevel& mapped) {
  if (level.file.empty()) return level.bytes;
  struct stat st {};
  const int fd = openRegularFile(level.file, st);
  MappedLevel m;
  try {
    m.mapping = FileMapping(fd, uint64_t(st.st_size), level.file);
  } catch (...) {
    ::close(fd);
    throw;
  }
  ::close(fd);
  m.bytes = {m.mapping.data(), size_t(m.mapping.size())};
  mapped = std::move(m);
  return mapped.bytes;
}

// The values of one colour level, from memory or from a file of raw triples
// (read through `file`, which the caller keeps open while the source is used).
ColourValueSource colourValues(const ColourLevelSource& level, int k, const std::string& path,
                               std::optional<InputFile>& file) {
  ColourValueSource source;
  source.count = level.cells;
  auto at = std::make_shared<uint64_t>(0);
  source.rewind = [at] { *at = 0; };
  std::span<const uint8_t> bytes = level.bytes;
  if (!level.file.empty()) {
    file.emplace(level.file);
    if (file->bytes() != level.cells * 3)
      throw Error(ErrorKind::Io, level.file + ": " + std::to_string(file->bytes()) +
                                     " bytes where " + std::to_string(level.cells) +
                                     " colours take " + std::to_string(level.cells * 3));
    const int fd = file->fd();
    const std::string name = level.file;
    const uint64_t cells = level.cells;
    source.next = [at, fd, name, cells](std::span<Srgb8> out) {
      const size_t n = std::min<uint64_t>(out.size(), cells - *at);
      if (n) readExactlyAt(fd, name, out.data(), 3 * n, 3 * *at);
      *at += n;
      return n;
    };
    return source;
  }
  if (bytes.size() != level.cells * 3)
    throw Error(ErrorKind::Internal, path + ": colour level " + std::to_string(k) + " has " +
                                         std::to_string(bytes.size()) + " bytes for " +
                                         std::to_string(level.cells) + " cells");
  source.next = [at, bytes](std::span<Srgb8> out) {
    const size_t n = std::min<uint64_t>(out.size(), bytes.size() / 3 - *at);
    std::memcpy(out.data(), bytes.data() + 3 * *at, 3 * n);
    *at += n;
    return n;
  };
  return source;
}

}  // namespace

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
  const bool colour = !write.colourLevels.empty();
  if (colour && write.colourLevels.size() != size_t(depth) + 1)
    throw Error(ErrorKind::Internal, path + ": " + std::to_string(write.colourLevels.size()) +
                                         " colour levels for depth " + std::to_string(depth) +
                                         " (depth + 1 are needed)");
  if (colour && (write.colourMaxError < 0 || write.colourMaxError > colourfile::kMaxError))
    throw Error(ErrorKind::Usage, path + ": colour error " + std::to_string(write.colourMaxError) +
                                      " outside [0, " + std::to_string(colourfile::kMaxError) +
                                      "]");
  if (!transform.isValid())
    throw Error(ErrorKind::Usage,
                path + ": the world transform is not finite or voxel size not positive");
  if (const std::string fault = metadataFault(metadataJson); !fault.empty())
    throw Error(ErrorKind::Internal,
                path + ": refusing to write metadata the reader would refuse: " + fault);

  // Colour: the counts of every level, from the DAG (before anything is written).
  std::vector<MappedLevel> mapped;
  CountSections countSections;
  if (colour) {
    mapped.resize(levels.size());
    DagView dag;
    dag.depth = depth;
    std::vector<std::span<const uint8_t>> compactLevels;
    for (size_t l = 0; l < levels.size(); ++l) {
      const auto bytes = levelBytes(levels[l], mapped[l]);
      if (write.symmetryGroup)
        compactLevels.push_back(bytes);
      else if (l + 1 < levels.size())
        dag.interior.push_back({reinterpret_cast<const uint32_t*>(bytes.data()), bytes.size() / 4});
      else
        dag.leaves = {reinterpret_cast<const uint64_t*>(bytes.data()), bytes.size() / 8};
    }
    // A compact level's counts are per stored node (docs/format.md, section
    // 16). A level's pages leave the resident set once its counts are made
    // (docs/memory.md): the levels are copied from their files below.
    const auto release = [&](int l) { mapped[size_t(l)] = {}; };
    countSections = write.symmetryGroup ? encodeCompactCountSections(depth, compactLevels, release)
                                        : encodeCountSections(dag, release);
    mapped.clear();
    for (int k = 0; k <= depth; ++k)
      if (write.colourLevels[size_t(k)].cells != countSections.totals[size_t(k)])
        throw Error(ErrorKind::Internal, path + ": colour level " + std::to_string(k) + " gives " +
                                             std::to_string(write.colourLevels[size_t(k)].cells) +
                                             " colours, the level has " +
                                             std::to_string(countSections.totals[size_t(k)]) +
                                             " cells");
  }

  FileHeader header{};
  std::memcpy(header.magic, kMagic, sizeof kMagic);
  header.version = write.symmetryGroup || colour ? kVersionCompact : kVersion;
  header.depth = static_cast<uint32_t>(depth);
  for (int a = 0; a < 3; ++a) header.origin[a] = transform.origin[a];
  header.voxelSize = transform.voxelSize;
  header.voxelCount = voxelCount;
  const std::vector<ExpectedSection> layout =
      sectionLayout(depth, colour, write.symmetryGroup != 0);
  header.sectionCount = static_cast<uint32_t>(layout.size());

  // Sections are written in table order; the header and table go in last,
  // over zeros, once every checksum is known.
  std::vector<SectionEntry> table(layout.size());
  AtomicFileWriter out(path, write.flushToDisk);
  out.padTo(kTableOffset + table.size() * sizeof(SectionEntry));
  Xxh3Stream state;
  uint64_t offset = out.written();
  auto begin = [&](size_t i) {
    offset = (offset + kSectionAlignment - 1) / kSectionAlignment * kSectionAlignment;
    table[i].kind = layout[i].kind;
    table[i].level = layout[i].level;
    table[i].offset = offset;
    out.padTo(offset);
  };
  auto put = [&](size_t i, std::span<const uint8_t> bytes, uint64_t items) {
    begin(i);
    table[i].length = bytes.size();
    table[i].itemCount = items;
    table[i].checksum = checksum(bytes);
    out.write(bytes.data(), bytes.size());
    offset += bytes.size();
    if (write.afterSection) write.afterSection();
  };
  for (size_t i = 0; i < layout.size(); ++i) {
    const uint32_t kind = layout[i].kind;
    const uint32_t level = layout[i].level;
    if (kind == kMetadata) {
      put(i, asBytes(std::span<const char>(metadataJson)), metadataJson.size());
    } else if (kind == colourfile::kDirectory) {
      std::vector<uint8_t> dir(8 + sizeof(colourfile::DirectoryEntry), 0);
      dir[0] = 1;  // one attribute
      colourfile::DirectoryEntry entry{};
      std::memcpy(entry.name, "colour", 6);
      entry.type = colourfile::kTypeRgb8;
      entry.encoding = write.colourMaxError ? colourfile::kBoundedError : colourfile::kLossless;
      entry.maxError = uint32_t(write.colourMaxError);
      std::memcpy(dir.data() + 8, &entry, sizeof entry);
      put(i, dir, 1);
    } else if (kind == colourfile::kCounts) {
      put(i, countSections.sections[level], levels[level].nodes);
      countSections.sections[level] = {};
    } else if (kind == colourfile::kData && !write.colourLevels[level].coded.empty()) {
      const auto coded = write.colourLevels[level].coded;
      if (coded.size() < 8 || coded[2] != write.colourMaxError)
        throw Error(ErrorKind::Internal, path + ": colour level " + std::to_string(level) +
                                             " is coded with another error than the file's");
      put(i, coded, write.colourLevels[level].cells);
    } else if (kind == colourfile::kData) {
      // Coded in two passes over the values, written while coded.
      std::optional<InputFile> file;
      begin(i);
      state.reset();
      table[i].itemCount = write.colourLevels[level].cells;
      table[i].length =
          encodeColourLevel(colourValues(write.colourLevels[level], int(level), path, file),
                            write.colourMaxError, [&](std::span<const uint8_t> piece) {
                              state.update(piece.data(), piece.size());
                              out.write(piece.data(), piece.size());
                            });
      table[i].checksum = state.digest();
      offset += table[i].length;
      if (write.afterSection) write.afterSection();
    } else if (levels[level].file.empty()) {
      const bool isLeaf = level + 1 == levels.size();
      if (levels[level].bytes.size() % (isLeaf ? 8 : write.symmetryGroup ? 1 : 4) != 0)
        throw Error(ErrorKind::Internal,
                    path + ": level " + std::to_string(level) + " is not a whole number of words");
      put(i, levels[level].bytes, levels[level].nodes);
    } else {
      // Its size now; its checksum while it is copied (read once).
      const bool isLeaf = level + 1 == levels.size();
      const uint64_t length = fileBytes(levels[level].file);
      if (length % (isLeaf ? 8 : write.symmetryGroup ? 1 : 4) != 0)
        throw Error(ErrorKind::Internal,
                    path + ": level " + std::to_string(level) + " is not a whole number of words");
      begin(i);
      table[i].length = length;
      table[i].itemCount = levels[level].nodes;
      state.reset();
      const uint64_t copied =
          readFileInChunks(levels[level].file, [&](const char* data, size_t bytes) {
            state.update(data, bytes);
            out.write(data, bytes);
          });
      if (copied != length)
        throw Error(ErrorKind::Io, levels[level].file + ": changed while it was copied");
      table[i].checksum = state.digest();
      offset += length;
      if (write.afterSection) write.afterSection();
    }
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

uint64_t levelByteCount(const LevelSource& level) {
  return level.file.empty() ? level.bytes.size() : fileBytes(level.file);
}

}  // namespace svodag
