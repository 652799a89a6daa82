#pragma once
// The camera in voxel space: where the eye is and the direction of the ray
// through any point of the image, framed on the occupied voxels or placed
// by the scene in world units.
#include <utility>

#include "core/vector.h"
#include "core/world.h"
#include "render/scene.h"
#include "render/trace.h"

namespace svodag {

// What "fit" frames, in voxels: the box of the set voxels (Tracer::occupied).
struct Box {
  Vec3 lo{0, 0, 0}, hi{0, 0, 0};
};
Box framingBox(const Tracer& tracer);

// Bounds on the distance from `eye` to any point of the box (through the
// sphere around it): near is 0 when the eye is inside.
std::pair<double, double> distancesTo(const Box& box, const Vec3& eye);

// The camera in voxel space: the ray through pixel (x, y) is eye +
// t * direction(x, y), with unit direction.
struct CameraRays {
  Vec3 eye, forward, right, up;
  double tanHalfFov = 0, aspect = 1;
  int width = 1, height = 1;
  Vec3 direction(int x, int y) const { return directionAt(x + 0.5, y + 0.5); }
  // Through any point of the image: pixel (x, y) spans [x, x + 1) x [y, y + 1).
  Vec3 directionAt(double x, double y) const;
  // direction(x, y) for the pixels x0 <= x < x1 (at most 8), y0 <= y < y1,
  // row by row into out: the same bits, four pixels at a time where the
  // processor has AVX2.
  void directions(int x0, int y0, int x1, int y1, Vec3* out) const;
};
CameraRays cameraRays(const Scene& scene, const WorldTransform& transform, const Box& occupied);

}  // namespace svodag
