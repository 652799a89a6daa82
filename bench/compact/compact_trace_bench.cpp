// Mrays/s of the plain DAG and of the compact encodings, each traced in
// place, same camera and effects as docs/tracing.md, in the same run.
//   compact_trace_bench SCAN... --depths 12,14 [--cache DIR] [--size 1024] [--threads 1] [--turns
//   5]
// Rates are rays per second of processor time, the best of `turns` frames
// each, the encodings in turns. Primary rays: the frame without shadows.
// Shadow rays: a frame of shadow rays only (bench/common/shadow_frame.h),
// the batches the shaded frame traces from its primary hits, recorded once
// and traced by each encoding on one thread; with their steps per ray, which
// the machine's load does not move. Prints a Markdown table (docs/compact.md,
// "Tracing in place"), then one of what the compact walks read to find their
// follows children on those shadow rays, with the walk's notes and without.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "bench/common/bench_options.h"
#include "bench/common/shadow_frame.h"
#include "core/symmetry.h"
#include "formats/compact.h"
#include "formats/svdag.h"
#include "pipeline/build.h"
#include "render/compact_trace.h"
#include "render/compact_tree.h"
#include "render/render.h"
#include "render/traverse.h"

namespace svodag::bench {
namespace {

struct Options : BenchOptions {
  int turns = 5;
};

// The camera and sun of bench/trace (sceneWith there).
Scene sceneOf(const Options& o, bool shadows) {
  Scene scene;
  scene.width = scene.height = o.size;
  scene.threads = o.threads;
  if (shadows)
    scene.effects.shadowSun = Vec3{0.3, 1.0, 0.2}, scene.effects.light = *scene.effects.shadowSun;
  return scene;
}

// The tracer's tree, counting for each follows child the walk takes the
// siblings and headers of the level below its position takes, from the
// node's note (CompactLevelView::followsPosition) and from the first octant.
struct FollowsCounts {
  uint64_t children = 0, siblings = 0, siblingsAlone = 0, headers = 0, headersAlone = 0;
};
class FollowsCountingTree : public detail::CompactTreeOf<detail::BrickRefs::Stored> {
 public:
  FollowsCountingTree(int depth, const std::vector<std::span<const uint8_t>>& levels)
      : CompactTreeOf(depth, levels), views_(compactLevelViews(levels)) {}
  Ref childNoting(int level, Ref node, Mask mask, int octant, Mask* notes) const {
    if (level < depth() - 2) {
      const CompactLevelView& view = views_[size_t(level)];
      const uint32_t header = uint32_t(mask >> 8 & 0xffff);
      const int stored = detail::kCompactTransformTables.octantFrom[node & 63][octant];
      if (view.follows(header, stored)) {
        const uint64_t note = mask >> kNoteShift;
        const int from = (note & 1) && int(note >> 1 & 7) < stored ? int(note >> 1 & 7) + 1 : 0;
        auto followsIn = [&](int lo) {
          uint64_t n = 0;
          for (int o = lo; o < stored; ++o) n += view.follows(header, o);
          return n;
        };
        ++counts.children;
        counts.siblings += uint64_t(stored - from), counts.siblingsAlone += uint64_t(stored);
        counts.headers += followsIn(from) + 1, counts.headersAlone += followsIn(0) + 1;
      }
    }
    return CompactTreeOf::childNoting(level, node, mask, octant, notes);
  }
  mutable FollowsCounts counts;

