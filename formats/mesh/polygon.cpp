#include "formats/mesh/polygon.h"

#include <algorithm>
#include <cmath>

namespace svodag {

namespace {

struct Point2 {
  double x, y;
  bool operator==(const Point2&) const = default;
};

// The sign of the turn a -> b -> c: +1 left (the polygon's way once
// projected), -1 right, 0 when within rounding of straight. The terms are
// products of differences of input doubles, so the error is a few ulps of
// their magnitude; 1e-12 of it is far above that.
int turn(const Point2& a, const Point2& b, const Point2& c) {
  const double left = (b.x - a.x) * (c.y - a.y), right = (b.y - a.y) * (c.x - a.x);
  const double bound = 1e-12 * (std::fabs(left) + std::fabs(right));
  const double d = left - right;
  return d > bound ? 1 : d < -bound ? -1 : 0;
}

// Ear-clipping over the projected corners, which turn left overall. Only
// reflex (or straight) corners can lie inside an ear of a simple polygon, so
// only they are tested; a corner at the same place as the ear's own corners
// (a polygon that touches itself there) does not block it. Every corner is
// clipped with a triangle, straight and repeated ones too, so a polygon of n
// corners gives n - 2 triangles, bounded by its outline in 3D: such a
// triangle has no area in the projection but may have some in space (a
// non-planar polygon seen edge-on there).
class EarClipper {
 public:
  EarClipper(const std::vector<Point2>& q, PolygonTriangulation& result) : q_(q), result_(result) {}

  void run() {
    runClipping();
    result_.work = work_;
  }

 private:
  void runClipping() {
    const auto n = static_cast<uint32_t>(q_.size());
    prev_.assign(n, 0);
    next_.assign(n, 0);
    removed_.assign(n, false);
    reflex_.assign(n, false);
    for (uint32_t i = 0; i < n; ++i) {
      prev_[i] = (i + n - 1) % n;
      next_[i] = (i + 1) % n;
    }
    remaining_ = n;
    for (uint32_t i = 0; i < n; ++i) markReflex(i);

    uint32_t cur = 0;
    uint64_t stalled = 0;
    while (remaining_ > 3) {
      if (work_ > kMaxEarClipWork) {
        result_.tooLarge = true;
        result_.triangles.clear();
        return;
      }
      if (isEar(cur)) {
        const uint32_t after = next_[cur];
        clip(cur);
        cur = after;
        stalled = 0;
        continue;
      }
      cur = next_[cur];
      if (++stalled < remaining_) continue;
      // A whole turn without an ear.
      stalled = 0;
      if (const int64_t straight = find(cur, 0); straight >= 0) {
        // A straight, spiked or repeated corner: it encloses nothing in the projection.
        cur = next_[straight];
        clip(static_cast<uint32_t>(straight));
        continue;
      }
      result_.selfIntersecting = true;
      const int64_t convex = find(cur, 1);
      if (convex < 0) break;
      cur = next_[convex];
      clip(static_cast<uint32_t>(convex));
    }
    if (remaining_ == 3) {
      if (turn(q_[prev_[cur]], q_[cur], q_[next_[cur]]) < 0) result_.selfIntersecting = true;
      emit(cur);
      return;
    }
    // Only right turns are left (the outline crosses itself): fan the rest.
    for (uint32_t k = next_[cur]; next_[k] != cur; k = next_[k])
      result_.triangles.push_back({cur, k, next_[k]});
  }

  void markReflex(uint32_t i) {
    const bool reflex = turn(q_[prev_[i]], q_[i], q_[next_[i]]) <= 0;
    if (reflex && !reflex_[i]) reflexList_.push_back(i);
    reflex_[i] = reflex;
  }

  bool isEar(uint32_t b) {
    const uint32_t a = prev_[b], c = next_[b];
    ++work_;
    if (turn(q_[a], q_[b], q_[c]) <= 0) return false;
    for (uint32_t r : reflexList_) {
      // Counted before any skip: corners skipped because they sit on the
      // ear's own (a flower's shared centre) cost as much, and went uncounted.
      ++work_;
      if (removed_[r] || !reflex_[r] || r == a || r == b || r == c) continue;
      const Point2& p = q_[r];
      if (p == q_[a] || p == q_[b] || p == q_[c]) continue;
      // On the ear's boundary counts as inside: the diagonal a-c must not touch the outline.
      if (turn(q_[a], q_[b], p) >= 0 && turn(q_[b], q_[c], p) >= 0 && turn(q_[c], q_[a], p) >= 0)
        return false;
    }
    return true;
  }

