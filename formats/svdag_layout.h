#pragma once
// The on-disk layout of a .svdag file, version 1 (docs/format.md is the spec).
// These structs are written and read as raw little-endian bytes, so their
// sizes and field offsets are pinned below.
#include <bit>
#include <cstddef>
#include <cstdint>

namespace svodag::svdag {

static_assert(std::endian::native == std::endian::little,
              "the .svdag layout is read in place: little-endian hosts only");

// 0x89 catches 7-bit transfers; \r\n and \x1a\n catch text-mode conversions.
inline constexpr uint8_t kMagic[8] = {0x89, 'S', 'V', 'D', '\r', '\n', 0x1a, '\n'};
inline constexpr uint32_t kVersion = 1;
inline constexpr uint32_t kVersionCompact = 2;  // compact levels (docs/format.md, part II)

enum SectionKind : uint32_t {
  kInteriorLevel = 1,
  kLeafLevel = 2,
  kMetadata = 3,
  kCompactInteriorLevel = 4,  // version 2
  kCompactLeafLevel = 5,      // version 2
};

struct FileHeader {
  uint8_t magic[8];
  uint32_t version;
  uint32_t depth;
  uint32_t sectionCount;
  uint32_t flags;  // 0 in version 1
  double origin[3];
  double voxelSize;
  uint64_t voxelCount;
  uint64_t tableChecksum;   // XXH3-64 of the section table
  uint64_t headerChecksum;  // XXH3-64 of the header bytes before this field
};
static_assert(sizeof(FileHeader) == 80);
static_assert(offsetof(FileHeader, origin) == 24);
static_assert(offsetof(FileHeader, voxelCount) == 56);
static_assert(offsetof(FileHeader, headerChecksum) == 72);

struct SectionEntry {
  uint32_t kind;       // SectionKind
  uint32_t level;      // the level of a level section; 0 for metadata
  uint64_t offset;     // from the start of the file, a multiple of 8
  uint64_t length;     // bytes
  uint64_t itemCount;  // nodes of a level; bytes of metadata
  uint64_t checksum;   // XXH3-64 of the section's bytes
};
static_assert(sizeof(SectionEntry) == 40);
static_assert(offsetof(SectionEntry, offset) == 8);
static_assert(offsetof(SectionEntry, checksum) == 32);

inline constexpr uint64_t kTableOffset = sizeof(FileHeader);
inline constexpr uint64_t kSectionAlignment = 8;

// Bounds on the metadata section (docs/format.md, section 6): whoever reads
// the JSON holds it in memory and walks it recursively, so a file may not
// make that large, deep or numerous. Real metadata is a few hundred bytes,
// 3 levels and a few dozen values.
inline constexpr uint64_t kMaxMetadataBytes = uint64_t{4} << 20;
inline constexpr int kMaxMetadataDepth = 64;                      // nested objects and arrays
inline constexpr uint64_t kMaxMetadataItems = uint64_t{1} << 18;  // values and keys

}  // namespace svodag::svdag
