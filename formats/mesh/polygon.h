#pragma once
// Polygons of more than three corners into triangles that cover exactly the
// polygon. A polygon is projected along the largest axis of its Newell
// normal (exact: a coordinate is dropped, so orientations are decided on the
// input doubles); where the fan from the first corner covers it (every fan
// triangle turns the polygon's way: all convex polygons and more) the fan is
// kept, as the readers have always fanned; otherwise it is ear-clipped.
#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "formats/mesh/triangle_stream.h"

namespace svodag {

// How a polygon was split.
struct PolygonTriangulation {
  // The fan from corner 0: (0, k, k + 1) for k = 1 .. n-2; `triangles` is empty.
  bool fan = true;
  // Ear-clipped: triangles as corner indices, in the polygon's winding.
  std::vector<std::array<uint32_t, 3>> triangles;
  // A corner lies off the best-fit plane by more than kNonPlanarTolerance of
  // the polygon's extent: any triangulation is a guess at the surface.
  bool nonPlanar = false;
  // No ear was left before the end (the polygon crosses itself): the rest
  // was clipped anyway, and may cover area outside the outline.
  bool selfIntersecting = false;
  // A concave polygon too large to ear-clip within kMaxEarClipWork; nothing
  // is in `triangles` and the caller reports the face.
  bool tooLarge = false;
  // Ear tests and turns taken (each corner an ear test walks past counts):
  // what kMaxEarClipWork bounds.
  uint64_t work = 0;
};

inline constexpr double kNonPlanarTolerance = 1e-4;
// Point-in-ear tests one polygon may take (about a second of one core).
inline constexpr uint64_t kMaxEarClipWork = uint64_t{1} << 28;

// Ear-clipping holds 2D corners and links for the polygon: past this many
// corners a concave polygon is tooLarge too.
inline constexpr uint64_t kMaxEarClipCorners = uint64_t{1} << 24;

// Splits the polygon of `count` corners (3 or more), corner k at cornerAt(k),
// in order; a callback rather than a copy, so that a huge convex polygon
// costs no memory. Reuses `result`'s storage.
void triangulatePolygon(uint64_t count, const std::function<const Point3&(uint64_t)>& cornerAt,
                        PolygonTriangulation& result);

}  // namespace svodag
