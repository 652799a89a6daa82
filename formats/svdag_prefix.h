#pragma once
// The one validator of a .svdag read from its start (docs/format.md, section
// 7, and section 14 for version 2): the header, the section table, then the
// levels 0, 1, ... one at a time, each checked as far as the bytes read so
// far allow, so that a prefix (header, table, levels 0..l) is a validated
// coarse level of detail. parseSvdag (formats/svdag.h) runs it over a whole
// file; the Python package's level reader over the pages of a mapping or the
// ranges of an HTTP server, loading only the levels asked for.
//
// Faults are Error (kind Format) "<name>: <where>: <fault>", the same
// wherever the bytes come from.
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/dag.h"
#include "core/symmetry.h"
#include "core/world.h"
#include "formats/compact.h"
#include "formats/svdag_layout.h"

namespace svodag {

// One entry of the section table as the depth and the colour fix it
// (docs/format.md, sections 4 and 13).
struct ExpectedSection {
  uint32_t kind = 0;
  uint32_t level = 0;
};
// Without colour: the levels (plain, or compact), then the metadata. With
// colour (version 2, plain or compact levels; section 16): the directory, then per DAG
// level l its level section, its count section (1 <= l <= depth-3) and the
// colour of the octree levels its masks give (l = 0: levels 0 and 1; the
// leaf level: depth-1 and depth; else l+1), then the metadata. So a prefix
// that ends with level l's sections holds levels 0..l coloured.
std::vector<ExpectedSection> sectionLayout(int depth, bool colour, bool compact);

class SvdagPrefix {
 public:
  // Steps 1-8 and the table's size: `header` is the file's first
  // min(fileBytes, 80) bytes. Afterwards the caller may read the table,
  // [kTableOffset, tableEnd()), which lies within the file.
  SvdagPrefix(std::span<const uint8_t> header, uint64_t fileBytes, std::string name);

  const std::string& name() const { return name_; }
  const svdag::FileHeader& header() const { return header_; }
  // Version 2 is compact levels, plain levels with colour, or compact
  // levels with colour (section 13): a colour file's level 0 entry tells
  // which, so compact() holds once readTable has run.
  bool compact() const { return compact_levels_; }
  bool colour() const { return colour_; }
  // The table entry of level `level` (its index, without colour) and each entry's place.
  int levelEntry(int level) const { return levelEntries_[size_t(level)]; }
  const ExpectedSection& expected(int index) const { return layout_[size_t(index)]; }
  int depth() const { return int(header_.depth); }
  int levelCount() const { return depth() - 1; }  // interior levels and the leaf level
  int sectionCount() const { return int(header_.sectionCount); }
  int metadataEntry() const { return sectionCount() - 1; }  // the last, with colour or without
  WorldTransform transform() const;
  uint64_t tableEnd() const;

  // The table's checksum; its entries are then entry(i), checked by checkEntry.
  void readTable(std::span<const uint8_t> table);
  const svdag::SectionEntry& entry(int index) const { return table_[size_t(index)]; }
  // Steps 9-17 for entry `index`: kind, level, offset, length within the
  // file, item count; afterwards [previousEnd(index), sectionEnd(index))
  // lies within the file.
  void checkEntry(int index) const;
  // After every entry: no byte follows the last section.
  void checkEnd() const;
  // Where section `index`'s padding starts: the table's end, or the end of the section before.
  uint64_t previousEnd(int index) const;
  uint64_t sectionEnd(int index) const { return entry(index).offset + entry(index).length; }
  // Its padding (zero) and checksum; `fromPreviousEnd` are the bytes
  // [previousEnd(index), sectionEnd(index)). Returns the section's bytes.
  std::span<const uint8_t> checkSection(int index, std::span<const uint8_t> fromPreviousEnd) const;
  // The metadata section's text, checked (metadataFault).
  std::string checkMetadata(std::span<const uint8_t> section) const;

  // Levels levelsAdded() .. levelsAdded() + sections.size() - 1
  // (checkSection gave them; 8-byte aligned; the bytes must outlive this
  // object): their node structure and the references of the level above
  // each into it. On a fault none of them is added.
  void addLevels(std::span<const std::span<const uint8_t>> sections);
  int levelsAdded() const { return added_; }
  // Once every level is added: the checks of the whole DAG (a version-2
  // file's canonical form, section 14) and the voxel count (step 29).
  // Returns a version-2 file's reduced DAG, nullopt for version 1.
  std::optional<SymDag> checkWhole();

  // Version 1: the levels added so far, in place (the leaves once added).
  const DagView& plainLevels() const { return plain_; }
  // Version 2: the compact level sections added so far, root first; and
  // the file's group size, once level 0 is added.
  const std::vector<std::span<const uint8_t>>& compactLevels() const { return compactLevels_; }
  int symmetryGroup() const { return compact_.group(); }

 private:
  [[noreturn]] void fail(const std::string& where, const std::string& fault) const;
  std::string sectionName(int index) const;
  void addPlainLevel(int level, std::span<const uint8_t> section);
  void addCompactLevel(int level, std::span<const uint8_t> section);
  void checkPlainReferences(int level) const;  // of level-1 into level

  std::string name_;
  uint64_t fileBytes_ = 0;
  bool colour_ = false;
  bool compact_levels_ = false;
  std::vector<ExpectedSection> layout_;
  std::vector<int> levelEntries_;
  svdag::FileHeader header_{};
  std::vector<svdag::SectionEntry> table_;
  int added_ = 0;
  DagView plain_;
  std::vector<std::span<const uint8_t>> compactLevels_;
  CompactStructure compact_;  // version 2: the levels' structure, one owner
  // Bit i set when word i of the last interior level added (version 1)
  // starts a node: what the references into it must hit.
  std::vector<uint64_t> starts_;
};

// Steps 1-19 over a whole file in memory (`file`, 8-byte aligned), for a
// `prefix` made of its first bytes: the table, each entry and its section,
// nothing after the last. Returns the sections' bytes, by table entry.
std::vector<std::span<const uint8_t>> checkSections(SvdagPrefix& prefix,
                                                    std::span<const uint8_t> file);

}  // namespace svodag
