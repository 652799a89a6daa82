#pragma once
// The seed's comparison on one file's voxels: the bytes each of the four
// encodings takes, and OpenVDB's, side by side, with node counts per level.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "formats/colour_attribute.h"
#include "formats/svdag.h"
#include "formats/vdb.h"

namespace svodag {

struct EncodedSize {
  std::string key;   // JSON key
  std::string name;  // for people
  uint64_t bytes = 0;
};

// The file's colour attribute (docs/format.md, section 16): every colour
// byte (directory, counts, data), and, against the lossless file of the same
// voxels, the error of these colours over every value of every level.
struct ColourStats {
  int maxErrorBound = 0;  // the file's E; 0: lossless
  uint64_t bytes = 0;
  uint64_t countBytes = 0;  // of which the count sections
  bool compared = false;
  ColourError against;  // when compared
};

struct DagStats {
  int depth = 0;
  uint64_t voxels = 0;
  std::vector<EncodedSize> sizes;
  std::vector<uint64_t> svoNodesPerLevel, dagNodesPerLevel;
  std::optional<ColourStats> colour;  // when the file has colour
};

// The colour part of the stats (none without colour); with `reference`, a
// file of the same voxels with lossless colour, the error against it
// (Error(Usage) when its voxels or colour do not fit).
std::optional<ColourStats> colourStats(const SvdagContents& file, const SvdagContents* reference,
                                       const std::string& referenceName);

// Encodes the voxels with every encoding (really, not by formula) and
// measures an OpenVDB MaskGrid; scratch files go to `scratchDir`. Refused
// (checkExpansionFits) when that would take more than `memoryLimit` bytes.
// `name` is the file in errors.
DagStats computeStats(const SvdagContents& file, const std::string& name,
                      const std::string& scratchDir, uint64_t memoryLimit);

// A small file can describe a huge expansion: 824 bytes of DAG hold 2^24
// isolated bricks, terabytes as an OpenVDB grid. Each expansion of a DAG is
// costed from the DAG's counts (countTree) before it starts, at its peak:
//   export --vdb: the bricks (16 bytes each) and the grid (vdbGridBytes);
//   stats: the bricks, then the largest of: the octree and its largest
//   encoding, the DAG encoding, the MaskGrid.
uint64_t exportVdbBytes(const DagView& dag, VdbGridType type);
// With `colouredVoxels`, the colour grid and those voxels' colours too.
uint64_t exportVdbBytes(const TreeCounts& counts, int depth, VdbGridType type,
                        uint64_t colouredVoxels = 0);
uint64_t statsBytes(const DagView& dag);
// Error(Usage) "WHAT: TASK would need about 4.5 TB of memory; the limit is
// 8.0 GB (--memory raises it)" when `bytes` > `limit`.
void checkExpansionFits(const std::string& what, const std::string& task, uint64_t bytes,
                        uint64_t limit);

std::string statsJson(const DagStats& stats);
std::string statsTable(const DagStats& stats);

}  // namespace svodag
