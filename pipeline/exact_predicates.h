#pragma once
// Exact geometric predicates on double inputs (CGAL's filtered exact
// predicates). They decide the rare cases the fast paths cannot: the fast
// paths send a triangle/voxel pair here whenever rounding could change the
// answer. CGAL's headers stay inside exact_predicates.cpp.
#include <array>
#include <cstdint>

namespace svodag {

// Sign (-1, 0, 1) of the orientation of (a, b, c) in the plane: the sign of
// (b - a) x (c - a).
int exactOrientation2d(double ax, double ay, double bx, double by, double cx, double cy);

// Whether the triangle (in voxel units, any shape, degenerate included)
// touches the closed unit cube whose lowest corner is `cell`.
bool exactTriangleTouchesCell(const std::array<double, 3>& v0, const std::array<double, 3>& v1,
                              const std::array<double, 3>& v2, const std::array<int64_t, 3>& cell);

}  // namespace svodag
