#pragma once
// The references a user would otherwise pick, traced with the same camera
// rays as the DAG: Embree on the original triangles, OpenVDB's ray
// intersector on the same voxels. Only bench/trace includes this.
#include <algorithm>
#include <array>
#include <chrono>
#include <cstdint>
#include <memory>
#include <thread>
#include <vector>

#include "core/parallel.h"  // threadCount
#include "core/voxel_set.h"
#include "core/world.h"
#include "formats/mesh/mesh.h"
#include "render/render.h"

namespace svodag::bench {

// Runs `work` on `threads` threads (this one among them) and returns the
// wall seconds from the first start to the last finish.
template <class Work>
double runTimed(int threads, const Work& work) {
  const auto start = std::chrono::steady_clock::now();
  std::vector<std::thread> pool;
  for (int i = 1; i < threads; ++i) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

struct PeerResult {
  double seconds = 0;  // tracing only (not building the peer's structure)
  uint64_t rays = 0;
  uint64_t hits = 0;
  double buildSeconds = 0;
};

// Embree 3 (libembree-dev): one BVH over the triangles, rtcIntersect1 per
// camera ray on `threads` threads (rows dealt out like the renderer's).
// `camera` is in voxel space; `transform` maps it to world space.
class EmbreePeer {
 public:
  explicit EmbreePeer(const TriangleMesh& mesh);  // world coordinates
  ~EmbreePeer();
  PeerResult tracePrimary(const CameraRays& camera, const WorldTransform& transform, int threads) const;
  // Shadow rays (rtcOccluded1) from each primary hit towards `sun`.
  PeerResult traceShadow(const CameraRays& camera, const WorldTransform& transform, const Vec3& sun, int threads) const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

// OpenVDB: the voxels as a grid (active = set), first active voxel along
// each camera ray by OpenVDB's hierarchical DDA (tools::VolumeRayIntersector
// over the tree, then a voxel DDA inside each interval it returns).
class VdbPeer {
 public:
  VdbPeer(const VoxelSet& voxels);
  ~VdbPeer();
  PeerResult tracePrimary(const CameraRays& camera, int threads) const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace svodag::bench
