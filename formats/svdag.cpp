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

namespace svodag {

using namespace svdag;

namespace {

[[noreturn]] void fail(const std::string& name, const std::string& where,
                       const std::string& fault) {
  throw Error(ErrorKind::Format, name + ": " + where + ": " + fault);
}

std::string sectionName(uint32_t index, int depth) {
  const int leafLevel = depth - 2;
  std::string s = "section " + std::to_string(index);
  if (static_cast<int>(index) < leafLevel)
    return s + " (interior level " + std::to_string(index) + ")";
  if (static_cast<int>(index) == leafLevel)
    return s + " (leaf level " + std::to_string(index) + ")";
  return s + " (metadata)";
}

template <class T>
std::span<const uint8_t> asBytes(std::span<const T> items) {
  return {reinterpret_cast<const uint8_t*>(items.data()), items.size_bytes()};
}

uint64_t checksum(std::span<const uint8_t> bytes) {
  return XXH3_64bits(bytes.data(), bytes.size());
}

// Bit i is set when word i of an interior level starts a node.
using NodeStarts = std::vector<uint64_t>;

bool isNodeStart(const NodeStarts& starts, uint64_t word) {
  return starts[word >> 6] >> (word & 63) & 1;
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
// The voxels a valid reduced DAG holds: a transform moves voxels, never adds any.
uint64_t voxelsOf(const SymDag& dag) {
  std::vector<uint64_t> below;
  for (uint64_t mask : dag.leaves) below.push_back(uint64_t(std::popcount(mask)));
  for (int l = int(dag.interior.size()) - 1; l >= 0; --l) {
    const SymLevel& level = dag.interior[size_t(l)];
    std::vector<uint64_t> here(level.nodeCount(), 0);
    for (uint64_t i = 0; i < level.nodeCount(); ++i)
      for (uint64_t c = level.firstChild[i]; c < level.firstChild[i + 1]; ++c)
        here[i] += below[level.children[c].node];
    below = std::move(here);
  }
  return below.empty() ? 0 : below[0];
}
}  // namespace

SvdagContents parseSvdag(std::span<const uint8_t> bytes, const std::string& name,
                         bool expandCompact) {
  // Sections are read in place as u32 and u64 arrays.
  if (reinterpret_cast<uintptr_t>(bytes.data()) % kSectionAlignment != 0)
    throw Error(ErrorKind::Internal, name + ": parseSvdag needs an 8-byte aligned buffer");
  if (bytes.size() < sizeof(FileHeader))
    fail(name, "header",
         "file is truncated: " + std::to_string(bytes.size()) + " bytes, the header alone needs " +
             std::to_string(sizeof(FileHeader)));
  FileHeader header;
  std::memcpy(&header, bytes.data(), sizeof header);
  if (std::memcmp(header.magic, kMagic, sizeof kMagic) != 0) {
    const bool textMode = bytes[1] == 'S' && bytes[2] == 'V' && bytes[3] == 'D';
    fail(name, "header",
         textMode ? "wrong magic bytes: the file was altered by a text-mode transfer (line endings "
                    "or 8th bit)"
                  : "wrong magic bytes: not a .svdag file");
  }
  // The version comes before the checksum: a later version may lay out its
  // header differently, and "unknown version" is the useful message then.
  if (header.version != kVersion && header.version != kVersionCompact)
    fail(name, "header",
         "unknown version " + std::to_string(header.version) + " (this reader knows versions " +
             std::to_string(kVersion) + " and " + std::to_string(kVersionCompact) + ")");
  const bool compactLevels = header.version == kVersionCompact;
  if (checksum(bytes.first(offsetof(FileHeader, headerChecksum))) != header.headerChecksum)
    fail(name, "header", "checksum mismatch: the header is corrupt");
  if (header.flags != 0) fail(name, "header", "unknown flags " + std::to_string(header.flags));
  if (header.depth < uint32_t(kMinDepth) || header.depth > uint32_t(kMaxDepth))
    fail(name, "header",
         "depth " + std::to_string(header.depth) + " outside [" + std::to_string(kMinDepth) + ", " +
             std::to_string(kMaxDepth) + "]");
  const int depth = static_cast<int>(header.depth);
  SvdagContents out;
  out.transform = {{header.origin[0], header.origin[1], header.origin[2]}, header.voxelSize};
  if (!out.transform.isValid())
    fail(name, "header", "world transform is not finite or voxel size is not positive");
  const uint32_t levelCount = depth - 1;
  if (header.sectionCount != levelCount + 1)
    fail(name, "header",
         std::to_string(header.sectionCount) + " sections, depth " + std::to_string(depth) +
             " needs " + std::to_string(levelCount + 1) + " (" + std::to_string(levelCount) +
             " levels and metadata)");
  const uint64_t tableBytes = uint64_t{header.sectionCount} * sizeof(SectionEntry);
  if (bytes.size() < kTableOffset + tableBytes)
    fail(name, "section table",
         "file is truncated: " + std::to_string(bytes.size()) + " bytes, the table ends at byte " +
             std::to_string(kTableOffset + tableBytes));
  if (checksum(bytes.subspan(kTableOffset, tableBytes)) != header.tableChecksum)
    fail(name, "section table", "checksum mismatch: the section table is corrupt");

  std::vector<SectionEntry> table(header.sectionCount);
  std::memcpy(table.data(), bytes.data() + kTableOffset, tableBytes);
  std::vector<std::span<const uint8_t>> sections;
  uint64_t previousEnd = kTableOffset + tableBytes;
  for (uint32_t i = 0; i < header.sectionCount; ++i) {
    const SectionEntry& e = table[i];
    const std::string where = sectionName(i, depth);
    uint32_t expectedKind = i + 1 < levelCount    ? kInteriorLevel
                            : i + 1 == levelCount ? kLeafLevel
                                                  : kMetadata;
    if (compactLevels && expectedKind != kMetadata)
      expectedKind = expectedKind == kInteriorLevel ? kCompactInteriorLevel : kCompactLeafLevel;
    if (e.kind != expectedKind || e.level != (expectedKind == kMetadata ? 0 : i))
      fail(name, where,
           "kind " + std::to_string(e.kind) + " level " + std::to_string(e.level) + " where kind " +
               std::to_string(expectedKind) + " is expected (levels root first, then metadata)");
    // Sections follow each other with the least padding that aligns them, and
    // the padding is zero: every byte of a valid file is checked.
    const uint64_t expectedOffset =
        (previousEnd + kSectionAlignment - 1) / kSectionAlignment * kSectionAlignment;
    if (e.offset != expectedOffset)
      fail(name, where,
           "offset " + std::to_string(e.offset) + " where " + std::to_string(expectedOffset) +
               " is expected (sections are packed in table order, 8-byte aligned)");
    if (expectedOffset > bytes.size())
      fail(name, where, "file is truncated before the section starts");
    for (uint64_t at = previousEnd; at < expectedOffset; ++at)
      if (bytes[at] != 0)
        fail(name, where, "padding byte " + std::to_string(at) + " before the section is not zero");
    if (e.length > bytes.size() - e.offset)
      fail(name, where,
           "file is truncated: the section of " + std::to_string(e.length) +
               " bytes starts at byte " + std::to_string(e.offset) + " of a " +
               std::to_string(bytes.size()) + "-byte file");
    if (expectedKind != kMetadata && e.length == 0) fail(name, where, "the level is empty");
    const uint64_t unit = expectedKind == kInteriorLevel                                    ? 4
                          : expectedKind == kLeafLevel || expectedKind == kCompactLeafLevel ? 8
                                                                                            : 1;
    if (expectedKind == kMetadata && e.itemCount != e.length)
      fail(name, where,
           "item count " + std::to_string(e.itemCount) + " differs from the length " +
               std::to_string(e.length));
    // Before its bytes are hashed or copied.
    if (expectedKind == kMetadata && e.length > kMaxMetadataBytes)
      fail(name, where, metadataSizeFault(e.length));
    if (e.length % unit != 0)
      fail(name, where,
           "length " + std::to_string(e.length) + " is not a multiple of " + std::to_string(unit));
    auto section = bytes.subspan(e.offset, e.length);
    if (checksum(section) != e.checksum)
      fail(name, where, "checksum mismatch: the section is corrupt");
    sections.push_back(section);
    previousEnd = e.offset + e.length;
  }

  if (previousEnd != bytes.size())
    fail(name, "end of file",
         std::to_string(bytes.size() - previousEnd) + " bytes follow the last section");

  out.dag.depth = depth;
  std::optional<uint64_t> compactVoxels;  // counted on the reduced DAG when it is not expanded
  if (compactLevels) {
    std::vector<std::span<const uint8_t>> levels(sections.begin(), sections.begin() + levelCount);
    std::vector<uint64_t> nodes;
    for (uint32_t l = 0; l < levelCount; ++l) nodes.push_back(table[l].itemCount);
    if (expandCompact) {
      out.decoded = decodeCompactLevels(depth, levels, nodes, name, out.symmetryGroup);
      out.dag = out.decoded->view();
    } else {
      const SymDag reduced = parseCompact(depth, levels, nodes, name);
      out.symmetryGroup = groupSize(reduced.group);
      compactVoxels = voxelsOf(reduced);
    }
    out.compactLevels = levels;
  } else {
    // Structure of every level: node headers, node counts, then the references.
    std::vector<NodeStarts> starts(levelCount - 1);
    for (uint32_t l = 0; l + 1 < levelCount; ++l) {
      const std::string where = sectionName(l, depth);
      std::span<const uint32_t> words(reinterpret_cast<const uint32_t*>(sections[l].data()),
                                      sections[l].size() / 4);
      starts[l].assign((words.size() + 63) / 64, 0);
      uint64_t nodes = 0;
      for (size_t at = 0; at < words.size(); ++nodes) {
        if (words[at] >> 8 != 0)
          fail(name, where,
               "node " + std::to_string(nodes) + " (word " + std::to_string(at) +
                   "): reserved header bits are set");
        const uint32_t mask = childMaskOf(words[at]);
        if (mask == 0)
          fail(name, where,
               "node " + std::to_string(nodes) + " (word " + std::to_string(at) +
                   ") has no children");
        const size_t length = 1 + std::popcount(mask);
        if (length > words.size() - at)
          fail(name, where,
               "node " + std::to_string(nodes) + " (word " + std::to_string(at) +
                   ") runs past the end of the level");
        starts[l][at >> 6] |= uint64_t{1} << (at & 63);
        at += length;
      }
      if (nodes != table[l].itemCount)
        fail(name, where,
             "holds " + std::to_string(nodes) + " nodes, the section table says " +
                 std::to_string(table[l].itemCount));
      if (l == 0 && nodes != 1)
        fail(name, where, "the root level holds " + std::to_string(nodes) + " nodes instead of 1");
      out.dag.interior.push_back(words);
    }
    {
      const uint32_t l = levelCount - 1;
      const std::string where = sectionName(l, depth);
      out.dag.leaves = std::span<const uint64_t>(
          reinterpret_cast<const uint64_t*>(sections[l].data()), sections[l].size() / 8);
      if (out.dag.leaves.size() != table[l].itemCount)
        fail(name, where,
             "holds " + std::to_string(out.dag.leaves.size()) + " leaves, the section table says " +
                 std::to_string(table[l].itemCount));
      for (size_t i = 0; i < out.dag.leaves.size(); ++i)
        if (out.dag.leaves[i] == 0) fail(name, where, "leaf " + std::to_string(i) + " is empty");
    }
    for (uint32_t l = 0; l + 1 < levelCount; ++l) {
      const std::string where = sectionName(l, depth);
      const bool childIsLeaf = l + 2 == levelCount;
      const uint64_t childSize =
          childIsLeaf ? out.dag.leaves.size() : out.dag.interior[l + 1].size();
      auto words = out.dag.interior[l];
      uint64_t node = 0;
      for (size_t at = 0; at < words.size(); ++node) {
        const int children = std::popcount(childMaskOf(words[at]));
        for (int c = 0; c < children; ++c) {
          const uint32_t ref = words[at + 1 + c];
          if (ref >= childSize)
            fail(name, where,
                 "node " + std::to_string(node) + ": child reference " + std::to_string(ref) +
                     " is out of range (level " + std::to_string(l + 1) + " has " +
                     std::to_string(childSize) + (childIsLeaf ? " leaves)" : " words)"));
          if (!childIsLeaf && !isNodeStart(starts[l + 1], ref))
            fail(name, where,
                 "node " + std::to_string(node) + ": child reference " + std::to_string(ref) +
                     " does not point to the start of a node of level " + std::to_string(l + 1));
        }
        at += 1 + children;
      }
    }
  }
  out.voxelCount = compactVoxels ? *compactVoxels : countTree(out.dag).voxels;
  if (out.voxelCount != header.voxelCount)
    fail(name, "header",
         "voxel count " + std::to_string(header.voxelCount) + " differs from the " +
             std::to_string(out.voxelCount) + " voxels the levels hold");

  auto meta = sections.back();
  out.metadataJson.assign(reinterpret_cast<const char*>(meta.data()), meta.size());
  if (const std::string fault = metadataFault(out.metadataJson); !fault.empty())
    fail(name, sectionName(levelCount, depth), fault);
  for (uint32_t l = 0; l < levelCount; ++l) out.levelChecksums.push_back(table[l].checksum);
  out.fileBytes = bytes.size();
  out.headerChecksum = header.headerChecksum;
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
