#pragma once
// Rays through a version-2 .svdag's compact levels where they lie: the
// symmetry-reduced DAG is not expanded (render/compact_tree.h; docs/compact.md,
// "Tracing in place"). The hits are those of the plain DAG of the same voxels.
#include <memory>
#include <span>
#include <vector>

#include "formats/svdag.h"
#include "render/trace.h"

namespace svodag {

// `levels`: the compact level sections, root first, leaves last, validated
// (parseSvdag); they must outlive the tracer. `interleave` as makeDagTracer.
std::unique_ptr<Tracer> makeCompactTracer(int depth,
                                          const std::vector<std::span<const uint8_t>>& levels,
                                          int interleave = 0);

// The tracer of an open file of either version: its levels in place (the
// compact ones too), or copied into the tracing layout.
std::unique_ptr<Tracer> makeFileTracer(const SvdagContents& contents,
                                       DagLayout layout = DagLayout::InPlace);

}  // namespace svodag
