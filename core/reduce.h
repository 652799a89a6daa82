#pragma once
// SVO -> minimal DAG, bottom-up one level at a time (Kämpe et al. 2013, 3.1).
// Identical subtrees are merged by hash-consing: the hash only proposes
// candidates, node identity is full content equality. Each level is then
// sorted into canonical order, so the result depends only on the voxel set.
#include <cstdint>
#include <span>

#include "core/dag.h"
#include "core/svo.h"

namespace svodag {

// Hashes a node's content: for interior nodes the header word then the
// canonical indices of its children; for leaves the mask as two words.
using NodeHash = uint64_t (*)(std::span<const uint32_t> node);

uint64_t defaultNodeHash(std::span<const uint32_t> node);

Dag reduceToDag(const Svo& svo, NodeHash hash = defaultNodeHash);

}  // namespace svodag
