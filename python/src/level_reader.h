#pragma once
// A .svdag file (version 1 or 2) read level by level through the prefix
// validator of formats/svdag_prefix.h (docs/format.md, sections 7 and 14).
// Opening validates the header, the section table and the metadata; a level
// is validated (checksum, node structure, the references into it) only when
// it is first asked for, and with it every level above.
// So a coarse level of a large file touches only the pages before it, or,
// over HTTP, fetches only those bytes. The voxel count (step 29) is checked
// once the last level is loaded.
#include <cstdint>
#include <deque>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/dag.h"
#include "core/world.h"
#include "formats/colour_attribute.h"
#include "formats/file_mapping.h"
#include "formats/svdag_prefix.h"

namespace svodag::python {

// Where the file's bytes come from.
class ByteSource {
 public:
  virtual ~ByteSource() = default;
  virtual uint64_t size() const = 0;
  // The bytes [offset, offset + length) of the file, 8-byte aligned when
  // offset is; they stay valid as long as the source. The caller keeps
  // within size().
  virtual std::span<const uint8_t> read(uint64_t offset, uint64_t length) = 0;
  // Error(Io) when the file changed since it was opened.
  virtual void throwIfChanged() const {}
  // Whether bytes read may change afterwards (a mapping of a file others
  // may rewrite); the reader then keeps a copy of what it validates.
  virtual bool mayChange() const { return false; }
};

// A local file, memory-mapped: reading a range touches only its pages.
class MappedFileSource final : public ByteSource {
 public:
  explicit MappedFileSource(const std::string& path);
  uint64_t size() const override { return mapping_.size(); }
  std::span<const uint8_t> read(uint64_t offset, uint64_t length) override {
    return {mapping_.data() + offset, size_t(length)};
  }
  void throwIfChanged() const override { mapping_.throwIfChanged(); }
  bool mayChange() const override { return true; }

 private:
  FileMapping mapping_;
};

class LevelReader {
 public:
  // Validates the header, the table and the metadata (steps 1-19 and 30
  // for them); `name` names the file in errors (Error, kind Format).
  LevelReader(std::unique_ptr<ByteSource> source, std::string name);

  const std::string& name() const { return prefix_->name(); }
  int depth() const { return prefix_->depth(); }
  int levelCount() const { return prefix_->levelCount(); }  // interior levels and the leaf level
  WorldTransform transform() const { return prefix_->transform(); }
  uint64_t voxelCount() const { return prefix_->header().voxelCount; }
  uint64_t fileBytes() const { return source_->size(); }
  const std::string& metadataJson() const { return metadata_; }
  // A version-2 file: compact levels, reduced under symmetryGroup()
  // transforms (known once level 0 is loaded).
  bool compact() const { return prefix_->compact(); }
  int symmetryGroup() const { return prefix_->symmetryGroup(); }
  // Nodes (leaves for the last) per level, root first, as the table says.
  std::vector<uint64_t> nodesPerLevel() const;
  // The bytes a reader needs for levels 0 .. count-1: header, table, levels
  // (of a colour file with their colour sections, docs/format.md section 16).
  uint64_t prefixBytes(int count) const { return prefix_->sectionEnd(lastEntry(count)); }
  // A colour file (version 2 with the colour attribute).
  bool hasColour() const { return prefix_->colour(); }

  // Validates levels 0 .. count-1 (1 <= count <= levelCount()) that are not
  // yet, and every reference between them; the whole file when count is
  // levelCount(), its voxel count (and a compact file's canonical form, or
  // the colour attribute) included.
  void load(int count);
  int loaded() const { return prefix_->levelsAdded(); }
  // Levels 0 .. loaded()-1: the interior ones, and the leaves once loaded;
  // of a version-1 file as a DagView, of a version-2 file as its sections.
  const DagView& view() const { return prefix_->plainLevels(); }
  const std::vector<std::span<const uint8_t>>& compactLevels() const {
    return prefix_->compactLevels();
  }
  void throwIfChanged() const { source_->throwIfChanged(); }
  // A colour file's attribute, validated whole (ColourAttribute::parse needs
  // every level and colour section): by load(levelCount()), which must have run.
  const ColourAttribute& colour();

 private:
  void loadLevels(int loadedBefore, int count);  // load's reads and checks
  // The last table entry of the prefix of levels 0 .. count-1 (1 <= count <= levelCount()).
  int lastEntry(int count) const;
  // Runs a check of the prefix validator; a fault on a file that changed is its change.
  template <class Check>
  auto checked(Check&& check) const -> decltype(check());

  std::unique_ptr<ByteSource> source_;
  std::unique_ptr<SvdagPrefix> prefix_;  // the one validator (formats/svdag_prefix.h)
  std::string metadata_;
  std::deque<std::vector<uint64_t>> copies_;  // the levels validated, when the source may change
  std::vector<std::span<const uint8_t>> sections_;  // by table entry, once checksummed
  std::shared_ptr<const ColourAttribute> colour_;
};

}  // namespace svodag::python
