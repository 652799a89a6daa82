// make_lattice_dag OUTPUT DEPTH LEAF_HEX: a valid .svdag of DEPTH levels in
// which every interior node has all 8 children, all the same node, and the
// one leaf holds the voxels of LEAF_HEX (a 4x4x4 mask). A few hundred bytes
// that hold 8^(DEPTH-2) × popcount(LEAF) voxels spread over the whole grid:
// a hostile input for whatever walks the DAG (tests/serve_attack_test.sh).
#include <bit>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <span>
#include <vector>

#include "formats/svdag.h"

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: make_lattice_dag OUTPUT DEPTH LEAF_HEX\n");
    return 2;
  }
  const int depth = std::atoi(argv[2]);
  const uint64_t leaf = std::strtoull(argv[3], nullptr, 16);
  const std::vector<uint32_t> node = {0xff, 0, 0, 0, 0,
                                      0,    0, 0, 0};  // 8 children, each node 0 of the next level
  const std::span<const uint8_t> nodeBytes(reinterpret_cast<const uint8_t*>(node.data()),
                                           node.size() * 4);
  std::vector<svodag::LevelSource> levels(size_t(depth > 2 ? depth - 2 : 0), {nodeBytes, {}, 1});
  levels.push_back(
      {std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(&leaf), sizeof leaf), {}, 1});
  uint64_t voxels = uint64_t(std::popcount(leaf));
  for (int l = 0; l + 2 < depth; ++l) voxels *= 8;
  try {
    svodag::writeSvdagLevels(argv[1], depth, levels, {{0, 0, 0}, 1.0}, voxels, "{}");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "make_lattice_dag: %s\n", e.what());
    return 1;
  }
  return 0;
}
