#include "formats/stats.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/svo.h"
#include "formats/compact.h"
#include "formats/encodings.h"
#include "formats/vdb.h"

namespace svodag {

namespace {

std::string aboutBytes(uint64_t bytes) {
  const char* units[] = {"bytes", "KB", "MB", "GB", "TB", "PB", "EB"};
  double value = double(bytes);
  int unit = 0;
  while (value >= 1000 && unit < 6) value /= 1000, ++unit;
  char text[32];
  std::snprintf(text, sizeof text, unit == 0 ? "%.0f %s" : "%.1f %s", value, units[unit]);
  return text;
}

uint64_t saturatingSum(std::initializer_list<double> parts) {
  double sum = 0;
  for (double p : parts) sum += p;
  return sum >= 1.8e19 ? UINT64_MAX : uint64_t(sum);
}

// compactBuffer's size for levels already encoded (a version-2 file's): its
// header of 8 bytes, 16 a level, then the levels.
uint64_t compactBufferBytes(const std::vector<std::span<const uint8_t>>& levels) {
  uint64_t bytes = 8 + 16 * levels.size();
  for (const auto& level : levels) bytes += level.size();
  return bytes;
}

}  // namespace

uint64_t exportVdbBytes(const DagView& dag, VdbGridType type) {
  return exportVdbBytes(countTree(dag), dag.depth, type);
}

uint64_t exportVdbBytes(const TreeCounts& counts, int depth, VdbGridType type) {
  const double bricks = double(counts.svoNodesPerLevel.back());
  return saturatingSum({bricks * sizeof(Brick), double(vdbGridBytes(counts, depth, type))});
}

uint64_t statsBytes(const DagView& dag) {
  const std::vector<uint64_t> svoNodes = countTree(dag).svoNodesPerLevel;
  double interior = 0;
  for (size_t l = 0; l + 1 < svoNodes.size(); ++l) interior += double(svoNodes[l]);
  const double leaves = double(svoNodes.back());
  const double tree = interior * sizeof(SvoNode) + leaves * sizeof(uint64_t);
  double largestEncoding = 0;
  for (Encoding e : {Encoding::PointerSvo, Encoding::MaskPointerSvo, Encoding::BreadthFirstSvo})
    largestEncoding = std::max(
        largestEncoding,
        double(svoEncodingBytes(e, uint64_t(std::min(interior, 1.8e19)), svoNodes.back())));
  double dagBytes = double(dag.leaves.size_bytes());
  for (auto words : dag.interior) dagBytes += double(words.size_bytes());
  const double grid = double(vdbGridBytes(dag, VdbGridType::Mask));
  return saturatingSum(
      {leaves * sizeof(Brick), std::max({tree + largestEncoding, 2 * dagBytes, grid})});
}

void checkExpansionFits(const std::string& what, const std::string& task, uint64_t bytes,
                        uint64_t limit) {
  if (bytes > limit)
    throw Error(ErrorKind::Usage, what + ": " + task + " would need about " + aboutBytes(bytes) +
                                      " of memory; the limit is " + aboutBytes(limit) +
                                      " (--memory raises it)");
}

DagStats computeStats(const SvdagContents& file, const std::string& name,
                      const std::string& scratchDir, uint64_t memoryLimit) {
  checkExpansionFits(name, "stats", statsBytes(file.dag), memoryLimit);
  DagStats stats;
  stats.depth = file.dag.depth;
  stats.voxels = file.voxelCount;
  stats.dagNodesPerLevel = dagNodesPerLevel(file.dag);
  stats.svoNodesPerLevel = countTree(file.dag).svoNodesPerLevel;

  const VoxelSet voxels = decodeDag(file.dag);
  {
    const Svo svo = buildSvo(voxels);
    stats.sizes.push_back({encodingKey(Encoding::PointerSvo), encodingName(Encoding::PointerSvo),
                           encodePointerSvo(svo).size()});
    stats.sizes.push_back({encodingKey(Encoding::MaskPointerSvo),
                           encodingName(Encoding::MaskPointerSvo),
                           encodeMaskPointerSvo(svo).size()});
    stats.sizes.push_back({encodingKey(Encoding::BreadthFirstSvo),
                           encodingName(Encoding::BreadthFirstSvo),
                           encodeBreadthFirstSvo(svo).size()});
  }
  stats.sizes.push_back({encodingKey(Encoding::MaskPointerDag),
                         encodingName(Encoding::MaskPointerDag),
                         encodeMaskPointerDag(file.dag).size()});
  for (SymmetryGroup group : {SymmetryGroup::Reflections, SymmetryGroup::Full}) {
    // A compact file's own group is its own levels; the other is reduced from the plain DAG.
    const uint64_t bytes =
        file.symmetryGroup == groupSize(group)
            ? compactBufferBytes(file.compactLevels)
            : compactBuffer(encodeCompact(symmetricDagOf(file.dag, group))).size();
    stats.sizes.push_back({compactEncodingKey(group), compactEncodingName(group), bytes});
  }
  const VdbSizes vdb = measureVdb(
      voxels, file.transform, scratchDir + "/svodag-stats-" + std::to_string(::getpid()) + ".vdb");
  stats.sizes.push_back({"openvdb_memory", "OpenVDB MaskGrid in memory", vdb.memUsageBytes});
  stats.sizes.push_back({"openvdb_file", "OpenVDB .vdb file", vdb.fileBytes});
  stats.colour = colourStats(file, nullptr, "");
  stats.sizes.push_back({"svdag_file", ".svdag file", file.fileBytes});
  return stats;
}

std::optional<ColourStats> colourStats(const SvdagContents& file, const SvdagContents* reference,
                                       const std::string& referenceName) {
  if (!file.colour) {
    if (reference)
      throw Error(ErrorKind::Usage,
                  "--colour-reference " + referenceName + ": the file measured has no colour");
    return std::nullopt;
  }
  const ColourAttribute& c = *file.colour;
  ColourStats out;
  out.maxErrorBound = c.maxError();
  out.bytes = c.bytes();
  out.countBytes = c.countBytes();
  if (reference) {
    if (!reference->colour || reference->colour->maxError() != 0)
      throw Error(ErrorKind::Usage, referenceName + ": has no lossless colour to compare with");
    // The same voxels: the same level sections in the same encoding, else
    // the same canonical plain DAG (a compact file's expanded one).
    const auto sameWords = [](auto a, auto b) { return std::ranges::equal(a, b); };
    const bool same =
        reference->symmetryGroup == file.symmetryGroup
            ? reference->levelChecksums == file.levelChecksums
            : reference->dag.depth == file.dag.depth &&
                  std::ranges::equal(reference->dag.interior, file.dag.interior, sameWords) &&
                  sameWords(reference->dag.leaves, file.dag.leaves) && !file.dag.leaves.empty();
    if (!same) throw Error(ErrorKind::Usage, referenceName + ": holds other voxels than the file");
    out.compared = true;
    out.against = compareColours(c, *reference->colour);
  }
  return out;
}

namespace {
double bitsPerVoxel(uint64_t bytes, uint64_t voxels) {
  return voxels ? 8.0 * double(bytes) / double(voxels) : 0.0;
}
}  // namespace

std::string statsJson(const DagStats& stats) {
  nlohmann::json sizes = nlohmann::json::object();
  for (const EncodedSize& s : stats.sizes)
    sizes[s.key] = {
        {"bytes", s.bytes},
        {"bits_per_voxel", stats.voxels ? 8.0 * double(s.bytes) / double(stats.voxels) : 0.0}};
  nlohmann::json levels = nlohmann::json::array();
  for (size_t l = 0; l < stats.dagNodesPerLevel.size(); ++l)
    levels.push_back({{"level", l},
                      {"svo_nodes", stats.svoNodesPerLevel[l]},
                      {"dag_nodes", stats.dagNodesPerLevel[l]}});
  uint64_t svo = 0, dag = 0;
  for (size_t l = 0; l < stats.dagNodesPerLevel.size(); ++l)
    svo += stats.svoNodesPerLevel[l], dag += stats.dagNodesPerLevel[l];
  nlohmann::json out{{"depth", stats.depth},   {"resolution", uint64_t{1} << stats.depth},
                     {"voxels", stats.voxels}, {"svo_nodes", svo},
                     {"dag_nodes", dag},       {"sizes", sizes},
                     {"levels", levels}};
  if (stats.colour) {
    const ColourStats& c = *stats.colour;
    out["colour"] = {{"encoding", c.maxErrorBound ? "bounded" : "lossless"},
                     {"max_error_bound", c.maxErrorBound},
                     {"bytes", c.bytes},
                     {"count_bytes", c.countBytes},
                     {"bits_per_voxel", bitsPerVoxel(c.bytes, stats.voxels)}};
    if (c.compared) {
      out["colour"]["max_error"] = c.against.maxError;
      // JSON has no infinity: equal colours give null.
      out["colour"]["psnr_db"] =
          std::isinf(c.against.psnr) ? nlohmann::json(nullptr) : nlohmann::json(c.against.psnr);
    }
  }
  return out.dump(2);
}

std::string statsTable(const DagStats& stats) {
  std::string out;
  char line[256];
  std::snprintf(line, sizeof line, "depth %d (%llu^3), %llu voxels\n\n", stats.depth,
                static_cast<unsigned long long>(uint64_t{1} << stats.depth),
                static_cast<unsigned long long>(stats.voxels));
  out += line;
  std::snprintf(line, sizeof line, "%-28s %16s %12s\n", "encoding", "bytes", "bits/voxel");
  out += line;
  for (const EncodedSize& s : stats.sizes) {
    std::snprintf(line, sizeof line, "%-28s %16llu %12.4f\n", s.name.c_str(),
                  static_cast<unsigned long long>(s.bytes),
                  stats.voxels ? 8.0 * double(s.bytes) / double(stats.voxels) : 0.0);
    out += line;
  }
  std::snprintf(line, sizeof line, "\n%5s %16s %16s %10s\n", "level", "SVO nodes", "DAG nodes",
                "SVO/DAG");
  out += line;
  uint64_t svo = 0, dag = 0;
  for (size_t l = 0; l < stats.dagNodesPerLevel.size(); ++l) {
    svo += stats.svoNodesPerLevel[l];
    dag += stats.dagNodesPerLevel[l];
    std::snprintf(line, sizeof line, "%5zu %16llu %16llu %10.2f\n", l,
                  static_cast<unsigned long long>(stats.svoNodesPerLevel[l]),
                  static_cast<unsigned long long>(stats.dagNodesPerLevel[l]),
                  double(stats.svoNodesPerLevel[l]) / double(stats.dagNodesPerLevel[l]));
    out += line;
  }
  std::snprintf(line, sizeof line, "%5s %16llu %16llu %10.2f\n", "all",
                static_cast<unsigned long long>(svo), static_cast<unsigned long long>(dag),
                double(svo) / double(dag));
  out += line;
  if (stats.colour) {
    const ColourStats& c = *stats.colour;
    const std::string encoding =
        c.maxErrorBound ? "each channel within " + std::to_string(c.maxErrorBound) : "lossless";
    std::snprintf(
        line, sizeof line, "\ncolour (%s): %llu bytes, %.4f bits/voxel (counts %llu bytes)\n",
        encoding.c_str(), static_cast<unsigned long long>(c.bytes),
        bitsPerVoxel(c.bytes, stats.voxels), static_cast<unsigned long long>(c.countBytes));
    out += line;
    if (c.compared) {
      std::snprintf(
          line, sizeof line, "colour against the lossless file: max error %d, PSNR %s dB\n",
          c.against.maxError,
          std::isinf(c.against.psnr) ? "inf" : std::to_string(c.against.psnr).substr(0, 5).c_str());
      out += line;
    }
  }
  return out;
}

}  // namespace svodag
