// Converts a .svdag to the compact encoding under each group, checks the way
// back, and prints one JSON line of sizes and CPU times (bench/compact/run.sh).
//   compact_bench FILE.svdag
#include <time.h>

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
