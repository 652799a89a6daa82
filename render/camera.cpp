#include "render/camera.h"

#include <immintrin.h>

#include <algorithm>
#include <cmath>

#include "core/cpu_features.h"
#include "core/error.h"

namespace svodag {

Box framingBox(const Tracer& tracer) {
  const VoxelBox& b = tracer.occupied();
  if (b.empty()) return {};
  return {{double(b.lo[0]), double(b.lo[1]), double(b.lo[2])},
          {double(b.hi[0]), double(b.hi[1]), double(b.hi[2])}};
}

std::pair<double, double> distancesTo(const Box& box, const Vec3& eye) {
  const double radius = 0.5 * length(sub(box.hi, box.lo));
  const double centre = length(sub(scale(add(box.lo, box.hi), 0.5), eye));
  return {std::max(0.0, centre - radius), centre + radius};
}

// (directionsInLanes below computes the same, operation for operation: a
// change here is a change there.)
Vec3 CameraRays::directionAt(double x, double y) const {
  const double u = (2 * x / width - 1) * tanHalfFov * aspect;
  const double v = (1 - 2 * y / height) * tanHalfFov;
  return normalize(add(forward, add(scale(right, u), scale(up, v))));
}

namespace {

// CameraRays::directionAt's arithmetic for four pixels of a row at once,
// operation for operation (none fused; each is exactly rounded at any
// width), so every direction is the same bits as the scalar one's.
[[gnu::target("avx2")]] void directionsInLanes(const CameraRays& c, int x0, int y0, int x1, int y1,
                                               Vec3* out) {
  const int across = x1 - x0;
  __m256d across4[2];  // u of each column, the same on every row
  for (int k = 0; k < across; k += 4) {
    const __m256d x = _mm256_add_pd(_mm256_setr_pd(x0 + k, x0 + k + 1, x0 + k + 2, x0 + k + 3),
                                    _mm256_set1_pd(0.5));
    across4[k / 4] =
        _mm256_mul_pd(_mm256_mul_pd(_mm256_sub_pd(_mm256_div_pd(_mm256_mul_pd(_mm256_set1_pd(2), x),
                                                                _mm256_set1_pd(c.width)),
                                                  _mm256_set1_pd(1)),
                                    _mm256_set1_pd(c.tanHalfFov)),
                      _mm256_set1_pd(c.aspect));
  }
  for (int y = y0; y < y1; ++y) {
    const double v = (1 - 2 * (y + 0.5) / c.height) * c.tanHalfFov;
    for (int k = 0; k < across; k += 4) {
      const __m256d u = across4[k / 4];
      __m256d d[3];
      for (int a = 0; a < 3; ++a)
        d[a] = _mm256_add_pd(_mm256_set1_pd(c.forward[a]),
                             _mm256_add_pd(_mm256_mul_pd(_mm256_set1_pd(c.right[a]), u),
                                           _mm256_set1_pd(c.up[a] * v)));
      const __m256d squared =
          _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(d[0], d[0]), _mm256_mul_pd(d[1], d[1])),
                        _mm256_mul_pd(d[2], d[2]));
      const __m256d inverse = _mm256_div_pd(_mm256_set1_pd(1), _mm256_sqrt_pd(squared));
      alignas(32) double lanes[3][4];
      for (int a = 0; a < 3; ++a) _mm256_store_pd(lanes[a], _mm256_mul_pd(d[a], inverse));
      for (int i = 0; i < 4 && k + i < across; ++i)
        *out++ = {lanes[0][i], lanes[1][i], lanes[2][i]};
    }
  }
}

}  // namespace

void CameraRays::directions(int x0, int y0, int x1, int y1, Vec3* out) const {
  if (x1 - x0 > 8)
    throw Error(ErrorKind::Internal, "CameraRays::directions: more than 8 pixels across");
  if (hasAvx2()) return directionsInLanes(*this, x0, y0, x1, y1, out);
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) *out++ = direction(x, y);
}

CameraRays cameraRays(const Scene& scene, const WorldTransform& transform, const Box& box) {
  const Camera& cam = scene.camera;
  CameraRays out;
  out.width = scene.width, out.height = scene.height;
  out.aspect = double(scene.width) / scene.height;
  const double halfFov = cam.fovDegrees * M_PI / 360;
  out.tanHalfFov = std::tan(halfFov);
  Vec3 upHint{0, 1, 0};
  if (cam.fit) {
    // A sphere around the occupied box fills the field of view.
    const Vec3 centre = scale(add(box.lo, box.hi), 0.5);
    const double radius = 0.5 * length(sub(box.hi, box.lo)) + 1;
    const double az = cam.azimuthDegrees * M_PI / 180, el = cam.elevationDegrees * M_PI / 180;
    const Vec3 toCamera = {std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az)};
    out.eye = add(centre, scale(toCamera, radius / std::sin(halfFov)));
    out.forward = scale(toCamera, -1);
  } else {
    auto toVoxels = [&](const Vec3& w) {
      return scale(sub(w, transform.origin), 1.0 / transform.voxelSize);
    };
    out.eye = toVoxels(cam.position);
    out.forward = normalize(sub(toVoxels(cam.target), out.eye));
    upHint = normalize(cam.up);
  }
  if (length(cross(out.forward, upHint)) < 1e-3)
    upHint = std::abs(out.forward[2]) < 0.9 ? Vec3{0, 0, 1} : Vec3{1, 0, 0};
  out.right = normalize(cross(out.forward, upHint));
  out.up = cross(out.right, out.forward);
  return out;
}

}  // namespace svodag
