// The compact levels traced in place give every ray the hit of the plain
// DAG of the same voxels: distance, voxel, face and steps, on real meshes
// and random voxel sets, under both groups; and the same pictures.
#include "render/compact_trace.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <functional>
#include <random>

#include "core/symmetry.h"
#include "formats/compact.h"
#include "formats/compact_walk.h"
#include "formats/svdag.h"
#include "pipeline/build.h"
#include "core/reduce.h"
#include "render/compact_tree.h"
#include "render/render.h"
#include "tests/support/voxel_sets.h"

namespace svodag {

namespace {

constexpr SymmetryGroup kGroups[] = {SymmetryGroup::Reflections, SymmetryGroup::Full};

std::string scratch(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("svodag-compact-trace-" + std::to_string(::getpid()) + "-" + name))
      .string();
}

Dag copyOf(const DagView& view) {
  Dag dag;
  dag.depth = view.depth;
  for (auto level : view.interior) dag.interior.emplace_back(level.begin(), level.end());
  dag.leaves.assign(view.leaves.begin(), view.leaves.end());
  return dag;
}

// The plain DAG of a mesh voxelized at `depth`.
Dag meshDag(const std::string& mesh, int depth) {
  BuildOptions o;
  o.inputs = {mesh};
  o.output = scratch("mesh.svdag");
  o.depth = depth;
  o.threads = 2;
  buildInMemory(o);
  Dag dag = copyOf(SvdagFile::open(o.output).contents().dag);
  std::filesystem::remove(o.output);
  return dag;
}

std::vector<std::span<const uint8_t>> spansOf(const CompactLevels& c) {
  std::vector<std::span<const uint8_t>> out;
  for (const auto& level : c.levels) out.emplace_back(level);
  return out;
}

// A voxel set whose nodes mix children met once (fresh random content) with
// shared ones (one pattern per size, repeated) and empty ones, at every
// level: in layout 1 its nodes have several follows children with shared
// ones between them.
VoxelSet mixedVoxels(int depth, uint64_t seed) {
  std::mt19937_64 random(seed);
  std::vector<std::vector<uint64_t>> shared;  // shared[k]: the keys of the pattern 2^k wide
  shared.resize(size_t(depth));
  std::function<void(int, uint64_t, std::vector<uint64_t>&)> fill =
      [&](int k, uint64_t base, std::vector<uint64_t>& keys) {
        if (k == 2) {  // a brick, about an eighth set
          const uint64_t brick = random() & random() & random();
          for (uint64_t b = 0; b < 64; ++b)
            if (brick >> b & 1) keys.push_back(base + b);
          return;
        }
        const uint64_t childKeys = uint64_t{1} << (3 * (k - 1));  // Morton keys of a child's cube
        for (uint64_t o = 0; o < 8; ++o) {
          const uint64_t at = base + o * childKeys;
          const uint64_t choice = random() % 8;
          if (choice < 2) continue;  // empty
          if (choice < 4) {
            for (const uint64_t key : shared[size_t(k - 1)]) keys.push_back(at + key);
          } else {
            fill(k - 1, at, keys);
          }
        }
      };
  for (int k = 2; k < depth; ++k) fill(k, 0, shared[size_t(k)]);
  std::vector<uint64_t> keys;
  fill(depth, 0, keys);
  return voxelSetFromKeys(depth, std::move(keys));
}

// Each interior level's view, with its nodes' byte offsets and headers in stored order.
std::vector<std::pair<const CompactLevelView*, std::vector<std::pair<uint64_t, uint32_t>>>> nodesOf(
    const std::vector<CompactLevelView>& views, const CompactLevels& levels) {
  std::vector<std::pair<const CompactLevelView*, std::vector<std::pair<uint64_t, uint32_t>>>> out;
  for (size_t l = 0; l + 1 < levels.levels.size(); ++l) {
    out.push_back({&views[l], {}});
    walkCompactNodes(
        levels.levels[l], [](uint64_t, const char*) {},
        [&](uint64_t at) {
          out.back().second.push_back({at, views[l].header(at)});
        },
        [](uint64_t, uint64_t) {}, levels.levels[l + 1], l + 2 == levels.levels.size());
  }
  return out;
}

// Whether a header has two follows children with a stored (shared) one between them.
bool sharedBetweenFollows(uint32_t header) {
  int follows = 0;
  bool storedAfterFollows = false;
  for (int o = 0; o < 8; ++o) {
    const uint32_t code = header >> (2 * o) & 3;
    if (code == 3 && storedAfterFollows) return true;
    if (code == 3) ++follows;
    storedAfterFollows = storedAfterFollows || (follows > 0 && (code == 1 || code == 2));
  }
  return false;
}

struct Ray {
  std::array<double, 3> origin, direction;
};

// Random rays from outside and inside the grid, rays along the axes on
// voxel faces and through voxel centres, and diagonals through corners.
std::vector<Ray> testRays(int depth, uint64_t seed) {
  const double n = double(int64_t{1} << depth);
  std::mt19937_64 random(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  std::uniform_int_distribution<int64_t> cell(0, int64_t{1} << depth);
  std::vector<Ray> rays;
  for (int i = 0; i < 1500; ++i) {
    std::array<double, 3> from, to;
    for (int a = 0; a < 3; ++a) from[a] = -0.5 * n + 2 * n * unit(random), to[a] = n * unit(random);
    rays.push_back({from, {to[0] - from[0], to[1] - from[1], to[2] - from[2]}});
  }
  for (int i = 0; i < 600; ++i) {  // along an axis, either way, on a grid plane or a cell centre
    const int axis = i % 3, sign = i / 3 % 2 ? 1 : -1;
    std::array<double, 3> o, d{0, 0, 0};
    for (int a = 0; a < 3; ++a) o[a] = double(cell(random)) + (i / 6 % 2 ? 0.5 : 0.0);
    o[axis] = sign > 0 ? -1.0 : n + 1;
    d[axis] = sign;
    rays.push_back({o, d});
  }
  for (int i = 0; i < 600; ++i) {  // diagonals from voxel corners, every octant of directions
    std::array<double, 3> o, d;
    for (int a = 0; a < 3; ++a) {
      o[a] = double(cell(random));
      d[a] = (i >> a & 1) ? 1.0 : -1.0;
    }
    if (i % 4 == 0) d[i / 4 % 3] *= 2;
    rays.push_back({o, d});
  }
  return rays;
}

void expectSameHit(const RayHit& plain, const RayHit& compact, const std::string& what) {
  ASSERT_EQ(plain.hit, compact.hit) << what;
  EXPECT_EQ(plain.t, compact.t) << what;
  EXPECT_EQ(plain.voxel, compact.voxel) << what;
  EXPECT_EQ(plain.cubeSize, compact.cubeSize) << what;
  EXPECT_EQ(plain.axis, compact.axis) << what;
  EXPECT_EQ(plain.normalSign, compact.normalSign) << what;
  EXPECT_EQ(plain.steps, compact.steps) << what;
}

// Every ray, one at a time and in batches, with a limit and a cone.
void expectSameTraces(const Dag& dag, const std::string& what) {
  const auto plain = makeDagTracer(dag.view());
  const std::vector<Ray> rays = testRays(dag.depth, uint64_t(dag.depth) * 7919 + dag.leaves.size());
  // Every layout: the writer's per-level choice (1 or 2 per level), layout 1
  // on every level and layout 0, as files written before them have.
  for (int layout : {compact::kLayoutPerLevel, compact::kLayoutFollows, compact::kLayoutWidths})
    for (SymmetryGroup g : kGroups) {
      const CompactLevels levels = encodeCompact(symmetricDagOf(dag.view(), g), layout);
      const std::string name =
          what + " group " + std::to_string(groupSize(g)) + " layout " + std::to_string(layout);
      for (int interleave : {1, 4}) {
        const auto compact = makeCompactTracer(dag.depth, spansOf(levels), interleave);
        EXPECT_EQ(compact->bytes(), levels.bytes());
        EXPECT_EQ(compact->bounds().lo, plain->bounds().lo) << name;
        EXPECT_EQ(compact->bounds().hi, plain->bounds().hi) << name;
        EXPECT_EQ(compact->occupied().lo, plain->occupied().lo) << name;
        EXPECT_EQ(compact->occupied().hi, plain->occupied().hi) << name;
        size_t hits = 0;
        std::vector<std::array<double, 3>> onFaces;  // a little above each face hit
        for (size_t i = 0; i < rays.size(); ++i) {
          const Ray& r = rays[i];
          const RayHit hit = compact->trace(r.origin, r.direction);
          hits += hit.hit;
          if (hit.hit && hit.normalSign != 0) {
            std::array<double, 3> from;
            for (int a = 0; a < 3; ++a) from[a] = double(hit.voxel[a]) + 0.5;
            from[hit.axis] += hit.normalSign * (0.5 + 1e-4);
            onFaces.push_back(from);
            // The bricks around the voxel, as smooth normals read them.
            std::array<int64_t, 3> corner;
            for (int a = 0; a < 3; ++a) corner[a] = (hit.voxel[a] - 2) >> 2 << 2;
            EXPECT_EQ(plain->bricksAt(corner), compact->bricksAt(corner)) << name << " ray " << i;
          }
          expectSameHit(plain->trace(r.origin, r.direction), hit,
                        name + " ray " + std::to_string(i));
          const double limit = double(int64_t{1} << dag.depth) * 0.7;
          expectSameHit(plain->trace(r.origin, r.direction, limit, 0.002),
                        compact->trace(r.origin, r.direction, limit, 0.002),
                        name + " cone ray " + std::to_string(i));
        }
        EXPECT_GT(hits, rays.size() / 10) << name << ": rays that hit something";
        // A batch sharing one origin (primary rays from an eye), and the beam bound.
        const std::array<double, 3> eye = rays[0].origin;
        std::vector<std::array<double, 3>> directions;
        for (const Ray& r : rays) directions.push_back(r.direction);
        std::vector<RayHit> plainHits(rays.size()), compactHits(rays.size());
        const std::array<std::array<double, 3>, 1> eyes = {eye};
        plain->traceMany(RayBatch(eyes, directions), kNoLimit, 0, 0, plainHits);
        compact->traceMany(RayBatch(eyes, directions), kNoLimit, 0, 0, compactHits);
        for (size_t i = 0; i < rays.size(); ++i)
          expectSameHit(plainHits[i], compactHits[i], name + " batch ray " + std::to_string(i));
        // A batch from the faces towards one sun (a beam's shadow rays).
        const std::array<std::array<double, 3>, 1> sun = {{{0.3, 1, 0.2}}};
        std::vector<RayHit> plainShadows(onFaces.size()), compactShadows(onFaces.size());
        plain->traceMany(RayBatch(onFaces, sun), kNoLimit, 0, 0, plainShadows);
        compact->traceMany(RayBatch(onFaces, sun), kNoLimit, 0, 0, compactShadows);
        size_t shadowed = 0;
        for (size_t i = 0; i < onFaces.size(); ++i) {
          shadowed += compactShadows[i].hit;
          expectSameHit(plainShadows[i], compactShadows[i],
                        name + " shadow ray " + std::to_string(i));
        }
        EXPECT_GT(shadowed, 0u) << name;
        const double n = double(int64_t{1} << dag.depth);
        const std::array<std::array<double, 3>, 4> corners = {
            {{n, n * 0.9, n}, {n * 0.9, n, n}, {n * 0.8, n * 0.9, n}, {n * 0.9, n * 0.8, n}}};
        const std::array<double, 3> beamEye = {-0.3 * n, -0.2 * n, -0.4 * n};
        EXPECT_EQ(plain->beamStart(beamEye, corners, 4), compact->beamStart(beamEye, corners, 4))
            << name;
      }
    }
}

}  // namespace

TEST(CompactTrace, BricksMoveAsTheCoreTransformsThem) {
  const auto& tables = detail::CompactTransformTables::get();
  std::mt19937_64 random(3);
  for (int t = 0; t < 48; ++t)
    for (int i = 0; i < 50; ++i) {
      const uint64_t brick = random() & random();
      EXPECT_EQ(tables.moveBrick(t, brick), transformBrick(t, brick)) << t;
    }
}

TEST(CompactTrace, RandomVoxelSetsGiveThePlainDagsHits) {
  for (int depth : {3, 5, 7, 9})
    for (uint64_t seed = 1; seed <= 2; ++seed)
      expectSameTraces(reduceToDag(buildSvo(testing::randomSurfaceVoxels(depth, seed))),
                       "random depth " + std::to_string(depth) + " seed " + std::to_string(seed));
}

// Nodes with several follows children and shared ones between them, under
// both groups: their positions resolved from the note a walk keeps on its
// stack are those found from the siblings alone, the children taken in
// ascending, descending and shuffled octant order, and every ray hits as
// in the plain DAG.
TEST(CompactTrace, SeveralFollowsChildrenOfANodeGiveThePlainDagsHits) {
  for (uint64_t seed = 1; seed <= 2; ++seed) {
    const Dag dag = reduceToDag(buildSvo(mixedVoxels(7, seed)));
    for (SymmetryGroup g : kGroups) {
      const std::string name =
          "seed " + std::to_string(seed) + " group " + std::to_string(groupSize(g));
      // Layout 1 on every level: follows children wherever they can be.
      const CompactLevels levels =
          encodeCompact(symmetricDagOf(dag.view(), g), compact::kLayoutFollows);
      const std::vector<CompactLevelView> views = compactLevelViews(spansOf(levels));
      std::mt19937_64 random(seed);
      size_t mixed = 0;
      for (const auto& [view, nodes] : nodesOf(views, levels))
        for (const auto& [at, header] : nodes) {
          mixed += sharedBetweenFollows(header);
          std::array<int, 8> order = {0, 1, 2, 3, 4, 5, 6, 7};
          for (int round = 0; round < 4; ++round) {
            if (round == 1) std::reverse(order.begin(), order.end());
            if (round > 1) std::shuffle(order.begin(), order.end(), random);
            uint64_t note = 0;
            for (const int o : order) {
              if (!view->follows(header, o)) continue;
              const uint64_t alone = view->reference(at, header, o);
              const uint64_t noted = view->stored(at, header, o) |
                                     view->followsPosition(at, header, o, note) << transformBits(g);
              ASSERT_EQ(alone, noted) << name << " node " << at << " octant " << o;
            }
          }
        }
      EXPECT_GT(mixed, 10u) << name << ": nodes with a shared child between follows children";
    }
    expectSameTraces(dag, "mixed seed " + std::to_string(seed));
  }
}

TEST(CompactTrace, MeshesGiveThePlainDagsHits) {
  for (int depth : {6, 9})
    expectSameTraces(meshDag(std::string(SVODAG_SOURCE_DIR) + "/data/bunny.ply", depth),
                     "bunny " + std::to_string(depth));
  for (const char* mesh : {"armadillo.off", "bunny00.off"}) {
    const std::string path = std::string("/work/shared/data/") + mesh;
    if (!std::filesystem::exists(path)) continue;  // a checkout without the shared scans
    for (int depth : {5, 8})
      expectSameTraces(meshDag(path, depth), std::string(mesh) + " " + std::to_string(depth));
  }
}

// What `svodag render` does with a file of either version: the same picture.
TEST(CompactTrace, ACompactFileRendersThePlainFilesPicture) {
  const Dag dag = meshDag(std::string(SVODAG_SOURCE_DIR) + "/data/bunny.ply", 8);
  const WorldTransform transform{{0, 0, 0}, 0.01};
  const std::string plainPath = scratch("plain.svdag");
  writeSvdag(plainPath, dag.view(), transform, "{}");
  const SvdagFile plainFile = SvdagFile::open(plainPath);
  Scene scene;
  scene.width = 96, scene.height = 80;
  scene.effects.shadowSun = Vec3{0.3, 1, 0.2};
  scene.threads = 2;
  const Image expected = render(*makeFileTracer(plainFile.contents()), transform, scene);
  // Files of layout 0 and layout 1 on every level (written before the
  // per-level choice) open in place, validated, and give it too.
  for (int layout : {compact::kLayoutPerLevel, compact::kLayoutFollows, compact::kLayoutWidths})
    for (SymmetryGroup g : kGroups) {
      const std::string path = scratch("compact.svdag");
      writeCompactSvdag(path, dag.view(), g, transform, "{}", {}, layout);
      const SvdagFile file = SvdagFile::open(path, false);
      ASSERT_FALSE(file.contents().compactLevels.empty());
      const int rootLayout = file.contents().compactLevels[0][compact::kLayoutByte];
      if (layout == compact::kLayoutPerLevel)
        EXPECT_TRUE(rootLayout == compact::kLayoutFollows ||
                    rootLayout == compact::kLayoutWidthsInParentOrder);
      else
        EXPECT_EQ(rootLayout, layout);
      const Image image = render(*makeFileTracer(file.contents()), transform, scene);
      EXPECT_EQ(image.rgb, expected.rgb) << groupSize(g) << " layout " << layout;
      EXPECT_EQ(image.depth, expected.depth) << groupSize(g) << " layout " << layout;
      std::filesystem::remove(path);
    }
  std::filesystem::remove(plainPath);
}

}  // namespace svodag
