#pragma once
// Reading and writing .svdag files. The writer is atomic (temporary file,
// fsync, rename); the reader memory-maps the file and validates every byte it
// will trust before it returns, so a truncated, corrupt or hostile file is a
// svodag::Error (kind Format) naming the file, the section and the fault.
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/dag.h"
#include "core/world.h"
#include "formats/file_mapping.h"

namespace svodag {

class ColourAttribute;  // formats/colour_attribute.h
class SvdagPrefix;      // formats/svdag_prefix.h

struct SvdagContents {
  DagView dag;  // views into the bytes that were parsed
  WorldTransform transform;
  uint64_t voxelCount = 0;
  std::string metadataJson;
  std::vector<uint64_t> levelChecksums;  // XXH3-64 of each level section, root first
  // Every section as validated, in the table's order, with its XXH3-64: what
  // SvdagFile::throwIfContentChanged hashes again.
  std::vector<std::span<const uint8_t>> sections;
  std::vector<uint64_t> sectionChecksums;
  uint64_t fileBytes = 0;
  // XXH3-64 of the header, which holds the table's checksum, which holds
  // every section's: the identity of the whole file's content.
  uint64_t headerChecksum = 0;
  // A version-2 file holds compact levels (formats/compact.h): `symmetryGroup`
  // is its group's size, and `dag` views `decoded`, the plain DAG of the same
  // voxels. 0 and empty for a version-1 file, whose `dag` views the bytes.
  int symmetryGroup = 0;
  std::shared_ptr<const Dag> decoded;
  // A version-2 file's compact level sections, root first, leaves last
  // (validated): what render/compact_trace.h traces in place. Empty for version 1.
  std::vector<std::span<const uint8_t>> compactLevels;
  // The colour attribute (docs/format.md, section 16), validated; null when
  // the file has none. Views the file's bytes, as `dag` does.
  std::shared_ptr<const ColourAttribute> colour;
};

// Empty when `text` may be a .svdag's metadata (docs/format.md, section 6):
// UTF-8 without NUL, one JSON object with only whitespace after it, within
// the size, depth and item limits of svdag_layout.h; otherwise the fault.
// The reader and the writer both hold the metadata to it.
std::string metadataFault(std::string_view text);

// Validates `bytes` as a .svdag file (the prefix validator of
// formats/svdag_prefix.h over the whole file); `name` is used in error
// messages. A version-2 file's compact levels are validated either way; with
// `expandCompact` false they are not expanded to the plain DAG: `dag` then
// has the depth alone, and only `compactLevels` hold the voxels (what a
// tracer in place needs, render/compact_trace.h).
//
// `check` StructureOnly leaves out of a version-2 file's checks its canonical
// form and voxel count (section 14's re-encoding, most of an open's time):
// every structural check that makes a walk safe stays, and so do the
// checksums. For bytes another process validated whole, named by their header
// checksum, which the caller compares (svodag-serve's preview renderer: the
// catalogue validated the file). Not with `expandCompact`.
enum class CompactCheck { Whole, StructureOnly };
SvdagContents parseSvdag(std::span<const uint8_t> bytes, const std::string& name,
                         bool expandCompact = true, CompactCheck check = CompactCheck::Whole);
// The colour attribute of a colour file (prefix.colour()) whose plain DAG
// `dag` is validated: the directory and every colour section, `sections`
// indexed by table entry (checkSection gave them). parseSvdag and the
// Python level reader run it.
std::shared_ptr<const ColourAttribute> parseColour(
    const DagView& dag, const std::vector<std::span<const uint8_t>>& sections,
    const SvdagPrefix& prefix, const std::string& name);

// An open, validated file; the views in contents() live as long as it does.
class SvdagFile {
 public:
  static SvdagFile open(const std::string& path, bool expandCompact = true);
  // open, from a private copy of the file read into memory, not a mapping:
  // for readers that walk the plain DAG without bounds on its references
  // (stats, export --vdb), which a rewrite in place after the validation
  // would lead out of their arrays. What they read is what was validated,
  // whatever happens to the file; the copy costs the file's size.
  // `beforeCopy`, given the size of the file as opened (never of its path,
  // which may lead elsewhere by then), throws to refuse the copy.
  static SvdagFile read(const std::string& path, bool expandCompact = true,
                        const std::function<void(uint64_t bytes)>& beforeCopy = {});
  // The file open as `fd` (mapped; the caller keeps and closes `fd`), so the
  // bytes validated are those of the inode the caller opened, whatever
  // happens to its path; `name` names it in errors.
  static SvdagFile openDescriptor(int fd, const std::string& name, bool expandCompact = true,
                                  CompactCheck check = CompactCheck::Whole);
  SvdagFile(SvdagFile&&) noexcept;
  SvdagFile& operator=(SvdagFile&&) noexcept;
  ~SvdagFile();

