#include "pipeline/exact_predicates.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/intersections.h>

#include <algorithm>

namespace svodag {

namespace {

using Kernel =
    CGAL::Exact_predicates_inexact_constructions_kernel;  // filtered: exact predicates on doubles
using Point = Kernel::Point_3;

Point toPoint(const std::array<double, 3>& v) { return {v[0], v[1], v[2]}; }

}  // namespace

int exactOrientation2d(double ax, double ay, double bx, double by, double cx, double cy) {
  switch (CGAL::orientation(Kernel::Point_2(ax, ay), Kernel::Point_2(bx, by),
                            Kernel::Point_2(cx, cy))) {
    case CGAL::LEFT_TURN:
      return 1;
    case CGAL::RIGHT_TURN:
      return -1;
    default:
      return 0;
  }
}

bool exactTriangleTouchesCell(const std::array<double, 3>& v0, const std::array<double, 3>& v1,
                              const std::array<double, 3>& v2, const std::array<int64_t, 3>& cell) {
  // Cell corners are small integers, exact in double.
  const Point low{static_cast<double>(cell[0]), static_cast<double>(cell[1]),
                  static_cast<double>(cell[2])};
  const Point high{static_cast<double>(cell[0] + 1), static_cast<double>(cell[1] + 1),
                   static_cast<double>(cell[2] + 1)};
  const Kernel::Iso_cuboid_3 cube(low, high);
  const Point a = toPoint(v0), b = toPoint(v1), c = toPoint(v2);
  if (!CGAL::collinear(a, b, c)) return CGAL::do_intersect(Kernel::Triangle_3(a, b, c), cube);
  // Degenerate: the triangle is the segment between its extreme points (or
  // one point). On a line, lexicographic order is order along the line.
  auto less = [](const Point& x, const Point& y) {
    return CGAL::compare_xyz(x, y) == CGAL::SMALLER;
  };
  const Point p = std::min({a, b, c}, less), q = std::max({a, b, c}, less);
  if (p == q) return !cube.has_on_unbounded_side(p);
  return CGAL::do_intersect(Kernel::Segment_3(p, q), cube);
}

}  // namespace svodag
