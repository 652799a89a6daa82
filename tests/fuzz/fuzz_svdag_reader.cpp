// libFuzzer target for the .svdag reader (formats/svdag.cpp).
//
// The contract under test: parseSvdag either returns a DAG that is safe to
// walk, or throws svodag::Error (kind Format) whose message starts with the
// name it was given. Anything else - a crash, an ASan or UBSan report, another
// exception type, a hang - is a bug.
//
// Every section, the table and the header are checksummed, so random
// mutations almost never get past the checksums. Each input is therefore run
// twice: once as it is, and once with all checksums recomputed over the
// mutated bytes, which lets the fuzzer reach the structural checks (node
// headers, child references, counts, metadata) behind them.
//
// Built by tests/fuzz/CMakeLists.txt with clang++ -fsanitize=fuzzer,address,undefined;
// run by tests/fuzz/run_fuzz.sh.
#include <xxhash.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>
#include <optional>
#include <span>
#include <string>

#include "core/dag.h"
#include "core/error.h"
#include "formats/colour_attribute.h"
#include "formats/compact.h"
#include "formats/compact_walk.h"
#include "formats/svdag.h"
#include "formats/svdag_layout.h"

namespace {

using namespace svodag;

const std::string kName = "fuzz-input.svdag";

// An exact-size copy with 8-byte alignment: the reader views sections as
// uint32_t / uint64_t arrays. Exact size (not rounded up to whole words) so
// that ASan reports a read one byte past the end.
class AlignedCopy {
 public:
  AlignedCopy(const uint8_t* data, size_t size)
      : size_(size),
        data_(static_cast<uint8_t*>(::operator new (size ? size : 1, std::align_val_t{8}))) {
    if (size) std::memcpy(data_, data, size);
  }
  AlignedCopy(const AlignedCopy&) = delete;
  AlignedCopy& operator=(const AlignedCopy&) = delete;
  ~AlignedCopy() { ::operator delete (data_, std::align_val_t{8}); }

  uint8_t* data() { return data_; }
  size_t size() const { return size_; }
  std::span<const uint8_t> bytes() const { return {data_, size_}; }

