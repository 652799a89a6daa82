#pragma once
// Reading and writing .svdag files. The writer is atomic (temporary file,
// fsync, rename); the reader memory-maps the file and validates every byte it
// will trust before it returns, so a truncated, corrupt or hostile file is a
// svodag::Error (kind Format) naming the file, the section and the fault.
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/dag.h"
#include "core/world.h"

namespace svodag {

struct SvdagContents {
  DagView dag;  // views into the bytes that were parsed
  WorldTransform transform;
  uint64_t voxelCount = 0;
  std::string metadataJson;
  std::vector<uint64_t> levelChecksums;  // XXH3-64 of each level section, root first
  uint64_t fileBytes = 0;
};

// Validates `bytes` as a .svdag file; `name` is used in error messages.
SvdagContents parseSvdag(std::span<const uint8_t> bytes, const std::string& name);

// An open, validated file; the views in contents() live as long as it does.
class SvdagFile {
 public:
  static SvdagFile open(const std::string& path);
  SvdagFile(SvdagFile&&) noexcept;
  SvdagFile& operator=(SvdagFile&&) noexcept;
  ~SvdagFile();

  const SvdagContents& contents() const { return contents_; }
  const std::string& path() const { return path_; }

 private:
  SvdagFile() = default;
  std::string path_;
  void* mapping_ = nullptr;
  size_t mappedBytes_ = 0;
  SvdagContents contents_;
};

// Writes the DAG atomically. `metadataJson` must be a JSON object; the
// writer refuses an empty DAG and a non-canonical one.
void writeSvdag(const std::string& path, const DagView& dag, const WorldTransform& transform,
                const std::string& metadataJson);

}  // namespace svodag
