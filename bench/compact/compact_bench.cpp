// Converts a .svdag to the compact encoding under each group, checks the way
// back, and prints one JSON line of sizes and CPU times (bench/compact/run.sh).
//   compact_bench FILE.svdag
#include <time.h>

#include <bit>
#include <random>

#include <cstdio>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/symmetry.h"
#include "formats/compact.h"
#include "formats/svdag.h"

namespace {

// CPU seconds of this process: the conversion is one thread, and the
// machines it is measured on are shared.
double cpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

// Random voxels that are set: a random child at each level of the plain DAG,
// a random set bit of the brick. Coordinates packed as x | y << 21 | z << 42.
std::vector<uint64_t> sampleVoxels(const svodag::DagView& dag, size_t count) {
  std::mt19937_64 rng(1);
  std::vector<uint64_t> out;
  for (size_t i = 0; i < count; ++i) {
    uint64_t ref = 0, x = 0, y = 0, z = 0;
    for (size_t l = 0; l < dag.interior.size(); ++l) {
      const uint32_t mask = svodag::childMaskOf(dag.interior[l][ref]);
      const int pick = int(rng() % uint64_t(std::popcount(mask)));
      int octant = 0;
      for (int o = 0, seen = 0; o < 8; ++o)
        if (mask >> o & 1 && seen++ == pick) octant = o;
      x = x << 1 | uint64_t(octant & 1), y = y << 1 | uint64_t(octant >> 1 & 1),
      z = z << 1 | uint64_t(octant >> 2 & 1);
      ref = dag.interior[l][ref + 1 + uint64_t(pick)];
    }
    uint64_t brick = dag.leaves[ref];
    for (int skip = int(rng() % uint64_t(std::popcount(brick))); skip > 0; --skip)
      brick &= brick - 1;
    const int b = std::countr_zero(brick);
    x = x << 2 | uint64_t((b & 1) | (b >> 3 & 1) << 1);
    y = y << 2 | uint64_t((b >> 1 & 1) | (b >> 4 & 1) << 1);
    z = z << 2 | uint64_t((b >> 2 & 1) | (b >> 5 & 1) << 1);
    out.push_back(x | y << 21 | z << 42);
  }
  return out;
}

// The same walk in the plain DAG, for comparison.
bool plainVoxelAt(const svodag::DagView& dag, uint32_t x, uint32_t y, uint32_t z) {
  uint64_t ref = 0;
  for (size_t l = 0; l < dag.interior.size(); ++l) {
    const int b = dag.depth - 1 - int(l);
    const int octant = int(x >> b & 1) | int(y >> b & 1) << 1 | int(z >> b & 1) << 2;
    const uint32_t mask = svodag::childMaskOf(dag.interior[l][ref]);
    if (!(mask >> octant & 1)) return false;
    ref = dag.interior[l][ref + 1 + uint64_t(std::popcount(mask & ((1u << octant) - 1)))];
  }
  const int bit = int(x & 1) | int(y & 1) << 1 | int(z & 1) << 2 | int(x >> 1 & 1) << 3 |
                  int(y >> 1 & 1) << 4 | int(z >> 1 & 1) << 5;
  return dag.leaves[ref] >> bit & 1;
}

template <class Lookup>
double lookupsPerSecond(const std::vector<uint64_t>& voxels, Lookup lookup) {
  const double start = cpuSeconds();
  size_t found = 0;
  for (uint64_t v : voxels)
    found += lookup(uint32_t(v & 0x1fffff), uint32_t(v >> 21 & 0x1fffff), uint32_t(v >> 42));
  if (found != voxels.size())
    throw svodag::Error(svodag::ErrorKind::Internal, "a sampled voxel was not found");
  return double(voxels.size()) / (cpuSeconds() - start);
}

}  // namespace

int main(int argc, char** argv) {
  using namespace svodag;
  if (argc != 2) {
    std::fprintf(stderr, "usage: compact_bench FILE.svdag\n");
    return 2;
  }
  try {
    const SvdagFile file = SvdagFile::open(argv[1]);
    const DagView& dag = file.contents().dag;
    nlohmann::json out = {{"file", argv[1]},
                          {"depth", dag.depth},
                          {"voxels", file.contents().voxelCount},
                          {"svdag_bytes", file.contents().fileBytes}};
    const std::vector<uint64_t> voxels = sampleVoxels(dag, 1000000);
    out["plain_lookups_per_second"] = lookupsPerSecond(
        voxels, [&](uint32_t x, uint32_t y, uint32_t z) { return plainVoxelAt(dag, x, y, z); });
    uint64_t plainNodes = 0;
    for (uint64_t n : dagNodesPerLevel(dag)) plainNodes += n;
    out["dag_nodes"] = plainNodes;
    for (SymmetryGroup group : {SymmetryGroup::Reflections, SymmetryGroup::Full}) {
      double start = cpuSeconds();
      const SymDag sym = symmetricDagOf(dag, group);
      const double reduce = cpuSeconds() - start;
      start = cpuSeconds();
      const CompactLevels levels = encodeCompact(sym);
      const double encode = cpuSeconds() - start;
      std::vector<std::span<const uint8_t>> spans(levels.levels.begin(), levels.levels.end());
      start = cpuSeconds();
      const SymDag parsed = parseCompact(dag.depth, spans, levels.nodes, argv[1]);
      const double validate = cpuSeconds() - start;
      start = cpuSeconds();
      const Dag back = plainDagOf(parsed);
      const double expand = cpuSeconds() - start;
      bool same = back.leaves.size() == dag.leaves.size() &&
                  std::equal(back.leaves.begin(), back.leaves.end(), dag.leaves.begin());
      for (size_t l = 0; same && l < dag.interior.size(); ++l)
        same = std::equal(back.interior[l].begin(), back.interior[l].end(), dag.interior[l].begin(),
                          dag.interior[l].end());
      if (!same)
        throw Error(ErrorKind::Internal, std::string(argv[1]) + ": the round trip changed the DAG");
      uint64_t nodes = sym.leaves.size();
      for (const SymLevel& level : sym.interior) nodes += level.nodeCount();
      nlohmann::json perLevel = nlohmann::json::array();
      for (size_t l = 0; l < levels.levels.size(); ++l) {
        nlohmann::json level = {{"bytes", levels.levels[l].size()}, {"nodes", levels.nodes[l]}};
        if (l + 1 < levels.levels.size())
          level["widths"] = {levels.levels[l][0], levels.levels[l][1], levels.levels[l][2]};
        perLevel.push_back(level);
      }
      out[compactEncodingKey(group) + "_levels"] = perLevel;
      out[compactEncodingKey(group) + "_lookups_per_second"] =
          lookupsPerSecond(voxels, [&](uint32_t x, uint32_t y, uint32_t z) {
            return compactVoxelAt(spans, dag.depth, x, y, z);
          });
      out[compactEncodingKey(group)] = {{"bytes", levels.bytes()},      {"nodes", nodes},
                                        {"reduce_seconds", reduce},     {"encode_seconds", encode},
                                        {"validate_seconds", validate}, {"expand_seconds", expand}};
    }
    std::printf("%s\n", out.dump().c_str());
  } catch (const Error& e) {
    std::fprintf(stderr, "compact_bench: %s\n", e.what());
    return int(e.kind());
  }
  return 0;
}
