#pragma once
// The seed's comparison on one file's voxels: the bytes each of the four
// encodings takes, and OpenVDB's, side by side, with node counts per level.
#include <cstdint>
#include <string>
#include <vector>

#include "formats/svdag.h"

namespace svodag {

struct EncodedSize {
  std::string key;   // JSON key
  std::string name;  // for people
  uint64_t bytes = 0;
};

struct DagStats {
  int depth = 0;
  uint64_t voxels = 0;
  std::vector<EncodedSize> sizes;
  std::vector<uint64_t> svoNodesPerLevel, dagNodesPerLevel;
};

// Encodes the voxels with every encoding (really, not by formula) and
// measures an OpenVDB MaskGrid; scratch files go to `scratchDir`.
DagStats computeStats(const SvdagContents& file, const std::string& scratchDir);

std::string statsJson(const DagStats& stats);
std::string statsTable(const DagStats& stats);

}  // namespace svodag
