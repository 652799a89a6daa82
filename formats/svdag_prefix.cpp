#include "formats/svdag_prefix.h"

#include <xxhash.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>

#include "core/error.h"
#include "formats/colour_attribute.h"
#include "formats/compact.h"
#include "formats/svdag.h"

namespace svodag {

using namespace svdag;

namespace {

uint64_t checksum(std::span<const uint8_t> bytes) {
  return XXH3_64bits(bytes.data(), bytes.size());
}
std::string str(uint64_t v) { return std::to_string(v); }

uint64_t alignUp(uint64_t at) {
  return (at + kSectionAlignment - 1) / kSectionAlignment * kSectionAlignment;
}

bool bitSet(const std::vector<uint64_t>& bits, uint64_t i) { return bits[i >> 6] >> (i & 63) & 1; }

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

bool isLevelKind(uint32_t kind) {
  return kind == kInteriorLevel || kind == kLeafLevel || kind == kCompactInteriorLevel ||
         kind == kCompactLeafLevel;
}

}  // namespace

std::vector<ExpectedSection> sectionLayout(int depth, bool colour, bool compact) {
  std::vector<ExpectedSection> out;
  if (colour) out.push_back({colourfile::kDirectory, 0});
  const int leafLevel = depth - 2;
  for (int l = 0; l <= leafLevel; ++l) {
    const uint32_t kind = l < leafLevel ? (compact ? kCompactInteriorLevel : kInteriorLevel)
                                        : (compact ? kCompactLeafLevel : kLeafLevel);
    out.push_back({kind, uint32_t(l)});
    if (!colour) continue;
    if (l >= 1 && l <= depth - 3) out.push_back({colourfile::kCounts, uint32_t(l)});
    const int first = l == 0 ? 0 : l + 1, last = l == leafLevel ? depth : l + 1;
    for (int k = first; k <= last; ++k) out.push_back({colourfile::kData, uint32_t(k)});
  }
  out.push_back({kMetadata, 0});
  return out;
}

SvdagPrefix::SvdagPrefix(std::span<const uint8_t> header, uint64_t fileBytes, std::string name)
    : name_(std::move(name)), fileBytes_(fileBytes) {
  if (fileBytes < sizeof(FileHeader))
    fail("header", "file is truncated: " + str(fileBytes) + " bytes, the header alone needs " +
                       str(sizeof(FileHeader)));
  std::memcpy(&header_, header.data(), sizeof header_);
  if (std::memcmp(header_.magic, kMagic, sizeof kMagic) != 0) {
    const bool textMode = header[1] == 'S' && header[2] == 'V' && header[3] == 'D';
    fail("header", textMode ? "wrong magic bytes: the file was altered by a text-mode transfer "
                              "(line endings or 8th bit)"
                            : "wrong magic bytes: not a .svdag file");
  }
  // The version comes before the checksum: a later version may lay out its
  // header differently, and "unknown version" is the useful message then.
  if (header_.version != kVersion && header_.version != kVersionCompact)
    fail("header", "unknown version " + str(header_.version) + " (this reader knows versions " +
                       str(kVersion) + " and " + str(kVersionCompact) + ")");
  if (checksum(header.first(offsetof(FileHeader, headerChecksum))) != header_.headerChecksum)
    fail("header", "checksum mismatch: the header is corrupt");
  if (header_.flags != 0) fail("header", "unknown flags " + str(header_.flags));
  if (header_.depth < uint32_t(kMinDepth) || header_.depth > uint32_t(kMaxDepth))
    fail("header", "depth " + str(header_.depth) + " outside [" + str(kMinDepth) + ", " +
                       str(kMaxDepth) + "]");
  if (!transform().isValid())
    fail("header", "world transform is not finite or voxel size is not positive");
  const uint32_t levels = header_.depth - 1;
  const bool version2 = header_.version == kVersionCompact;
  const uint32_t withColour = uint32_t(sectionLayout(depth(), true, false).size());
  colour_ = version2 && header_.sectionCount == withColour;
  if (header_.sectionCount != levels + 1 && !colour_)
    fail("header", str(header_.sectionCount) + " sections, depth " + str(header_.depth) +
                       " needs " + str(levels + 1) + " (" + str(levels) + " levels and metadata)" +
                       (version2 ? ", or " + str(withColour) + " with colour" : ""));
  compact_levels_ = version2 && !colour_;
  layout_ = sectionLayout(depth(), colour_, compact_levels_);
  for (size_t i = 0; i < layout_.size(); ++i)
    if (isLevelKind(layout_[i].kind)) levelEntries_.push_back(int(i));
  if (fileBytes < tableEnd())
    fail("section table", "file is truncated: " + str(fileBytes) +
                              " bytes, the table ends at byte " + str(tableEnd()));
  plain_.depth = depth();
  // Never reallocated: a reader may walk the levels added while another adds more.
  plain_.interior.reserve(size_t(levelCount()));
  compactLevels_.reserve(size_t(levelCount()));
  compact_ = CompactStructure(depth(), name_);
}

void SvdagPrefix::fail(const std::string& where, const std::string& fault) const {
  throw Error(ErrorKind::Format, name_ + ": " + where + ": " + fault);
}

std::string SvdagPrefix::sectionName(int index) const {
  const std::string s = "section " + str(uint64_t(index));
  const ExpectedSection& e = layout_[size_t(index)];
  const std::string level = str(e.level);
  switch (e.kind) {
    case kInteriorLevel:
    case kCompactInteriorLevel:
      return s + " (interior level " + level + ")";
    case kLeafLevel:
    case kCompactLeafLevel:
      return s + " (leaf level " + level + ")";
    case colourfile::kDirectory:
      return s + " (attribute directory)";
    case colourfile::kCounts:
      return s + " (colour counts of level " + level + ")";
    case colourfile::kData:
      return s + " (colour level " + level + ")";
    default:
      return s + " (metadata)";
  }
}

WorldTransform SvdagPrefix::transform() const {
  return {{header_.origin[0], header_.origin[1], header_.origin[2]}, header_.voxelSize};
}

uint64_t SvdagPrefix::tableEnd() const {
  return kTableOffset + uint64_t{header_.sectionCount} * sizeof(SectionEntry);
}

void SvdagPrefix::readTable(std::span<const uint8_t> table) {
  if (checksum(table) != header_.tableChecksum)
    fail("section table", "checksum mismatch: the section table is corrupt");
  table_.resize(header_.sectionCount);
  if (!table.empty()) std::memcpy(table_.data(), table.data(), table.size());
  // A colour file's levels are all plain or all compact, as its level 0 says
  // (entry 1); checkEntry then holds every entry to that layout.
  if (colour_ && table_[1].kind == kCompactInteriorLevel) {
    compact_levels_ = true;
    layout_ = sectionLayout(depth(), true, true);
  }
}

uint64_t SvdagPrefix::previousEnd(int index) const {
  return index == 0 ? tableEnd() : sectionEnd(index - 1);
}

void SvdagPrefix::checkEntry(int index) const {
  const SectionEntry& e = entry(index);
  const std::string where = sectionName(index);
  const uint32_t kind = layout_[size_t(index)].kind;
  const uint32_t level = layout_[size_t(index)].level;
  if (e.kind != kind || e.level != level)
    fail(where, "kind " + str(e.kind) + " level " + str(e.level) + " where kind " + str(kind) +
                    (colour_ ? " level " + str(level) +
                                   " is expected (the directory, then each level with its colour, "
                                   "then metadata)"
                             : " is expected (levels root first, then metadata)"));
  // Sections follow each other with the least padding that aligns them, and
  // the padding is zero: every byte of a valid file is checked.
  const uint64_t expected = alignUp(previousEnd(index));
  if (e.offset != expected)
    fail(where, "offset " + str(e.offset) + " where " + str(expected) +
                    " is expected (sections are packed in table order, 8-byte aligned)");
  if (expected > fileBytes_) fail(where, "file is truncated before the section starts");
  if (e.length > fileBytes_ - e.offset)
    fail(where, "file is truncated: the section of " + str(e.length) + " bytes starts at byte " +
                    str(e.offset) + " of a " + str(fileBytes_) + "-byte file");
  if (isLevelKind(kind) && e.length == 0) fail(where, "the level is empty");
  if (kind == kMetadata && e.itemCount != e.length)
    fail(where, "item count " + str(e.itemCount) + " differs from the length " + str(e.length));
  // Before its bytes are hashed or copied.
  if (kind == kMetadata && e.length > kMaxMetadataBytes)
    fail(where, "metadata of " + str(e.length) + " bytes is larger than the limit of " +
                    str(kMaxMetadataBytes));
  const uint64_t unit = kind == kInteriorLevel                            ? 4
                        : kind == kLeafLevel || kind == kCompactLeafLevel ? 8
                        : kind == colourfile::kDirectory                  ? 8
                                                                          : 1;
  if (e.length % unit != 0)
    fail(where, "length " + str(e.length) + " is not a multiple of " + str(unit));
}

void SvdagPrefix::checkEnd() const {
  const uint64_t end = sectionEnd(sectionCount() - 1);
  if (end != fileBytes_)
    fail("end of file", str(fileBytes_ - end) + " bytes follow the last section");
}

std::span<const uint8_t> SvdagPrefix::checkSection(int index,
                                                   std::span<const uint8_t> fromPreviousEnd) const {
  const SectionEntry& e = entry(index);
  const uint64_t start = previousEnd(index);
  for (uint64_t at = start; at < e.offset; ++at)
    if (fromPreviousEnd[at - start] != 0)
      fail(sectionName(index), "padding byte " + str(at) + " before the section is not zero");
  const auto section = fromPreviousEnd.subspan(e.offset - start, e.length);
  if (checksum(section) != e.checksum)
    fail(sectionName(index), "checksum mismatch: the section is corrupt");
  return section;
}

std::string SvdagPrefix::checkMetadata(std::span<const uint8_t> section) const {
  std::string text(reinterpret_cast<const char*>(section.data()), section.size());
  if (const std::string fault = metadataFault(text); !fault.empty())
    fail(sectionName(sectionCount() - 1), fault);
  return text;
}

void SvdagPrefix::addLevels(std::span<const std::span<const uint8_t>> sections) {
  const int first = added_;
  if (first + int(sections.size()) > levelCount())
    throw Error(ErrorKind::Internal, name_ + ": more levels added than the file has");
  try {
    // A version-2 level's prefix first, all of them: a group byte that
    // differs is named as such, before the nodes it would misread.
    if (compact())
      for (size_t i = 0; i < sections.size(); ++i)
        if (first + int(i) + 1 < levelCount()) compact_.checkPrefix(first + int(i), sections[i]);
    for (size_t i = 0; i < sections.size(); ++i) {
      if (compact())
        addCompactLevel(first + int(i), sections[i]);
      else
        addPlainLevel(first + int(i), sections[i]);
      added_ = first + int(i) + 1;
    }
  } catch (...) {
    // As before the call: asked again, the levels are checked again and fail again.
    added_ = first;
    plain_.interior.resize(std::min(plain_.interior.size(), size_t(first)));
    if (first < levelCount()) plain_.leaves = {};
    compactLevels_.resize(std::min(compactLevels_.size(), size_t(first)));
    throw;
  }
}

// Version 1 (section 7, steps 20-28).
void SvdagPrefix::addPlainLevel(int level, std::span<const uint8_t> section) {
  const std::string where = sectionName(levelEntry(level));
  const uint64_t items = entry(levelEntry(level)).itemCount;
  if (level + 1 == levelCount()) {
    const std::span<const uint64_t> leaves(reinterpret_cast<const uint64_t*>(section.data()),
                                           section.size() / 8);
    if (leaves.size() != items)
      fail(where, "holds " + str(leaves.size()) + " leaves, the section table says " + str(items));
    for (size_t i = 0; i < leaves.size(); ++i)
      if (leaves[i] == 0) fail(where, "leaf " + str(i) + " is empty");
    plain_.leaves = leaves;
  } else {
    const std::span<const uint32_t> words(reinterpret_cast<const uint32_t*>(section.data()),
                                          section.size() / 4);
    std::vector<uint64_t> starts((words.size() + 63) / 64, 0);
    uint64_t nodes = 0;
    for (size_t at = 0; at < words.size(); ++nodes) {
      // Named only when it fails: a string per node was a tenth of opening a file.
      const auto node = [&] { return "node " + str(nodes) + " (word " + str(at) + ")"; };
      if (words[at] >> 8 != 0) fail(where, node() + ": reserved header bits are set");
      const uint32_t mask = childMaskOf(words[at]);
      if (mask == 0) fail(where, node() + " has no children");
      const size_t length = 1 + std::popcount(mask);
      if (length > words.size() - at) fail(where, node() + " runs past the end of the level");
      starts[at >> 6] |= uint64_t{1} << (at & 63);
      at += length;
    }
    if (nodes != items)
      fail(where, "holds " + str(nodes) + " nodes, the section table says " + str(items));
    if (level == 0 && nodes != 1)
      fail(where, "the root level holds " + str(nodes) + " nodes instead of 1");
    plain_.interior.push_back(words);
    starts_ = std::move(starts);  // the references into this level must hit it
    if (level > 0) checkPlainReferences(level);
    return;
  }
  if (level > 0) checkPlainReferences(level);
}

void SvdagPrefix::checkPlainReferences(int level) const {
  const int parent = level - 1;
  const std::string where = sectionName(levelEntry(parent));
  const bool childIsLeaf = level + 1 == levelCount();
  const uint64_t childSize = childIsLeaf ? plain_.leaves.size() : plain_.interior[level].size();
  const auto words = plain_.interior[size_t(parent)];
  uint64_t node = 0;
  for (size_t at = 0; at < words.size(); ++node) {
    const int children = std::popcount(childMaskOf(words[at]));
    for (int c = 0; c < children; ++c) {
      const uint32_t ref = words[at + 1 + c];
      if (ref >= childSize)
        fail(where, "node " + str(node) + ": child reference " + str(ref) +
                        " is out of range (level " + str(uint64_t(level)) + " has " +
                        str(childSize) + (childIsLeaf ? " leaves)" : " words)"));
      if (!childIsLeaf && !bitSet(starts_, ref))
        fail(where, "node " + str(node) + ": child reference " + str(ref) +
                        " does not point to the start of a node of level " + str(uint64_t(level)));
    }
    at += 1 + children;
  }
}

// Version 2 (section 14): what a walk of levels 0..level needs, checked by
// compact_ (formats/compact.h), the one owner of the structure; the
// canonical form needs every level (checkWhole).
void SvdagPrefix::addCompactLevel(int level, std::span<const uint8_t> section) {
  compact_.checkLevel(level, section, entry(levelEntry(level)).itemCount,
                      level > 0 ? compactLevels_[size_t(level) - 1] : std::span<const uint8_t>());
  compactLevels_.push_back(section);
}

std::optional<SymDag> SvdagPrefix::checkWhole() {
  if (added_ != levelCount())
    throw Error(ErrorKind::Internal,
                name_ + ": the whole DAG is checked before every level is added");
  std::optional<SymDag> reduced;
  uint64_t voxels = 0;
  if (compact()) {
    reduced = canonicalCompact(depth(), compactLevels_, name_);
    voxels = voxelsOf(*reduced);
  } else {
    voxels = countTree(plain_).voxels;
  }
  if (voxels != header_.voxelCount)
    fail("header", "voxel count " + str(header_.voxelCount) + " differs from the " + str(voxels) +
                       " voxels the levels hold");
  return reduced;
}

std::vector<std::span<const uint8_t>> checkSections(SvdagPrefix& prefix,
                                                    std::span<const uint8_t> file) {
  prefix.readTable(file.subspan(svdag::kTableOffset, prefix.tableEnd() - svdag::kTableOffset));
  std::vector<std::span<const uint8_t>> sections;
  for (int i = 0; i < prefix.sectionCount(); ++i) {
    prefix.checkEntry(i);
    const uint64_t from = prefix.previousEnd(i);
    sections.push_back(prefix.checkSection(i, file.subspan(from, prefix.sectionEnd(i) - from)));
  }
  prefix.checkEnd();
  return sections;
}

}  // namespace svodag
