#pragma once
// What lets a build resume: the manifest (what the work directory is for)
// and the journal's records of finished steps, each a typed record that
// alone knows its fields' order (pipeline/workdir.h has the journal's lines).
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "formats/mesh/mesh.h"  // Bounds

namespace svodag {

class InputFile;
class Journal;
class WorkDir;
struct BuildOptions;

// A file besides the meshes that the build reads (an MTL library, a
// texture, a glTF buffer or image: meshSideFiles in
// formats/mesh/triangle_stream.h), as it is now.
// By its bytes alone, not its time: a texture copied back as it was resumes.
struct SideFile {
  std::string path;  // absolute
  uint64_t bytes = 0;
  std::string xxh3;  // "missing" when it cannot be read
};
std::vector<SideFile> sideFilesNow(const std::vector<std::string>& paths);
// The side files a manifest names (none when it names none or is no manifest).
std::vector<std::string> sideFilesOfManifest(const std::string& manifest);
// The side files of `manifest` that are not as it says, one line each
// naming the file ("" when none): a build checks them before it writes, a
// plan's steps (which read the textures again, or tiles made from them) first.
std::string sideFileChanges(const std::string& manifest);

// What the work directory is for: the inputs as they are now (each
// checksum read through the descriptor the build reads the file by), the
// side files their colour reads, and every parameter that changes the
// output (not threads or memory: they do not).
std::string manifestJson(const std::vector<InputFile>& inputs,
                         const std::vector<uint64_t>& checksums, const BuildOptions& o,
                         int tileDepth, const std::vector<SideFile>& sideFiles);
// Whether two manifests are of the same build but for the tile depth (which
// does not change the output); `oldTileDepth` gets the earlier one's.
bool sameBuildButTileDepth(const std::string& before, const std::string& now, int& oldTileDepth);
// The build options a manifest names (inputs and parameters), for a step
// that continues a plan; Error Format naming `path` when it is not one.
BuildOptions optionsOfManifest(const std::string& manifest, const std::string& path);

// With the build's manifest: a work directory of another build (its
// manifest, `before`, differs) is refused, or with `force` emptied; then
// the manifest is written when it is new.
void adoptManifest(const WorkDir& work, Journal& journal, const std::string& before,
                   const std::string& manifest, bool force);

// The file's text; "" when it does not exist. Any other failure is an error:
// an unreadable manifest must not pass for a missing one (that would start
// the build over and discard its finished work).
std::string readText(const std::string& path);
void writeText(const std::string& path, const std::string& text);

// A count in the journal; a damaged one is an error naming the journal.
uint64_t journalCount(const std::string& text, const std::string& journal);
// The last journal entry of a step (a later one supersedes an earlier one);
// the pointer lives until the next append.
const std::vector<std::string>* lastEntry(const Journal& journal, const std::string& step);

// Each record reads itself from a journal entry (`journal` names the file
// in messages) and writes itself as one.

// Stage 1: the scene's counts and bounds, and the inputs left out.
struct ScanRecord {
  uint64_t triangles = 0, skipped = 0;
  Bounds bounds;
  std::vector<uint64_t> badInputs;  // indices into the build's inputs
  bool coloured = false;            // a triangle has a colour (and the build reads colour)
  std::vector<std::string> fields() const;
  // The last one; nothing when there is none (or one cut short).
  static std::optional<ScanRecord> last(const Journal& journal, const std::string& where);
};

// Stage 2: the bins file, as the partitioner finished it.
struct PartitionRecord {
  uint64_t records = 0, bins = 0, binBytes = 0, indexChecksum = 0;
  std::vector<std::string> fields() const;
  static std::optional<PartitionRecord> last(const Journal& journal, const std::string& where);
};

// Stage 3: one finished tile (empty ones too: they hold 0 voxels and no file).
struct TileRecord {
  uint64_t tile = 0;
  uint64_t voxels = 0, bytes = 0, checksum = 0, svoNodes = 0,
           openRays = 0;  // checksum: the file's header checksum
  // A coloured build's tile: its colour file (size, XXH3-64) and its root's
  // sums of known voxels' 16-bit linear colours (pipeline/cell_colours.h).
  bool coloured = false;
  uint64_t colourBytes = 0, colourChecksum = 0, colourRgb[3] = {0, 0, 0}, colourKnown = 0;
  std::vector<std::string> fields() const;
  // Nothing when the entry is not a tile's.
  static std::optional<TileRecord> parse(const std::vector<std::string>& entry,
                                         const std::string& where);
};

// Stage 4, colour: one merged colour level's file (pipeline/colour_merge.h),
// made from the tiles whose tileColoursDigest is `tiles`.
struct ColourLevelRecord {
  int level = 0;  // global: 0 = the root .. depth = the voxels
  uint64_t tiles = 0, cells = 0, bytes = 0, checksum = 0;  // checksum: the file's XXH3-64
  std::vector<std::string> fields() const;
  // Nothing when the entry is not a colour level's.
  static std::optional<ColourLevelRecord> parse(const std::vector<std::string>& entry,
                                                const std::string& where);
};

// Stage 5: the output, named by its header checksum and size, written
// before it is renamed into place.
struct DoneRecord {
  uint64_t headerChecksum = 0, bytes = 0;
  std::vector<std::string> fields() const;
  static std::optional<DoneRecord> last(const Journal& journal, const std::string& where);
};

}  // namespace svodag
