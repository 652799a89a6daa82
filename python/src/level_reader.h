#pragma once
// A .svdag file read level by level: the prefix reader of docs/format.md,
// section 7. Opening validates the header, the section table and the
// metadata; a level is validated (checksum, node structure, the references
// into it) only when it is first asked for, and with it every level above.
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
#include "formats/file_mapping.h"
#include "formats/svdag_layout.h"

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

  const std::string& name() const { return name_; }
  int depth() const { return int(header_.depth); }
  int levelCount() const { return depth() - 1; }  // interior levels and the leaf level
  WorldTransform transform() const;
  uint64_t voxelCount() const { return header_.voxelCount; }
  uint64_t fileBytes() const { return source_->size(); }
  const std::string& metadataJson() const { return metadata_; }
  // Nodes (leaves for the last) per level, root first, as the table says.
  std::vector<uint64_t> nodesPerLevel() const;
  // The bytes a reader needs for levels 0 .. count-1: header, table, levels.
  uint64_t prefixBytes(int count) const;

  // Validates levels 0 .. count-1 (1 <= count <= levelCount()) that are not
  // yet, and every reference between them; the whole file when count is
  // levelCount(), its voxel count included.
  void load(int count);
  int loaded() const { return loaded_; }
  // Levels 0 .. loaded()-1: the interior ones, and the leaves once loaded.
  const DagView& view() const { return view_; }
  void throwIfChanged() const { source_->throwIfChanged(); }

 private:
  [[noreturn]] void fail(const std::string& where, const std::string& fault) const;
  std::string sectionName(int index) const;
  uint64_t sectionEnd(int index) const { return table_[index].offset + table_[index].length; }
  // The end of the table for section 0, else the end of the section before.
  uint64_t previousEnd(int index) const;
  // Padding before section i (in `bytes`, which starts at previousEnd(i)) and its checksum.
  std::span<const uint8_t> checkSection(int index, std::span<const uint8_t> fromPreviousEnd) const;
  void checkInterior(int level, std::span<const uint32_t> words);
  void checkLeaves(int level, std::span<const uint64_t> leaves);
  void checkReferences(int level) const;  // of level-1 into level

  std::unique_ptr<ByteSource> source_;
  std::string name_;
  svdag::FileHeader header_{};
  std::vector<svdag::SectionEntry> table_;
  std::string metadata_;
  int loaded_ = 0;
  DagView view_;
  std::deque<std::vector<uint64_t>> copies_;  // the levels validated, when the source may change
  std::vector<uint64_t>
      starts_;  // bit w set when word w of the last loaded interior level starts a node
};

}  // namespace svodag::python
