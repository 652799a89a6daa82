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

namespace {

// The ray through image point (x, y), for one x or four (the lanes of a
// __m256d, render/lanes.h), so that a beam's directions are each pixel's
// to the bit: u and v on the image plane, then the direction before it is
// normalized, into d, and its squared length.
template <class D>
[[gnu::always_inline]] inline D across(const CameraRays& c, D x) {
  return (2 * x / double(c.width) - 1) * c.tanHalfFov * c.aspect;
}
double down(const CameraRays& c, double y) { return (1 - 2 * y / c.height) * c.tanHalfFov; }
template <class D>
[[gnu::always_inline]] inline D unnormalized(const CameraRays& c, D u, double v, D (&d)[3]) {
  for (int a = 0; a < 3; ++a)
    d[a] = c.forward[size_t(a)] + (c.right[size_t(a)] * u + c.up[size_t(a)] * v);
  return d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
}

}  // namespace

Vec3 CameraRays::directionAt(double x, double y) const {
  double d[3];
  const double inverse = 1.0 / std::sqrt(unnormalized(*this, across(*this, x), down(*this, y), d));
  return {d[0] * inverse, d[1] * inverse, d[2] * inverse};
}

namespace {

// directionAt for four pixels of a row at once.
[[gnu::target("avx2")]] void directionsInLanes(const CameraRays& c, int x0, int y0, int x1, int y1,
                                               Vec3* out) {
  const int width = x1 - x0;
  __m256d u[2];  // of each column, the same on every row
  for (int k = 0; k < width; k += 4)
    u[k / 4] = across(c, __m256d{double(x0 + k) + 0.5, double(x0 + k + 1) + 0.5,
                                 double(x0 + k + 2) + 0.5, double(x0 + k + 3) + 0.5});
  for (int y = y0; y < y1; ++y) {
    const double v = down(c, y + 0.5);
    for (int k = 0; k < width; k += 4) {
      __m256d d[3];
      const __m256d inverse = 1.0 / _mm256_sqrt_pd(unnormalized(c, u[k / 4], v, d));
      alignas(32) double lanes[3][4];
      for (int a = 0; a < 3; ++a) _mm256_store_pd(lanes[a], d[a] * inverse);
      for (int i = 0; i < 4 && k + i < width; ++i) *out++ = {lanes[0][i], lanes[1][i], lanes[2][i]};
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