 private:
  size_t size_;
  uint8_t* data_;
};

[[noreturn]] void bug(const char* what, const std::string& detail) {
  std::fprintf(stderr, "fuzz_svdag_reader: %s: %s\n", what, detail.c_str());
  std::abort();
}

// An accepted colour attribute: every lookup the tracer and Python make
// runs, and agrees: each voxel's rank is its place in the level, its colour
// the level's value there, and every cell of every level has a value.
void checkColour(const ColourAttribute& colour, const VoxelSet& set) {
  const int depth = colour.depth();
  for (int level = 0; level <= depth; ++level) {
    const std::vector<Srgb8> all = colour.levelColours(level);
    if (all.size() != colour.cellCount(level))
      bug("a colour level decodes to another count than its cells", std::to_string(level));
    for (uint64_t i = 0; i < all.size(); ++i)
      if (colour.value(level, i) != all[i])
        bug("a colour value differs from its level's", std::to_string(level));
  }
  const std::vector<uint64_t> keys = voxelKeys(set);
  const std::vector<Srgb8> voxels = colour.levelColours(depth);
  for (uint64_t i = 0; i < keys.size(); ++i) {
    const std::optional<uint64_t> rank = colour.rank(depth, mortonDecode(keys[i]));
    if (!rank || *rank != i) bug("a voxel's colour rank is not its place", std::to_string(i));
    if (colour.colourAt(depth, mortonDecode(keys[i])) != voxels[i])
      bug("a voxel's colour differs from its level's", std::to_string(i));
  }
}

// The check svodag-serve's preview renderer runs on bytes its catalogue validated whole
// (CompactCheck::StructureOnly): it refuses only what the whole check refuses too (it leaves
// out checks, never adds one), or accepts levels that walk in place without a fault. `whole`
// is the whole check's message, empty when it accepted the input.
void parseStructureOnly(const AlignedCopy& input, const std::string& whole) {
  SvdagContents contents;
  try {
    contents = parseSvdag(input.bytes(), kName, false, CompactCheck::StructureOnly);
  } catch (const Error& e) {
    if (whole.empty()) bug("a structure-only refusal of a file the whole check accepts", e.what());
    if (e.kind() != ErrorKind::Format) bug("an error of a kind other than Format", e.what());
    return;
  }
  if (contents.compactLevels.empty()) return;
  const TreeCounts counts = countCompactTree(contents.dag.depth, contents.compactLevels);
  if (counts.voxels <= (uint64_t{1} << 16))
    (void)decodeCompactDag(contents.dag.depth, contents.compactLevels);
  const uint32_t side = uint32_t{1} << contents.dag.depth, step = std::max(1u, side / 4);
  for (uint32_t x = 0; x < side; x += step)
    for (uint32_t y = 0; y < side; y += step)
      for (uint32_t z = 0; z < side; z += step)
        (void)compactVoxelAt(contents.compactLevels, contents.dag.depth, x, y, z);
}

void parseOne(const AlignedCopy& input) {
  SvdagContents contents;
  try {
    contents = parseSvdag(input.bytes(), kName);
  } catch (const Error& e) {
    const std::string message = e.what();
    if (e.kind() != ErrorKind::Format) bug("an error of a kind other than Format", message);
    if (message.rfind(kName + ": ", 0) != 0)
      bug("an error message that does not start with the file name", message);
    parseStructureOnly(input, message);
    return;
  }
  parseStructureOnly(input, "");
  // Accepted: what the reader promises to a caller must hold.
  if (contents.fileBytes != input.size())
    bug("fileBytes differs from the input size", std::to_string(contents.fileBytes));
  if (contents.dag.depth < kMinDepth || contents.dag.depth > kMaxDepth ||
      static_cast<int>(contents.dag.interior.size()) != contents.dag.depth - 2)
    bug("accepted a DAG whose level count does not match its depth",
        std::to_string(contents.dag.depth));
  if (!contents.transform.isValid()) bug("accepted an invalid world transform", "");
  // Consumers walk an accepted DAG without further checks; do so here, while
  // the tree it expands to stays small.
  (void)findMinimalityFault(contents.dag);
  (void)dagNodesPerLevel(contents.dag);
  if (contents.voxelCount <= (uint64_t{1} << 16)) {
    const VoxelSet set = decodeDag(contents.dag);
    if (set.voxelCount() != contents.voxelCount)
      bug("decoded voxels differ from the voxel count", std::to_string(set.voxelCount()));
    if (contents.colour) checkColour(*contents.colour, set);
  }
}

// Recomputes every checksum that the bytes allow, innermost first: sections,
// then the table, then the header. Entries that point outside the input are
// left alone (the reader will reject them before it looks at the checksum).
void resealChecksums(AlignedCopy& input) {
  using namespace svodag::svdag;
  uint8_t* b = input.data();
  const size_t size = input.size();
  if (size < sizeof(FileHeader)) return;
  FileHeader header;
  std::memcpy(&header, b, sizeof header);
  const uint64_t tableBytes = uint64_t{header.sectionCount} * sizeof(SectionEntry);
  const uint64_t entriesPresent = (size - kTableOffset) / sizeof(SectionEntry);
  const uint64_t entries =
      header.sectionCount < entriesPresent ? header.sectionCount : entriesPresent;
  for (uint64_t i = 0; i < entries; ++i) {
    SectionEntry e;
    std::memcpy(&e, b + kTableOffset + i * sizeof e, sizeof e);
    if (e.offset > size || e.length > size - e.offset) continue;
    e.checksum = XXH3_64bits(b + e.offset, e.length);
    std::memcpy(b + kTableOffset + i * sizeof e, &e, sizeof e);
  }
  if (tableBytes <= size - kTableOffset)
    header.tableChecksum = XXH3_64bits(b + kTableOffset, tableBytes);
  std::memcpy(b, &header, sizeof header);
  header.headerChecksum = XXH3_64bits(b, offsetof(FileHeader, headerChecksum));
  std::memcpy(b, &header, sizeof header);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  AlignedCopy input(data, size);
  parseOne(input);
  if (size >= sizeof(svdag::FileHeader)) {
    resealChecksums(input);
    parseOne(input);
  }
  return 0;
}