  // The first corner from `start` on whose turn has sign `sign`, or -1.
  int64_t find(uint32_t start, int sign) {
    uint32_t k = start;
    do {
      ++work_;
      if (turn(q_[prev_[k]], q_[k], q_[next_[k]]) == sign) return k;
      k = next_[k];
    } while (k != start);
    return -1;
  }

  void emit(uint32_t b) { result_.triangles.push_back({prev_[b], b, next_[b]}); }

  void clip(uint32_t b) {
    emit(b);
    unlink(b);
  }

  void unlink(uint32_t b) {
    const uint32_t a = prev_[b], c = next_[b];
    next_[a] = c;
    prev_[c] = a;
    removed_[b] = true;
    --remaining_;
    markReflex(a);
    markReflex(c);
    // Drop the dead entries once they are most of the list.
    if (++deadSinceCompaction_ * 2 > reflexList_.size()) {
      std::erase_if(reflexList_, [&](uint32_t r) { return removed_[r] || !reflex_[r]; });
      deadSinceCompaction_ = 0;
    }
  }

  const std::vector<Point2>& q_;
  PolygonTriangulation& result_;
  std::vector<uint32_t> prev_, next_;
  std::vector<bool> removed_, reflex_;
  std::vector<uint32_t> reflexList_;
  size_t deadSinceCompaction_ = 0;
  uint64_t remaining_ = 0;
  uint64_t work_ = 0;
};

}  // namespace

void triangulatePolygon(uint64_t count, const std::function<const Point3&(uint64_t)>& cornerAt,
                        PolygonTriangulation& result) {
  result.fan = true;
  result.triangles.clear();
  result.nonPlanar = result.selfIntersecting = result.tooLarge = false;
  result.work = 0;
  if (count <= 3) return;

  // Newell's normal, from differences to corner 0 (exact-ish far from the origin).
  const Point3 origin = cornerAt(0);
  double normal[3] = {0, 0, 0};
  Point3 lo = origin, hi = origin, sum = {0, 0, 0};
  Point3 d = {0, 0, 0};  // corner k - origin
  for (uint64_t k = 1; k <= count; ++k) {
    const Point3& p = cornerAt(k % count);
    const Point3 e = {p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]};
    normal[0] += d[1] * e[2] - d[2] * e[1];
    normal[1] += d[2] * e[0] - d[0] * e[2];
    normal[2] += d[0] * e[1] - d[1] * e[0];
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], p[a]);
      hi[a] = std::max(hi[a], p[a]);
      sum[a] += e[a];
    }
    d = e;
  }
  const double length =
      std::sqrt(normal[0] * normal[0] + normal[1] * normal[1] + normal[2] * normal[2]);
  // No area at all (every corner on one line): nothing to decide, the fan is as good as any.
  if (!(length > 0) || !std::isfinite(length)) return;

  const double extent = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
  double offPlane = 0;
  for (uint64_t k = 0; k < count; ++k) {
    const Point3& p = cornerAt(k);
    double distance = 0;
    for (int a = 0; a < 3; ++a) distance += (p[a] - origin[a] - sum[a] / double(count)) * normal[a];
    offPlane = std::max(offPlane, std::fabs(distance) / length);
  }
  result.nonPlanar = offPlane > kNonPlanarTolerance * extent;

  // Project along the largest axis of the normal, turned so the outline turns left.
  int drop = 0;
  for (int a = 1; a < 3; ++a)
    if (std::fabs(normal[a]) > std::fabs(normal[drop])) drop = a;
  int u = (drop + 1) % 3, v = (drop + 2) % 3;
  if (normal[drop] < 0) std::swap(u, v);
  auto project = [&](const Point3& p) { return Point2{p[u], p[v]}; };

  const Point2 first = project(origin);
  bool fanCovers = true;
  Point2 last = project(cornerAt(1));
  for (uint64_t k = 2; k < count && fanCovers; ++k) {
    const Point2 p = project(cornerAt(k));
    fanCovers = turn(first, last, p) >= 0;
    last = p;
  }
  if (fanCovers) return;

  result.fan = false;
  if (count > kMaxEarClipCorners) {
    result.tooLarge = true;
    return;
  }
  std::vector<Point2> q;
  q.reserve(count);
  for (uint64_t k = 0; k < count; ++k) q.push_back(project(cornerAt(k)));
  EarClipper(q, result).run();
}

}  // namespace svodag