  const SvdagContents& contents() const { return contents_; }
  const std::string& path() const { return path_; }
  // The file's bytes (the mapping): offsets of the views in contents().
  std::span<const uint8_t> bytes() const {
    if (!copy_.empty()) return {reinterpret_cast<const uint8_t*>(copy_.data()), size_t(copyBytes_)};
    return {mapping_.data(), size_t(mapping_.size())};
  }
  // Error(Io) when the file was cut short or rewritten since it was opened:
  // what was read from it since then is not to be trusted (FileMapping).
  void throwIfChanged() const { mapping_.throwIfChanged(); }
  // throwIfChanged, then every section hashed again against the checksum
  // validated: a rewrite in place that kept the file's size and
  // modification time (`touch -r`, a timestamp coarser than the rewrite,
  // `rsync --inplace --times` from a source of the same size and time),
  // which throwIfChanged cannot see. For a reader that writes what it read
  // from the mapped sections (info, stats, export, render): one XXH3 pass
  // over the file, about 20 ms for 200 MB.
  void throwIfContentChanged() const;

 private:
  SvdagFile() = default;
  std::string path_;
  FileMapping mapping_;
  std::vector<uint64_t> copy_;  // read()'s bytes (8-byte aligned, as sections are read)
  uint64_t copyBytes_ = 0;
  SvdagContents contents_;
};

// One level of a DAG to be written, root first: interior words (u32) or, for
// the last level, leaf masks (u64); in memory, or in a file of raw bytes
// (the out-of-core merge writes its levels to files).
struct LevelSource {
  std::span<const uint8_t> bytes;  // used when `file` is empty
  std::string file;
  uint64_t nodes = 0;
};
// The level's size in bytes, in memory or on disk.
uint64_t levelByteCount(const LevelSource& level);

// The colours of one octree level (0 = the root cell .. depth = the voxels),
// in the Morton order of the level's occupied cells: one 3-byte sRGB triple
// (formats/mesh/surface_colour.h's Srgb8) per cell, in memory or in a file
// of raw triples. What the build hands the writer (docs/colour.md).
struct ColourLevelSource {
  std::span<const uint8_t> bytes;  // used when `file` and `coded` are empty
  std::string file;
  uint64_t cells = 0;
  // Or the level's data section (kind 8) as a reader validated it, copied as
  // is (`svodag convert`): its encoding and error must be the write's.
  std::span<const uint8_t> coded = {};
};

// Writes a .svdag atomically from levels that the caller vouches are a
// minimal canonical DAG of `voxelCount` voxels (the merge builds them so;
// `svodag verify` checks it). The bytes are those writeSvdag gives for the
// same DAG. File levels are read once: hashed while copied, the header and
// table written last. Returns the header checksum (SvdagContents::headerChecksum).
struct WriteOptions {
  bool flushToDisk = true;             // see AtomicFileWriter (formats/file_io.h)
  std::function<void()> afterSection;  // after each section (progress, fault injection)
  // Once every byte is written, before the file is renamed into place: its
  // header checksum and size (a build journals them there).
  std::function<void(uint64_t headerChecksum, uint64_t bytes)> beforeRename;
  // 0: version 1, plain levels; 8 or 48: version 2, compact levels of that
  // group, given as bytes (writeCompactSvdag in formats/compact.h).
  int symmetryGroup = 0;
  // Empty, or depth + 1 levels of colours: written as the colour attribute
  // (docs/format.md, section 16) with each channel within `colourMaxError`
  // of these values (0: lossless).
  std::vector<ColourLevelSource> colourLevels = {};
  int colourMaxError = 0;
};
uint64_t writeSvdagLevels(const std::string& path, int depth,
                          const std::vector<LevelSource>& levels, const WorldTransform& transform,
                          uint64_t voxelCount, const std::string& metadataJson,
                          const WriteOptions& write = {});

// Writes the DAG atomically. `metadataJson` must be a JSON object; the
// writer refuses an empty DAG and a non-canonical one.
uint64_t writeSvdag(const std::string& path, const DagView& dag, const WorldTransform& transform,
                    const std::string& metadataJson, const WriteOptions& write = {});

}  // namespace svodag