 private:
  std::vector<CompactLevelView> views_;
};

// The counts' row for `levels` over the shadow rays, each traced on its own from its origin.
std::string followsRow(const SvdagContents& contents, const std::vector<ShadowBatch>& rays) {
  const FollowsCountingTree tree(contents.dag.depth, contents.compactLevels);
  const int64_t n = int64_t{1} << contents.dag.depth;
  const VoxelBox grid{{0, 0, 0}, {n, n, n}};
  uint64_t count = 0;
  for (const ShadowBatch& batch : rays)
    for (const auto& origin : batch.origins)
      detail::traverse(tree, grid, origin, batch.direction, kNoLimit, 0, 0), ++count;
  const FollowsCounts& c = tree.counts;
  const double children = double(std::max<uint64_t>(1, c.children));
  char row[200];
  std::snprintf(row, sizeof row, "%.2f | %.2f / %.2f | %.2f / %.2f |",
                double(c.children) / double(std::max<uint64_t>(1, count)),
                double(c.headers) / children, double(c.headersAlone) / children,
                double(c.siblings) / children, double(c.siblingsAlone) / children);
  return row;
}

struct Entry {
  std::string label;
  int layout = -1;  // a compact entry's
  std::unique_ptr<SvdagFile> file;
  std::unique_ptr<Tracer> tracer;
  double primary = INFINITY, shadow = INFINITY;  // best frame seconds
  RenderStats primaryStats;
  ShadowFrame shadowFrame;
  Image picture;
};

int run(const Options& o) {
  std::filesystem::create_directories(o.cache);
  std::printf(
      "| scan | grid | encoding | bytes traced | primary Mrays/cpu-s | shadow Mrays/cpu-s | "
      "primary ÷ plain | shadow ÷ plain | primary steps/ray | shadow steps/ray |\n");
  std::printf("|---|---|---|---:|---:|---:|---:|---:|---:|---:|\n");
  std::vector<std::string> follows;  // rows of the second table
  for (const std::string& scan : o.scans) {
    const std::string name = std::filesystem::path(scan).stem().string();
    for (int depth : o.depths) {
      const std::string base = o.cache + "/" + name + "-d" + std::to_string(depth);
      if (!std::filesystem::exists(base + ".svdag")) {
        BuildOptions build;
        build.inputs = {scan};
        build.output = base + ".svdag";
        build.depth = depth;
        build.threads = o.threads;
        svodag::build(build);
      }
      // The plain DAG, then each group in the writer's layouts (1 or 2 per level) and in layout 0.
      std::vector<Entry> entries(5);
      entries[0].label = "plain DAG";
      entries[0].file = std::make_unique<SvdagFile>(SvdagFile::open(base + ".svdag"));
      const SvdagContents& plain = entries[0].file->contents();
      const SymmetryGroup groups[] = {SymmetryGroup::Reflections, SymmetryGroup::Full};
      for (int k = 0; k < 4; ++k) {
        const SymmetryGroup group = groups[k % 2];
        const int layout = k < 2 ? compact::kLayout : compact::kLayoutWidths;
        const std::string path =
            base + "-" + compactEncodingKey(group) + "-layout" + std::to_string(layout) + ".svdag";
        if (!std::filesystem::exists(path))
          writeCompactSvdag(path, plain.dag, group, plain.transform, plain.metadataJson, {},
                            layout);
        entries[size_t(k + 1)].layout = layout;
        entries[size_t(k + 1)].label =
            compactEncodingName(group) + (k < 2 ? ", layouts per level" : ", layout 0");
        entries[size_t(k + 1)].file = std::make_unique<SvdagFile>(SvdagFile::open(path, false));
      }
      for (Entry& e : entries) {
        e.tracer = makeFileTracer(e.file->contents());
        e.picture = render(*e.tracer, e.file->contents().transform, sceneOf(o, true));
      }
      // The plain DAG's shadow rays, traced by all five: the hits are the same voxels'.
      const std::vector<ShadowBatch> shadowRays =
          recordShadowRays(*entries[0].tracer, plain.transform, sceneOf(o, true));
      // In turns, best of `turns`: a burst of load slows one turn of each, not all of one.
      for (int turn = 0; turn < o.turns; ++turn)
        for (Entry& e : entries) {
          RenderStats stats;
          double start = cpuSeconds();
          render(*e.tracer, e.file->contents().transform, sceneOf(o, false), &stats);
          if (const double s = cpuSeconds() - start; s < e.primary)
            e.primary = s, e.primaryStats = stats;
          ShadowFrame frame = traceShadowFrame(*e.tracer, shadowRays);
          if (frame.seconds < e.shadow) e.shadow = frame.seconds, e.shadowFrame = std::move(frame);
        }
      const Entry& first = entries[0];
      const double plainPrimary = double(first.primaryStats.primaryRays) / first.primary / 1e6;
      const double plainShadow = double(first.shadowFrame.rays) / first.shadow / 1e6;
      for (const Entry& e : entries) {
        const double primary = double(e.primaryStats.primaryRays) / e.primary / 1e6;
        const double shadow = double(e.shadowFrame.rays) / e.shadow / 1e6;
        const bool same = e.picture.rgb == first.picture.rgb &&
                          e.picture.depth == first.picture.depth &&
                          e.shadowFrame.hit == first.shadowFrame.hit;
        std::printf(
            "| %s | %d³ | %s%s | %.1f MB | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f |\n",
            name.c_str(), 1 << depth, e.label.c_str(), same ? "" : " (PICTURE DIFFERS)",
            double(e.tracer->bytes()) / 1e6, primary, shadow, primary / plainPrimary,
            shadow / plainShadow,
            double(e.primaryStats.steps) /
                double(std::max<uint64_t>(1, e.primaryStats.primaryRays)),
            double(e.shadowFrame.steps) / double(std::max<uint64_t>(1, e.shadowFrame.rays)));
        std::fflush(stdout);
        // The writer's files (follows children), not layout 0's nor the plain DAG.
        if (e.layout < 0 || e.layout == compact::kLayoutWidths) continue;
        follows.push_back("| " + name + " | " + std::to_string(1 << depth) + "³ | " + e.label +
                          " | " + followsRow(e.file->contents(), shadowRays));
      }
    }
  }
  std::printf(
      "\n| scan | grid | encoding | follows children per shadow ray | headers read per follows "
      "child, notes / alone | siblings read per follows child, notes / alone |\n");
  std::printf("|---|---|---|---:|---:|---:|\n");
  for (const std::string& row : follows) std::printf("%s\n", row.c_str());
  return 0;
}

}  // namespace
}  // namespace svodag::bench

int main(int argc, char** argv) {
  svodag::bench::Options o;
  o.cache = "/tmp/svodag-compact-trace-bench";
  if (!svodag::bench::parseBenchOptions(
          argc, argv, "compact_trace_bench", o,
          {{"--turns", [&](const std::string& v) { o.turns = std::stoi(v); }}})) {
    std::fprintf(stderr,
                 "usage: compact_trace_bench SCAN... --depths 12,14 [--cache DIR] [--size 1024] "
                 "[--threads 1] [--turns 5]\n");
    return 2;
  }
  try {
    return svodag::bench::run(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "compact_trace_bench: %s\n", e.what());
    return 1;
  }
}
