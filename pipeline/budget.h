#pragma once
// The build's memory plan: how one --memory budget is shared between the
// stages, each share named once with the reason for its size (the one
// place that splits --memory; docs/memory.md has the measurements).
#include <cstdint>
#include <string>

#include "core/machine_memory.h"  // machineMemory: the machine's, or the cgroup's limit
#include "formats/mesh/surface_colour.h"

namespace svodag {

struct MemoryPlan {
  uint64_t total = 0;  // --memory, or defaultMemoryBudget()
  // The scan and the partition hold each input's vertices (an indexed mesh
  // is read by reference) and spill them to an unlinked file beyond this.
  uint64_t vertexStore = 0;
  // The partition buffers triangle records per bin before each write; it
  // runs at the same time as the vertex store, so the two take a quarter each.
  uint64_t partitionBuffer = 0;
  // The tiles in flight (one per tile thread) share half: the vertex store
  // and the partition buffer are gone by then, the bins are read in pieces,
  // and the rest is for the reporter and the libraries.
  uint64_t tiles = 0;
  // The merge's read and map buffers, every tile's at once in its pass B: it
  // runs after the tiles, so it may take what the partition took, a quarter.
  uint64_t mergeBuffers = 0;
  // A coloured build (docs/colour.md): its textures are held, with their
  // pyramids, for the whole tiles stage, beside the tiles in flight, whose
  // colour sums and cell colours take more per voxel (tileBytes): the
  // tiles' half is split, a quarter each. 0 without colour.
  uint64_t textures = 0;
  // --encoding compact: the reduction of the merged levels (two reduced
  // levels and one level's map at a time, or sorted runs on disk past this
  // share, pipeline/compact_stage.h). It runs
  // alone after the merge, so it may take what the tiles and the merge took.
  uint64_t compactLevels = 0;

  static MemoryPlan of(uint64_t budget, bool colour = false) {
    return {.total = budget,
            .vertexStore = budget / 4,
            .partitionBuffer = budget / 4,
            .tiles = colour ? budget / 4 : budget / 2,
            .mergeBuffers = budget / 4,
            .textures = colour ? budget / 4 : 0,
            .compactLevels = budget / 4 * 3};
  }
  // Each tile's share when `tilesAtOnce` are built at once.
  uint64_t perTile(int tilesAtOnce) const {
    return tiles / uint64_t(tilesAtOnce > 0 ? tilesAtOnce : 1);
  }
};

// The textures' share of a plan, with the words of a refusal: "their 16 MiB of the 64 MiB
// --memory: give more --memory, or --no-colour".
TextureBudget textureBudgetOf(const MemoryPlan& plan);

// The smallest budget a build is given: the partition's buffer, the
// vertices and a tile of the smallest depth fit in it.
constexpr uint64_t kMinimumMemoryBudget = uint64_t{64} << 20;
// Half of machineMemory(), and at least kMinimumMemoryBudget.
uint64_t defaultMemoryBudget();
// --memory: parseByteSize, then refused below kMinimumMemoryBudget and
// above machineMemory(), naming the bound (Error Usage).
uint64_t parseMemoryBudget(const std::string& text, const std::string& what);
// "512M", "2G", "1.5G", "1048576" -> bytes (K, M, G, T are powers of 1024).
uint64_t parseByteSize(const std::string& text, const std::string& what);
// The tile depth for a grid depth, a memory budget and thread count: the
// largest whose worst-case tile fits MemoryPlan::tiles over the threads.
int chooseTileDepth(int depth, uint64_t memoryBudget, int threads, bool solid = false,
                    bool colour = false);
// How many tiles to build at once within the budget (at most `threads`).
int tileThreads(int tileDepth, uint64_t memoryBudget, int threads, bool solid = false,
                bool colour = false);

}  // namespace svodag
