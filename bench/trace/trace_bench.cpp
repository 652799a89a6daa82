// Rays per second through the DAG, the seed's SVO encodings, OpenVDB's ray
// intersector (same voxels) and Embree (the original triangles), with the
// same camera in the same run; and what each effect costs per frame.
//   trace_bench SCAN... --depths 12,14,16 --cache DIR [--size 1024] [--threads 2]
//               [--svo-max-depth 16] [--pictures DIR]
// Prints Markdown tables (bench/trace/run.sh puts them in docs/tracing.md).
// Shadow rays are timed on their own (bench/common/shadow_frame.h), as
// compact_trace_bench times them; the options are bench/common/bench_options.h.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "bench/common/bench_options.h"
#include "bench/common/shadow_frame.h"
#include "bench/trace/peers.h"
#include "core/dag.h"
#include "core/svo.h"
#include "formats/encodings.h"
#include "formats/mesh/mesh.h"
#include "formats/svdag.h"
#include "pipeline/build.h"
#include "render/image_file.h"
#include "render/render.h"
#include "render/trace.h"

namespace svodag::bench {
namespace {

struct Options : BenchOptions {
  std::string pictures;
  int svoMaxDepth = 16;  // and each encoding only where it fits in memory
  // OpenVDB needs the voxels decoded: at 65536³ the bunny has 14.7 G voxels,
  // some 12 GB as bricks and far more as an OpenVDB tree, past this machine.
  int vdbMaxDepth = 14;
};

// One frame's time and rays: the best of `repeat` runs.
struct Frame {
  double seconds = 0;
  RenderStats stats;
};

Frame renderFrame(const Tracer& tracer, const WorldTransform& transform, const Scene& scene,
                  int repeat, Image* keep = nullptr) {
  Frame best;
  best.seconds = INFINITY;
  for (int i = 0; i < repeat; ++i) {
    RenderStats stats;
    Image image = render(tracer, transform, scene, &stats);
    if (stats.seconds < best.seconds) best = {stats.seconds, stats};
    if (keep && i == 0) *keep = std::move(image);
  }
  return best;
}

// The DAG's primary rays the peers' way: rays and hits, no shading or
// image (render's tiles and beams, through tracePrimaryRays); one frame.
struct RaysOnly {
  double seconds = INFINITY;
  uint64_t rays = 0, hits = 0;
};
RaysOnly tracePrimaryOnce(const Tracer& tracer, const CameraRays& camera, int threads) {
  struct Discard final : PixelSink {
    void beam(int, int, int, int, int, std::span<const Vec3>, std::span<const RayHit>) override {}
  } discard;
  PrimaryStats stats;
  const auto start = std::chrono::steady_clock::now();
  tracePrimaryRays(tracer, camera, {0, true, threads}, discard, &stats);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return {seconds, stats.rays, stats.hits};
}

// Steps per primary hit as the renderer traces them (from the beam's
// bound), from the eye, and from a start that only an oracle knows: a
// distance before each ray's own hit. How many steps a tighter start bound
// could save; no ray starts past its hit, so every hit must stay the same.
// Every ray starts in the deepest node that holds its start point (its
// batch's shared start), so only the bound differs.
std::string stepsRow(const Tracer& tracer, const CameraRays& camera) {
  struct Hits final : PixelSink {
    std::vector<std::pair<Vec3, RayHit>> found;
    void beam(int, int, int, int, int, std::span<const Vec3> directions,
              std::span<const RayHit> hits) override {
      for (size_t i = 0; i < hits.size(); ++i)
        if (hits[i].hit) found.emplace_back(directions[i], hits[i]);
    }
  } sink;
  tracePrimaryRays(tracer, camera, {0, true, 1}, sink);
  const double before[] = {-1, 256, 64, 16};  // -1: from the eye
  std::string row;
  uint64_t differ = 0, beamSteps = 0;
  for (const auto& [d, h] : sink.found) beamSteps += h.steps;
  char text[64];
  std::snprintf(text, sizeof text, " %.1f |", double(beamSteps) / double(sink.found.size()));
  row += text;
  for (double b : before) {
    uint64_t steps = 0;
    for (const auto& [d, h] : sink.found) {
      // A batch of one, as the renderer's: it starts in the deepest node
      // that holds its start point, as the beam's rays start in theirs.
      RayHit r;
      tracer.traceMany(RayBatch(std::span(&camera.eye, 1), std::span(&d, 1)), kNoLimit, 0,
                       b < 0 ? 0 : std::max(0.0, h.t - b), std::span(&r, 1));
      steps += r.steps;
      differ += r.hit != h.hit || r.voxel != h.voxel;
    }
    std::snprintf(text, sizeof text, " %.1f |", double(steps) / double(sink.found.size()));
    row += text;
  }
  return row + " " + std::to_string(differ) + " |";
}

Scene sceneWith(const Options& o, bool shadows, int aoSamples) {
  Scene scene;
  scene.width = scene.height = o.size;
  scene.threads = o.threads;
  if (shadows)
    scene.effects.shadowSun = Vec3{0.3, 1.0, 0.2}, scene.effects.light = *scene.effects.shadowSun;
  if (aoSamples > 0) scene.effects.ao = AmbientOcclusion{aoSamples, 8};
  return scene;
}

// Mrays/s of each kind of ray: primary from the shading-only frame; shadow
// from a frame of shadow rays alone (bench/common/shadow_frame.h: the
// batches the shaded frame traces, recorded once, traced on one thread, per
// processor second); AO from what it adds to the frame with shadows.
struct RayRates {
  double primary = 0, shadow = 0, ao = 0;
  uint64_t hits = 0;
};

RayRates measure(const Tracer& tracer, const WorldTransform& transform, const Options& o) {
  const std::vector<ShadowBatch> shadowRays =
      recordShadowRays(tracer, transform, sceneWith(o, true, 0));
  // The frames in turns, best of 5 (the AO frames of 3): a burst of load on
  // this shared machine then slows a turn of all of them, not one of them.
  Frame shading, shadows, ao;
  shading.seconds = shadows.seconds = ao.seconds = INFINITY;
  ShadowFrame shadowOnly;
  shadowOnly.seconds = INFINITY;
  for (int turn = 0; turn < 5; ++turn) {
    auto keepBest = [](Frame& best, const Frame& f) {
      if (f.seconds < best.seconds) best = f;
    };
    keepBest(shading, renderFrame(tracer, transform, sceneWith(o, false, 0), 1));
    if (ShadowFrame f = traceShadowFrame(tracer, shadowRays); f.seconds < shadowOnly.seconds)
      shadowOnly = std::move(f);
    if (turn < 3) {
      keepBest(shadows, renderFrame(tracer, transform, sceneWith(o, true, 0), 1));
      keepBest(ao, renderFrame(tracer, transform, sceneWith(o, true, 16), 1));
    }
  }
  RayRates r;
  r.primary = double(shading.stats.primaryRays) / shading.seconds / 1e6;
  r.shadow = double(shadowOnly.rays) / std::max(1e-9, shadowOnly.seconds) / 1e6;
  r.ao = double(ao.stats.aoRays) / std::max(1e-9, ao.seconds - shadows.seconds) / 1e6;
  r.hits = shading.stats.hits;
  return r;
}

std::string mega(double bytes) {
  char text[32];
  std::snprintf(text, sizeof text, "%.1f MB", bytes / 1e6);
  return text;
}

int run(const Options& o) {
  std::filesystem::create_directories(o.cache);
  std::string speedRows, peerRows, effectRows, stepRows;
  for (const std::string& scan : o.scans) {
    const std::string name = std::filesystem::path(scan).stem().string();
    const TriangleMesh mesh = readMesh(scan);
    const EmbreePeer embree(mesh);
    for (int depth : o.depths) {
      const std::string dagPath = o.cache + "/" + name + "-d" + std::to_string(depth) + ".svdag";
      if (!std::filesystem::exists(dagPath)) {
        BuildOptions build;
        build.inputs = {scan};
        build.output = dagPath;
        build.depth = depth;
        build.threads = o.threads;
        svodag::build(build);
      }
      const SvdagFile file = SvdagFile::open(dagPath);
      const DagView& dag = file.contents().dag;
      const WorldTransform& transform = file.contents().transform;
      const std::string grid = name + " | " + std::to_string(1 << depth) + "³";
      std::fprintf(stderr, "trace_bench: %s depth %d\n", name.c_str(), depth);

      // The DAG, and what each effect costs on it.
      const auto dagTracer = makeDagTracer(dag);
      const RayRates dagRates = measure(*dagTracer, transform, o);
      auto row = [&](const std::string& structure, uint64_t bytes, const RayRates& r) {
        char text[256];
        std::snprintf(text, sizeof text, "| %s | %s | %s | %.1f | %.1f | %.1f |\n", grid.c_str(),
                      structure.c_str(), mega(double(bytes)).c_str(), r.primary, r.shadow, r.ao);
        speedRows += text;
      };
      row("DAG (.svdag)", dagTracer->bytes(), dagRates);
      // The same DAG copied into the tracing layout (DagLayout::Tracing).
      const auto copyStart = std::chrono::steady_clock::now();
      std::unique_ptr<Tracer> copiedTracer = makeDagTracer(dag, DagLayout::Tracing);
      const double copySeconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - copyStart).count();
      const RayRates copiedRates = measure(*copiedTracer, transform, o);
      row("DAG, tracing layout (copied in " + std::to_string(int(copySeconds * 1000)) + " ms)",
          copiedTracer->bytes(), copiedRates);
      // Primary rays only, in other ways: each from the eye (no beams), and
      // stopping at cubes one pixel wide (Scene::lodPixels).
      auto primaryRow = [&](const std::string& label, const Scene& scene) {
        const Frame f = renderFrame(*dagTracer, transform, scene, 3);
        char text[256];
        std::snprintf(text, sizeof text, "| %s | %s | %s | %.1f | - | - |\n", grid.c_str(),
                      label.c_str(), mega(double(dagTracer->bytes())).c_str(),
                      double(f.stats.primaryRays) / f.seconds / 1e6);
        speedRows += text;
      };
      Scene noBeams = sceneWith(o, false, 0), lod = sceneWith(o, false, 0);
      noBeams.beams = false;
      lod.lodPixels = 1;
      primaryRow("DAG, no beams", noBeams);
      primaryRow("DAG, LOD 1 pixel", lod);
      {
        std::string cells;
        const int aoSamples[] = {0, 0, 4, 16, 64};
        for (int i = 0; i < 5; ++i) {
          Image picture;
          const bool keep = !o.pictures.empty() && i == 3;
          const Frame f = renderFrame(*dagTracer, transform, sceneWith(o, i > 0, aoSamples[i]),
                                      i < 2 ? 3 : 1, keep ? &picture : nullptr);
          char text[64];
          std::snprintf(text, sizeof text, " %.0f ms |", f.seconds * 1e3);
          cells += text;
          if (keep) {
            std::filesystem::create_directories(o.pictures);
            writeImage(picture, o.pictures + "/" + name + "-d" + std::to_string(depth) + ".png");
          }
        }
        effectRows += "| " + grid + " |" + cells + "\n";
      }
      // The peers, primary rays from the same camera.
      const CameraRays camera =
          cameraRays(sceneWith(o, false, 0), transform, framingBox(*dagTracer));
      // The DAG and its peers take turns, best of 9 rounds each: a burst of
      // load on this shared machine then slows one round of all of them,
      // not all the rounds of one.
      std::unique_ptr<VdbPeer> vdb;
      if (depth <= o.vdbMaxDepth) vdb = std::make_unique<VdbPeer>(decodeDag(dag));
      PeerResult embreePrimary, vdbPrimary;
      embreePrimary.seconds = vdbPrimary.seconds = INFINITY;
      RaysOnly inPlaceOnly, dagOnly;
      for (int round = 0; round < 9; ++round) {
        auto keepBest = [](auto& best, const auto& run) {
          if (run.seconds < best.seconds) best = run;
        };
        keepBest(dagOnly, tracePrimaryOnce(*copiedTracer, camera, o.threads));
        keepBest(inPlaceOnly, tracePrimaryOnce(*dagTracer, camera, o.threads));
        keepBest(embreePrimary, embree.tracePrimary(camera, transform, o.threads));
        if (vdb) keepBest(vdbPrimary, vdb->tracePrimary(camera, o.threads));
      }
      const PeerResult embreeShadow =
          embree.traceShadow(camera, transform, Vec3{0.3, 1.0, 0.2}, o.threads);
      stepRows += "| " + grid + " |" + stepsRow(*copiedTracer, camera) + "\n";
      const double inPlaceRate = double(inPlaceOnly.rays) / inPlaceOnly.seconds / 1e6;
      const double dagRate = double(dagOnly.rays) / dagOnly.seconds / 1e6;
      const double embreeRate = double(embreePrimary.rays) / embreePrimary.seconds / 1e6;
      const double embreeShadowRate = double(embreeShadow.rays) / embreeShadow.seconds / 1e6;
      std::string vdbCells = "- (needs the voxels decoded: past this machine's memory) | - |",
                  vdbHits = "-";
      if (vdb) {
        const double vdbRate = double(vdbPrimary.rays) / vdbPrimary.seconds / 1e6;
        char cells[128];
        std::snprintf(cells, sizeof cells, "%.1f | **%.1f×** |", vdbRate, dagRate / vdbRate);
        vdbCells = cells;
        vdbHits = std::to_string(vdbPrimary.hits);
      }
      char text[512];
      std::snprintf(
          text, sizeof text,
          "| %s | %.1f | %.1f | %.1f | %s %.1f | **%.2f×** | %.1f / %.1f | %llu / %s / %llu |\n",
          grid.c_str(), dagRate, inPlaceRate, copiedRates.primary, vdbCells.c_str(), embreeRate,
          dagRate / embreeRate, copiedRates.shadow, embreeShadowRate,
          static_cast<unsigned long long>(dagOnly.hits), vdbHits.c_str(),
          static_cast<unsigned long long>(embreePrimary.hits));
      peerRows += text;
      // The seed's SVO encodings, from the same voxels, last, with the
      // tracing layout's copy let go: the tree expanded from the DAG (no
      // voxels decoded), then each encoding of it that fits beside the tree
      // and the mapped .svdag in 70% of the memory (sizes from the node counts).
      copiedTracer.reset();
      if (depth <= o.svoMaxDepth) {
        const TreeCounts counts = countTree(dag);
        double interior = 0;
        for (size_t l = 0; l + 1 < counts.svoNodesPerLevel.size(); ++l)
          interior += double(counts.svoNodesPerLevel[l]);
        const double leaves = double(counts.svoNodesPerLevel.back());
        const double treeBytes = 8 * interior + 8 * leaves;  // SvoNode and brick
        const double memory = double(sysconf(_SC_PHYS_PAGES)) * double(sysconf(_SC_PAGE_SIZE));
        auto encodedBytes = [&](Encoding e) {
          return double(svoEncodingBytes(e, uint64_t(interior), uint64_t(leaves)));
        };
        auto fits = [&](Encoding e) {
          return treeBytes + encodedBytes(e) + double(dagTracer->bytes()) <= 0.7 * memory;
        };
        const Svo svo = fits(Encoding::BreadthFirstSvo)
                            ? svoOfDag(dag)
                            : Svo{};  // the smallest: if it does not fit, none does
        for (Encoding e :
             {Encoding::PointerSvo, Encoding::MaskPointerSvo, Encoding::BreadthFirstSvo}) {
          if (!fits(e)) {
            speedRows +=
                "| " + grid + " | " + encodingName(e) + " | " + mega(encodedBytes(e)) + " (and " +
                mega(treeBytes) +
                " for the tree it is encoded from: past this machine's memory) | - | - | - |\n";
            continue;
          }
          std::vector<uint8_t> bytes = e == Encoding::PointerSvo       ? encodePointerSvo(svo)
                                       : e == Encoding::MaskPointerSvo ? encodeMaskPointerSvo(svo)
                                                                       : encodeBreadthFirstSvo(svo);
          const auto tracer = makeEncodedTracer(e, bytes, depth);
          row(encodingName(e), tracer->bytes(), measure(*tracer, transform, o));
        }
      }
      std::fprintf(stderr, "%s%s", speedRows.c_str(),
                   text);  // so far, in case a later size does not fit
    }
  }
  std::printf("## Rays per second on %d threads, %dx%d\n\n", o.threads, o.size, o.size);
  std::printf(
      "Mrays/s. Primary: the shading-only frame. Shadow: a frame of the shaded frame's shadow "
      "rays alone, recorded once\n"
      "and traced on one thread (`bench/common/shadow_frame.h`), Mrays per processor second. AO "
      "(16 samples, radius 8\n"
      "voxels): the time it adds to the frame with shadows.\n\n");
  std::printf(
      "| scan | grid | structure | bytes traced | primary | shadow | AO "
      "|\n|---|---|---|---|---|---|---|\n%s\n",
      speedRows.c_str());
  std::printf("## Against OpenVDB and Embree (primary rays, same camera)\n\n");
  std::printf(
      "Mrays/s, all three traced the same way: camera rays and their hits, no shading or image "
      "(the DAG through\n"
      "`tracePrimaryRays`, with its beams). \"DAG\" is the tracing layout, the ratios are its; "
      "\"in place\" traces the\n"
      "memory-mapped .svdag; \"frame\" is the tracing layout's whole shading-only frame of the "
      "first table. Shadow\n"
      "rays are the renderer's: the DAG's as in the first table (one thread, per processor "
      "second), Embree's on the\n"
      "bench's threads, per second.\n\n");
  std::printf(
      "| scan | grid | DAG Mrays/s | in place | frame | OpenVDB | DAG ÷ OpenVDB | Embree | DAG ÷ "
      "Embree | shadow DAG / Embree | hits DAG / OpenVDB / Embree |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|\n%s\n",
      peerRows.c_str());
  std::printf("## What each effect costs (DAG, time per frame)\n\n");
  std::printf(
      "| scan | grid | shading only | + shadows | + AO 4 | + AO 16 | + AO 64 "
      "|\n|---|---|---|---|---|---|---|\n%s\n",
      effectRows.c_str());
  std::printf("## Steps per primary hit, and what a tighter start would save\n\n");
  std::printf(
      "The tracing layout's primary rays that hit: their steps as the renderer traces them (from "
      "the beam's bound),\n"
      "from the eye, and from a start only an oracle knows, 256, 64 or 16 voxels before each ray's "
      "own hit. The\n"
      "last column counts hits that came out different (none should).\n\n");
  std::printf(
      "| scan | grid | from the beam's bound | from the eye | 256 before the hit | 64 before | 16 "
      "before | hits that differ |\n"
      "|---|---|---|---|---|---|---|---|\n%s",
      stepRows.c_str());
  return 0;
}

}  // namespace
}  // namespace svodag::bench

int main(int argc, char** argv) {
  svodag::bench::Options o;
  o.depths = {12, 14, 16};
  o.cache = "/tmp/svodag-trace-bench";
  o.threads = 2;
  auto number = [](int& to) { return [&to](const std::string& v) { to = std::stoi(v); }; };
  if (!svodag::bench::parseBenchOptions(
          argc, argv, "trace_bench", o,
          {{"--pictures", [&](const std::string& v) { o.pictures = v; }},
           {"--svo-max-depth", number(o.svoMaxDepth)},
           {"--vdb-max-depth", number(o.vdbMaxDepth)}})) {
    std::fprintf(stderr,
                 "usage: trace_bench SCAN... --depths 12,14,16 --cache DIR [--size 1024] "
                 "[--threads 2] [--svo-max-depth 16] [--vdb-max-depth 14] [--pictures DIR]\n");
    return 2;
  }
  try {
    return svodag::bench::run(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "trace_bench: %s\n", e.what());
    return 1;
  }
}
