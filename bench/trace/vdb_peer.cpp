// OpenVDB on the same voxels: the reference a user of sparse volumes would
// pick. The grid is in index space with the identity transform, so the
// camera rays (voxel space) go in as they are. OpenVDB's own machinery
// finds the first set voxel: tools::VolumeRayIntersector's hierarchical
// DDA gives the intervals of the ray inside leaves (or active tiles), and a
// voxel DDA walks each interval testing isValueOn.
//
// OpenVDB's DDA (math/DDA.h) takes the voxel of a point as Coord::floor of
// its index position, so along a ray voxel (i, j, k) is the cube [i, i+1)
// per axis, exactly our voxel (i, j, k): no half-voxel shift is needed.
// (The half-voxel shift, voxel centre at i, belongs to OpenVDB's
// index-to-world transforms and interpolation, neither of which is used
// here.)
#include <openvdb/math/DDA.h>
#include <openvdb/math/Ray.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/RayIntersector.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <chrono>
#include <mutex>
#include <thread>
#include <vector>

#include "bench/trace/peers.h"
#include "core/error.h"
#include "formats/vdb_bricks.h"

namespace svodag::bench {

namespace {

using Grid = openvdb::BoolGrid;
using Intersector = openvdb::tools::VolumeRayIntersector<Grid>;
using IndexRay = Intersector::RayType;  // math::Ray<double>

void initializeOpenVdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

// The first active voxel along `ray` (index space), or none. `intersector`
// and `accessor` belong to the calling thread.
template <class Accessor>
bool firstActiveVoxel(Intersector& intersector, Accessor& accessor, const IndexRay& ray) {
  if (!intersector.setIndexRay(ray)) return false;  // misses the active bounding box
  double t0 = 0, t1 = 0;
  while (intersector.march(t0, t1)) {
    // [t0, t1] crosses leaves (or active tiles) that hold active voxels:
    // walk it voxel by voxel, front to back.
    openvdb::math::DDA<IndexRay, 0> dda(ray, t0, t1);
    do {
      if (accessor.isValueOn(dda.voxel())) return true;
    } while (dda.step());
  }
  return false;
}

}  // namespace

struct VdbPeer::State {
  Grid::Ptr grid;
  std::unique_ptr<Intersector>
      intersector;  // null when there are no voxels (OpenVDB refuses an empty grid)
  double buildSeconds = 0;
};

VdbPeer::VdbPeer(const VoxelSet& voxels) : state_(std::make_unique<State>()) {
  initializeOpenVdb();
  State& s = *state_;
  // The build is the grid plus the intersector's own copy of its topology
  // (and bounding box): what a user of OpenVDB pays before the first ray.
  const auto start = std::chrono::steady_clock::now();
  s.grid = Grid::create(false);  // identity transform: index space is our voxel space
  activateVoxels(
      *s.grid, voxels);  // active = set; the values stay false, the intersector reads the topology
  if (!s.grid->empty()) {
    try {
      s.intersector = std::make_unique<Intersector>(*s.grid);
    } catch (const openvdb::Exception& e) {
      throw Error(ErrorKind::Usage,
                  std::string("OpenVDB peer: cannot make the ray intersector: ") + e.what());
    }
  }
  s.buildSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

VdbPeer::~VdbPeer() = default;

PeerResult VdbPeer::tracePrimary(const CameraRays& camera, int threads) const {
  const State& s = *state_;
  std::atomic<int> nextRow{0};
  std::atomic<uint64_t> hits{0};
  auto work = [&] {
    if (!s.intersector) return;
    // Each thread its own intersector (a shallow copy: the tree is shared,
    // the accessor and the ray are not) and its own accessor.
    Intersector intersector(*s.intersector);
    auto accessor = s.grid->getConstAccessor();
    const openvdb::Vec3d eye(camera.eye[0], camera.eye[1], camera.eye[2]);
    uint64_t myHits = 0;
    for (int y; (y = nextRow.fetch_add(1)) < camera.height;) {
      for (int x = 0; x < camera.width; ++x) {
        const Vec3 d = camera.direction(x, y);
        // From the eye on (t0 = 0), like the DAG's rays.
        const IndexRay ray(eye, openvdb::Vec3d(d[0], d[1], d[2]), 0.0);
        myHits += firstActiveVoxel(intersector, accessor, ray);
      }
    }
    hits += myHits;
  };
  PeerResult result;
  result.seconds = runTimed(threadCount(threads), work);
  result.rays = uint64_t(camera.width) * uint64_t(camera.height);
  result.hits = hits;
  result.buildSeconds = s.buildSeconds;
  return result;
}

}  // namespace svodag::bench
