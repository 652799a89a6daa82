#include "level_reader.h"

#include <sys/stat.h>
#include <unistd.h>
#include <xxhash.h>

#include <bit>
#include <cerrno>
#include <cstring>

#include "core/error.h"
#include "formats/file_io.h"
#include "formats/svdag.h"

namespace svodag::python {

using namespace svdag;

namespace {

uint64_t checksum(std::span<const uint8_t> bytes) {
  return XXH3_64bits(bytes.data(), bytes.size());
}
std::string str(uint64_t v) { return std::to_string(v); }

}  // namespace

MappedFileSource::MappedFileSource(const std::string& path) {
  struct stat st {};
  const int fd = openRegularFile(path, st);  // a FIFO or a device is refused, not waited on
  try {
    mapping_ = FileMapping(fd, uint64_t(st.st_size), path);  // keeps a descriptor of its own
  } catch (...) {
    ::close(fd);
    throw;
  }
  ::close(fd);
}

void LevelReader::fail(const std::string& where, const std::string& fault) const {
  source_->throwIfChanged();  // zero pages of a shrunk file are its change, not its corruption
  throw Error(ErrorKind::Format, name_ + ": " + where + ": " + fault);
}

std::string LevelReader::sectionName(int index) const {
  const std::string s = "section " + std::to_string(index);
  if (index < levelCount() - 1) return s + " (interior level " + std::to_string(index) + ")";
  if (index == levelCount() - 1) return s + " (leaf level " + std::to_string(index) + ")";
  return s + " (metadata)";
}

uint64_t LevelReader::previousEnd(int index) const {
  return index == 0 ? kTableOffset + table_.size() * sizeof(SectionEntry) : sectionEnd(index - 1);
}

LevelReader::LevelReader(std::unique_ptr<ByteSource> source, std::string name)
    : source_(std::move(source)), name_(std::move(name)) {
  const uint64_t size = source_->size();
  // Steps 1-8 (docs/format.md, section 7), in the order parseSvdag takes them.
  if (size < sizeof(FileHeader))
    fail("header", "file is truncated: " + str(size) + " bytes, the header alone needs " +
                       str(sizeof(FileHeader)));
  const auto headerBytes = source_->read(0, sizeof(FileHeader));
  std::memcpy(&header_, headerBytes.data(), sizeof header_);
  if (std::memcmp(header_.magic, kMagic, sizeof kMagic) != 0) {
    const bool textMode = headerBytes[1] == 'S' && headerBytes[2] == 'V' && headerBytes[3] == 'D';
    fail("header", textMode ? "wrong magic bytes: the file was altered by a text-mode transfer "
                              "(line endings or 8th bit)"
                            : "wrong magic bytes: not a .svdag file");
  }
  if (header_.version != kVersion)
    fail("header", "unknown version " + str(header_.version) + " (this reader knows version " +
                       str(kVersion) + ")");
  if (checksum(headerBytes.first(offsetof(FileHeader, headerChecksum))) != header_.headerChecksum)
    fail("header", "checksum mismatch: the header is corrupt");
  if (header_.flags != 0) fail("header", "unknown flags " + str(header_.flags));
  if (header_.depth < uint32_t(kMinDepth) || header_.depth > uint32_t(kMaxDepth))
    fail("header", "depth " + str(header_.depth) + " outside [" + str(kMinDepth) + ", " +
                       str(kMaxDepth) + "]");
  if (!transform().isValid())
    fail("header", "world transform is not finite or voxel size is not positive");
  const uint32_t levels = header_.depth - 1;
  if (header_.sectionCount != levels + 1)
    fail("header", str(header_.sectionCount) + " sections, depth " + str(header_.depth) +
                       " needs " + str(levels + 1) + " (" + str(levels) + " levels and metadata)");

  // Steps 9-17 for every entry; 18 (and 14, the padding) for the metadata only.
  const uint64_t tableBytes = uint64_t{header_.sectionCount} * sizeof(SectionEntry);
  if (size < kTableOffset + tableBytes)
    fail("section table", "file is truncated: " + str(size) + " bytes, the table ends at byte " +
                              str(kTableOffset + tableBytes));
  const auto tableSpan = source_->read(kTableOffset, tableBytes);
  if (checksum(tableSpan) != header_.tableChecksum)
    fail("section table", "checksum mismatch: the section table is corrupt");
  table_.resize(header_.sectionCount);
  std::memcpy(table_.data(), tableSpan.data(), tableBytes);
  for (int i = 0; i < int(table_.size()); ++i) {
    const SectionEntry& e = table_[i];
    const std::string where = sectionName(i);
    const uint32_t kind = i + 1 < int(levels)    ? kInteriorLevel
                          : i + 1 == int(levels) ? kLeafLevel
                                                 : kMetadata;
    if (e.kind != kind || e.level != (kind == kMetadata ? 0u : uint32_t(i)))
      fail(where, "kind " + str(e.kind) + " level " + str(e.level) + " where kind " + str(kind) +
                      " is expected (levels root first, then metadata)");
    const uint64_t start = previousEnd(i);
    const uint64_t expected =
        (start + kSectionAlignment - 1) / kSectionAlignment * kSectionAlignment;
    if (e.offset != expected)
      fail(where, "offset " + str(e.offset) + " where " + str(expected) +
                      " is expected (sections are packed in table order, 8-byte aligned)");
    if (expected > size) fail(where, "file is truncated before the section starts");
    if (e.length > size - e.offset)
      fail(where, "file is truncated: the section of " + str(e.length) + " bytes starts at byte " +
                      str(e.offset) + " of a " + str(size) + "-byte file");
    if (kind != kMetadata && e.length == 0) fail(where, "the level is empty");
    if (kind == kMetadata && e.itemCount != e.length)
      fail(where, "item count " + str(e.itemCount) + " differs from the length " + str(e.length));
    if (kind == kMetadata && e.length > kMaxMetadataBytes)
      fail(where, "metadata of " + str(e.length) + " bytes is larger than the limit of " +
                      str(kMaxMetadataBytes));
    const uint64_t unit = kind == kInteriorLevel ? 4 : kind == kLeafLevel ? 8 : 1;
    if (e.length % unit != 0)
      fail(where, "length " + str(e.length) + " is not a multiple of " + str(unit));
  }
  if (sectionEnd(int(levels)) != size)
    fail("end of file", str(size - sectionEnd(int(levels))) + " bytes follow the last section");

  const int m = int(levels);
  const auto metadata =
      checkSection(m, source_->read(previousEnd(m), sectionEnd(m) - previousEnd(m)));
  metadata_.assign(reinterpret_cast<const char*>(metadata.data()), metadata.size());
  if (const std::string fault = metadataFault(metadata_); !fault.empty())
    fail(sectionName(m), fault);
  view_.depth = depth();
  // Never reallocated: a thread may walk the levels loaded while another loads more.
  view_.interior.reserve(levelCount());
  source_->throwIfChanged();
}

WorldTransform LevelReader::transform() const {
  return {{header_.origin[0], header_.origin[1], header_.origin[2]}, header_.voxelSize};
}

std::vector<uint64_t> LevelReader::nodesPerLevel() const {
  std::vector<uint64_t> nodes;
  for (int l = 0; l < levelCount(); ++l) nodes.push_back(table_[l].itemCount);
  return nodes;
}

uint64_t LevelReader::prefixBytes(int count) const { return sectionEnd(count - 1); }

std::span<const uint8_t> LevelReader::checkSection(int index,
                                                   std::span<const uint8_t> fromPreviousEnd) const {
  const SectionEntry& e = table_[index];
  const uint64_t start = previousEnd(index);
  for (uint64_t at = start; at < e.offset; ++at)
    if (fromPreviousEnd[at - start] != 0)
      fail(sectionName(index), "padding byte " + str(at) + " before the section is not zero");
  const auto section = fromPreviousEnd.subspan(e.offset - start, e.length);
  if (checksum(section) != e.checksum)
    fail(sectionName(index), "checksum mismatch: the section is corrupt");
  return section;
}

void LevelReader::load(int count) {
  if (count < 1 || count > levelCount())
    throw Error(ErrorKind::Usage, name_ + ": levels 0 to " + std::to_string(count - 1) +
                                      " asked for; the file has " + std::to_string(levelCount()));
  if (count <= loaded_) return;
  // One read for all the new levels: one range request over HTTP.
  const uint64_t from = previousEnd(loaded_);
  auto bytes = source_->read(from, sectionEnd(count - 1) - from);
  if (source_->mayChange()) {
    // The walkers trust what was validated: a file rewritten in place must
    // not change it under them, so validate and keep a copy.
    std::vector<uint64_t>& copy = copies_.emplace_back((bytes.size() + 7) / 8);
    std::memcpy(copy.data(), bytes.data(), bytes.size());
    bytes = {reinterpret_cast<const uint8_t*>(copy.data()), bytes.size()};
  }
  for (int l = loaded_; l < count; ++l) {
    const auto section = checkSection(l, bytes.subspan(previousEnd(l) - from));
    if (l + 1 < levelCount()) {
      checkInterior(l, {reinterpret_cast<const uint32_t*>(section.data()), section.size() / 4});
    } else {
      checkLeaves(l, {reinterpret_cast<const uint64_t*>(section.data()), section.size() / 8});
    }
    if (l > 0) checkReferences(l);
    loaded_ = l + 1;
  }
  if (loaded_ == levelCount()) {
    starts_ = {};
    const uint64_t voxels = countTree(view_).voxels;
    if (voxels != header_.voxelCount)
      fail("header", "voxel count " + str(header_.voxelCount) + " differs from the " + str(voxels) +
                         " voxels the levels hold");
  }
  source_->throwIfChanged();
}

void LevelReader::checkInterior(int level, std::span<const uint32_t> words) {
  const std::string where = sectionName(level);
  std::vector<uint64_t> starts((words.size() + 63) / 64, 0);
  uint64_t nodes = 0;
  for (size_t at = 0; at < words.size(); ++nodes) {
    const std::string node = "node " + str(nodes) + " (word " + str(at) + ")";
    if (words[at] >> 8 != 0) fail(where, node + ": reserved header bits are set");
    const uint32_t mask = childMaskOf(words[at]);
    if (mask == 0) fail(where, node + " has no children");
    const size_t length = 1 + std::popcount(mask);
    if (length > words.size() - at) fail(where, node + " runs past the end of the level");
    starts[at >> 6] |= uint64_t{1} << (at & 63);
    at += length;
  }
  if (nodes != table_[level].itemCount)
    fail(where,
         "holds " + str(nodes) + " nodes, the section table says " + str(table_[level].itemCount));
  if (level == 0 && nodes != 1)
    fail(where, "the root level holds " + str(nodes) + " nodes instead of 1");
  view_.interior.push_back(words);
  starts_ = std::move(starts);  // the references of the level above are checked against it next
}

void LevelReader::checkLeaves(int level, std::span<const uint64_t> leaves) {
  const std::string where = sectionName(level);
  if (leaves.size() != table_[level].itemCount)
    fail(where, "holds " + str(leaves.size()) + " leaves, the section table says " +
                    str(table_[level].itemCount));
  for (size_t i = 0; i < leaves.size(); ++i)
    if (leaves[i] == 0) fail(where, "leaf " + str(i) + " is empty");
  view_.leaves = leaves;
}

void LevelReader::checkReferences(int level) const {
  const int parent = level - 1;
  const std::string where = sectionName(parent);
  const bool childIsLeaf = level + 1 == levelCount();
  const uint64_t childSize = childIsLeaf ? view_.leaves.size() : view_.interior[level].size();
  const auto words = view_.interior[parent];
  uint64_t node = 0;
  for (size_t at = 0; at < words.size(); ++node) {
    const int children = std::popcount(childMaskOf(words[at]));
    for (int c = 0; c < children; ++c) {
      const uint32_t ref = words[at + 1 + c];
      if (ref >= childSize)
        fail(where, "node " + str(node) + ": child reference " + str(ref) +
                        " is out of range (level " + str(level) + " has " + str(childSize) +
                        (childIsLeaf ? " leaves)" : " words)"));
      if (!childIsLeaf && !(starts_[ref >> 6] >> (ref & 63) & 1))
        fail(where, "node " + str(node) + ": child reference " + str(ref) +
                        " does not point to the start of a node of level " + str(level));
    }
    at += 1 + children;
  }
}

}  // namespace svodag::python
