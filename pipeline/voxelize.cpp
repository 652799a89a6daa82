#include "pipeline/voxelize.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <limits>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "core/cpu_features.h"
#include "core/error.h"
#include "core/free_vector.h"
#include "pipeline/exact_predicates.h"
#include "core/parallel.h"

namespace svodag {

std::string modeName(VoxelMode mode) {
  switch (mode) {
    case VoxelMode::Conservative:
      return "conservative";
    case VoxelMode::Thin:
      return "thin";
    case VoxelMode::Sample:
      return "sample";
    case VoxelMode::Exact:
      return "exact";
  }
  return "?";
}

VoxelMode parseMode(const std::string& name) {
  for (VoxelMode m :
       {VoxelMode::Conservative, VoxelMode::Thin, VoxelMode::Sample, VoxelMode::Exact})
    if (modeName(m) == name) return m;
  throw Error(ErrorKind::Usage,
              "--mode " + name + ": expected conservative, thin, sample or exact");
}

Fill parseFill(const std::string& name) {
  if (name == "solid") return Fill::Solid;
  if (name == "surface") return Fill::Surface;
  throw Error(ErrorKind::Usage, "--fill " + name + ": expected surface or solid");
}

namespace {

void checkVoxelPrecision(const Bounds& bounds, double voxelSize, const std::string& name) {
  auto text = [](double x) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%.17g", x);
    return std::string(buffer);
  };
  // A subnormal voxel size has fewer than 53 bits: the grid itself would be rounded.
  if (voxelSize < std::numeric_limits<double>::min())
    throw Error(ErrorKind::Input,
                name + ": the voxel size " + text(voxelSize) +
                    " is below the smallest normal double (about 2.2e-308); scale the mesh up");
  double magnitude = 0;
  for (int a = 0; a < 3; ++a)
    magnitude = std::max({magnitude, std::abs(bounds.min[a]), std::abs(bounds.max[a])});
  // Doubles near the coordinates farther apart than a voxel: the voxels would follow the input's
  // rounding.
  if (magnitude * std::numeric_limits<double>::epsilon() > voxelSize)
    throw Error(ErrorKind::Input,
                name + ": the voxel size " + text(voxelSize) +
                    " is finer than the spacing of doubles at the mesh's coordinates (" +
                    text(magnitude) + "); move the mesh nearer the origin or use a lower depth");
}

}  // namespace

WorldTransform fitGrid(const Bounds& bounds, int depth, const std::string& name) {
  if (depth < kMinDepth || depth > kMaxDepth)
    throw Error(ErrorKind::Usage, "--depth " + std::to_string(depth) + " outside [" +
                                      std::to_string(kMinDepth) + ", " + std::to_string(kMaxDepth) +
                                      "]");
  double extent = 0;
  for (int a = 0; a < 3; ++a) extent = std::max(extent, bounds.max[a] - bounds.min[a]);
  if (!(extent > 0))
    throw Error(ErrorKind::Input, name + ": the mesh has zero extent; give --voxel-size");
  const WorldTransform t{bounds.min, extent / double(uint64_t{1} << depth)};
  if (!std::isfinite(extent) || !t.isValid() || !(t.voxelSize > 0))
    throw Error(ErrorKind::Input,
                name + ": the mesh's extent (" + std::to_string(extent) + ") gives no usable grid");
  checkVoxelPrecision(bounds, t.voxelSize, name);
  return t;
}

int depthForVoxelSize(const Bounds& bounds, double voxelSize, const std::string& name) {
  if (!(voxelSize > 0) || !std::isfinite(voxelSize))
    throw Error(ErrorKind::Usage, "--voxel-size must be a positive number");
  double extent = 0;
  for (int a = 0; a < 3; ++a) extent = std::max(extent, bounds.max[a] - bounds.min[a]);
  const double cells = extent / voxelSize;
  char size[32], count[32];
  std::snprintf(size, sizeof size, "%.17g", voxelSize);
  std::snprintf(count, sizeof count, "%.3g", cells);
  for (int depth = kMinDepth; depth <= kMaxDepth; ++depth)
    if (cells <= double(uint64_t{1} << depth)) {
      checkVoxelPrecision(bounds, voxelSize, name);  // as fitGrid does for --depth
      return depth;
    }
  throw Error(ErrorKind::Usage, name + ": --voxel-size " + size + " needs more than 2^" +
                                    std::to_string(kMaxDepth) + " voxels per axis (" + count +
                                    " along the longest extent)");
}

namespace {

// Far above the rounding error of the few operations each test does
// (about 1e-15 relative), far below any geometric feature.
constexpr double kTolerance = 1e-12;

enum class Decision { Out, In, Maybe };

Decision both(Decision a, Decision b) {
  if (a == Decision::Out || b == Decision::Out) return Decision::Out;
  if (a == Decision::Maybe || b == Decision::Maybe) return Decision::Maybe;
  return Decision::In;
}

Decision decide(double value, double error) {
  return value > error ? Decision::In : value < -error ? Decision::Out : Decision::Maybe;
}

// The exact sign (-1, 0, 1) of the orientation of (p, q, r) in the plane:
// the double determinant where it clears its error bound, else the exact
// predicate. An axis-aligned edge (p, q) needs no determinant: its sign is
// the product of two exact comparisons (faces on grid planes tie there).
int orientation2d(double px, double py, double qx, double qy, double rx, double ry) {
  auto sign = [](double x, double y) { return x > y ? 1 : x < y ? -1 : 0; };
  if (py == qy) return sign(qx, px) * sign(ry, py);
  if (px == qx) return -sign(qy, py) * sign(rx, px);
  const double l = (qx - px) * (ry - py), r = (qy - py) * (rx - px);
  const double det = l - r;
  if (std::abs(det) > kTolerance * (std::abs(l) + std::abs(r))) return det > 0 ? 1 : -1;
  return exactOrientation2d(px, py, qx, qy, rx, ry);
}

// The exact sign of the triangle normal's component along `axis`: the
// orientation of the triangle projected onto the other two axes.
int exactNormalSign(const Vec3 v[3], int axis) {
  const int a = (axis + 1) % 3, b = (axis + 2) % 3;
  return orientation2d(v[0][a], v[0][b], v[1][a], v[1][b], v[2][a], v[2][b]);
}

// Exact: whether the closed square [pa, pa + 1] x [pb, pb + 1] meets the
// convex polygon p[0..count) projected onto (a, b), with orientation s != 0
// there (a segment is the polygon (P, Q), s = 1: the line between its two
// half-planes). Two convex sets are apart iff an edge normal of one
// separates them: the square's (the bounding boxes, exact comparisons) or
// the polygon's (the square's corner furthest inside the edge lies strictly
// outside it).
bool polygonTouchesSquare(const Vec3* p, int count, int a, int b, int s, int64_t pa, int64_t pb) {
  const double x0 = double(pa), x1 = double(pa + 1), y0 = double(pb), y1 = double(pb + 1);
  double loA = p[0][a], hiA = p[0][a], loB = p[0][b], hiB = p[0][b];
  for (int i = 1; i < count; ++i)
    loA = std::min(loA, p[i][a]), hiA = std::max(hiA, p[i][a]), loB = std::min(loB, p[i][b]),
    hiB = std::max(hiB, p[i][b]);
  if (hiA < x0 || loA > x1 || hiB < y0 || loB > y1) return false;
  for (int i = 0; i < count; ++i) {
    const Vec3 &from = p[i], &to = p[(i + 1) % count];
    // The inward normal is s * (-(to_b - from_b), to_a - from_a); its signs are exact comparisons.
    const bool right = s > 0 ? to[b] < from[b] : to[b] > from[b],
               up = s > 0 ? to[a] > from[a] : to[a] < from[a];
    if (s * orientation2d(from[a], from[b], to[a], to[b], right ? x1 : x0, up ? y1 : y0) < 0)
      return false;
  }
  return true;
}

// Every test of the conservative fast path for one triangle, as affine
// functions of the cell (pa, pb, pc) that must all be >= 0 for the cell to
// touch the triangle:
//   column tests  the three edge functions of the projection onto (a, b)
//   cell tests    the plane's two (its low corner below it, its high corner
//                 above) and the three edge functions of each of the two
//                 other projections (Schwarz and Seidel 2010, 3.1)
// Each has one error bound for the whole triangle, taken at the far corner
// of its cell range: a value beyond +-bound has the sign of the exact value.
struct TriangleConstraints {
  // column: f = colA * pa + colB * pb + colK (the square touches the
  // projection); with colInsideK instead of colK, the whole square lies
  // inside it (the edge function at the square's least favourable corner)
  double colA[3], colB[3], colK[3], colInsideK[3], colError[3];
  bool columnAlways;
  // cell: f = K + A * pa + B * pb + C * pc
  double K[8], A[8], B[8], C[8], error[8];
  double normalError[3];

  TriangleConstraints(const Vec3 v[3], const Vec3& n, const int sign[3], int a, int b, int c,
                      const CellRange& range) {
    double far[3];
    for (int k = 0; k < 3; ++k)
      far[k] = double(std::max(std::abs(range.lo[k]), std::abs(range.hi[k])) + 1);
    // Edge functions of the projection onto (p, q) with orientation s, as
    // f = np * P + nq * Q + d (P, Q the cell's coordinates on axes p, q).
    auto edges = [&](int p, int q, int s, double np[3], double nq[3], double d[3], double err[3]) {
      for (int i = 0; i < 3; ++i) {
        const Vec3 e = sub(v[(i + 1) % 3], v[i]);
        np[i] = -e[q] * s;
        nq[i] = e[p] * s;
        d[i] = -(np[i] * v[i][p] + nq[i] * v[i][q]) + std::max(0.0, np[i]) + std::max(0.0, nq[i]);
        err[i] = kTolerance * (std::abs(np[i]) * (std::abs(v[i][p]) + far[p] + 1) +
                               std::abs(nq[i]) * (std::abs(v[i][q]) + far[q] + 1));
        if (s == 0)
          np[i] = 0, nq[i] = 0, d[i] = 1, err[i] = 0;  // standing on the plane: always passes
      }
    };
    edges(a, b, sign[c], colA, colB, colK, colError);
    columnAlways = sign[c] == 0;
    for (int i = 0; i < 3; ++i) colInsideK[i] = colK[i] - std::abs(colA[i]) - std::abs(colB[i]);

    // The plane: low = n.(cell - v0) + sum min(0, n_k) <= 0 and high = ... + sum max(0, n_k) >= 0.
    const Vec3 e1 = sub(v[1], v[0]), e2 = sub(v[2], v[0]);
    double planeError = 0, minOffset = 0, maxOffset = 0;
    for (int k = 0; k < 3; ++k) {
      const int p = (k + 1) % 3, q = (k + 2) % 3;
      normalError[k] = std::abs(n[k]) + std::abs(e1[p] * e2[q]) + std::abs(e1[q] * e2[p]);
      planeError += normalError[k] * (std::abs(v[0][k]) + far[k] + 1);
      minOffset += std::min(0.0, n[k]);
      maxOffset += std::max(0.0, n[k]);
    }
    const double nv0 = dot(n, v[0]);
    K[0] = nv0 - minOffset, A[0] = -n[a], B[0] = -n[b], C[0] = -n[c];
    K[1] = maxOffset - nv0, A[1] = n[a], B[1] = n[b], C[1] = n[c];
    error[0] = error[1] = kTolerance * planeError;

    // Projection onto (b, c): P = pb, Q = pc. Projection onto (c, a): P = pc, Q = pa.
    double np[3], nq[3], d[3], err[3];
    edges(b, c, sign[a], np, nq, d, err);
    for (int i = 0; i < 3; ++i)
      K[2 + i] = d[i], A[2 + i] = 0, B[2 + i] = np[i], C[2 + i] = nq[i], error[2 + i] = err[i];
    edges(c, a, sign[b], np, nq, d, err);
    for (int i = 0; i < 3; ++i)
      K[5 + i] = d[i], A[5 + i] = nq[i], B[5 + i] = 0, C[5 + i] = np[i], error[5 + i] = err[i];
  }

  Decision column(double pa, double pb) const {
    if (columnAlways) return Decision::In;
    Decision result = Decision::In;
    for (int i = 0; i < 3; ++i)
      result = both(result, decide(colA[i] * pa + colB[i] * pb + colK[i], colError[i]));
    return result;
  }

  // Rigorous: true only if the column's closed square lies inside the
  // projected triangle. Then every cell of the column that touches the plane
  // touches the triangle (the touching point projects into the triangle), so
  // the plane alone decides the column's cells. The functions are linear
  // along a row: two inside columns have only inside columns between them.
  bool columnInside(double pa, double pb) const {
    if (columnAlways) return false;
    bool inside = true;
    for (int i = 0; i < 3; ++i) inside &= colA[i] * pa + colB[i] * pb + colInsideK[i] > colError[i];
    return inside;
  }

  // The constraints' values at the column's cell 0: the plane's two (k < 2),
  // or all eight.
  void columnBases(double pa, double pb, double base[8], int count) const {
    for (int k = 0; k < count; ++k) base[k] = K[k] + A[k] * pa + B[k] * pb;
  }

  // The plane's two constraints decide the cell's place in the column: with
  // a rigorous bound on the plane's height there, the caller knows which cells
  // the plane surely touches, and asks this only for them.
  Decision planeCell(const double base[8], double pc) const {
    Decision result = Decision::In;
    for (int k = 0; k < 2; ++k) result = both(result, decide(base[k] + C[k] * pc, error[k]));
    return result;
  }

  // The six edge constraints of the two side projections (k = 2..7).
  Decision edgeCell(const double base[8], double pc, bool maybe) const {
#if defined(__SSE2__)
    const __m128d t = _mm_set1_pd(pc);
    __m128d out = _mm_setzero_pd(), unsure = _mm_setzero_pd();
    for (int k = 2; k < 8; k += 2) {
      const __m128d f = _mm_add_pd(_mm_loadu_pd(base + k), _mm_mul_pd(_mm_loadu_pd(C + k), t));
      const __m128d e = _mm_loadu_pd(error + k);
      out = _mm_or_pd(out, _mm_cmplt_pd(f, _mm_sub_pd(_mm_setzero_pd(), e)));
      unsure = _mm_or_pd(unsure, _mm_cmple_pd(f, e));
    }
    if (_mm_movemask_pd(out)) return Decision::Out;
    return maybe || _mm_movemask_pd(unsure) ? Decision::Maybe : Decision::In;
#else
    bool out = false;
    for (int k = 2; k < 8; ++k) {
      const double f = base[k] + C[k] * pc;
      out |= f < -error[k];
      maybe |= f <= error[k];
    }
    return out ? Decision::Out : maybe ? Decision::Maybe : Decision::In;
#endif
  }
};

// Cells whose closed cube meets the triangle's bounding box (exact: a
// coordinate exactly on the grid plane k touches cells k-1 and k).
CellRange touchedCells(const Vec3 v[3], int64_t gridSize) {
  CellRange r;
  for (int a = 0; a < 3; ++a) {
    const double lo = std::min({v[0][a], v[1][a], v[2][a]}),
                 hi = std::max({v[0][a], v[1][a], v[2][a]});
    r.lo[a] = std::max<int64_t>(0, int64_t(std::max(-1.0, std::ceil(lo))) - 1);
    r.hi[a] = std::min<int64_t>(gridSize - 1, int64_t(std::min(double(gridSize), std::floor(hi))));
  }
  return r;
}

CellRange intersect(const CellRange& r, const CellRange& window) {
  CellRange out;
  for (int a = 0; a < 3; ++a)
    out.lo[a] = std::max(r.lo[a], window.lo[a]), out.hi[a] = std::min(r.hi[a], window.hi[a]);
  return out;
}

bool covers(const CellRange& box, const CellRange& r) {
  for (int a = 0; a < 3; ++a)
    if (r.lo[a] < box.lo[a] || r.hi[a] > box.hi[a]) return false;
  return true;
}

bool outsideGrid(const Vec3 v[3], int64_t gridSize) {
  for (int a = 0; a < 3; ++a) {
    const double lo = std::min({v[0][a], v[1][a], v[2][a]}),
                 hi = std::max({v[0][a], v[1][a], v[2][a]});
    if (!(hi >= 0) || !(lo <= double(gridSize))) return true;
  }
  return false;
}

int dominantAxis(const Vec3& n) {
  const double x = std::abs(n[0]), y = std::abs(n[1]), z = std::abs(n[2]);
  return x >= y && x >= z ? 0 : y >= z ? 1 : 2;
}

// Cells whose centre k + 1/2 lies in [lo, hi], clamped to the grid.
int64_t firstCentre(double lo) { return int64_t(std::max(0.0, std::ceil(lo - 0.5))); }
int64_t lastCentre(double hi, int64_t gridSize) {
  return int64_t(std::min(double(gridSize - 1), std::floor(hi - 0.5)));
}

// The cell a plane height t falls in along an axis; a height exactly on a
// grid plane goes to the cell behind the face (opposite its normal).
int64_t cellOfHeight(double t, int normalSign, int64_t gridSize) {
  t = std::clamp(t, -2.0, double(gridSize) + 2);  // far outside stays outside, without overflow
  const double k = std::floor(t);
  return int64_t(k) - (t == k && normalSign > 0 ? 1 : 0);
}

// The triangle clipped to a slab, then to a column. Exactly, each of the
// four clipping planes adds at most one vertex; in double, a sliver's
// rounded vertices may zigzag across a plane, and a clip emits at most two
// vertices per edge: 3 * 2^4 is room for any input.
template <int Capacity>
struct PolygonOf {
  Vec3 p[Capacity];
  int size = 0;
};
using Polygon = PolygonOf<48>;

// The part of `in` with lo <= x[axis] <= hi (Sutherland-Hodgman, twice),
// written into `out` (a polygon of the caller's: no copy of a whole one).
// In double: each point it computes lies within a few ulps of the exact one,
// so slab bounds enlarged by far more than that lose no point of the slab.
template <int Out, int In>
void clipToSlabInto(const PolygonOf<In>& in, int axis, double lo, double hi, PolygonOf<Out>& out) {
  PolygonOf<Out> half;
  auto clip = [axis](const auto& from, auto& to, double bound, double side) {
    to.size = 0;
    if (from.size == 0) return;
    // Each vertex's side is computed once, and the next vertex found without a division.
    double dp = side * (from.p[0][axis] - bound);
    for (int i = 0; i < from.size; ++i) {
      const Vec3 &p = from.p[i], &q = from.p[i + 1 < from.size ? i + 1 : 0];
      const double dq = side * (q[axis] - bound);
      if (dp >= 0) to.p[to.size++] = p;
      if ((dp < 0) != (dq < 0)) {
        const double t = std::clamp((bound - p[axis]) / (q[axis] - p[axis]), 0.0, 1.0);
        Vec3& x = to.p[to.size++];
        for (int k = 0; k < 3; ++k) x[k] = k == axis ? bound : p[k] + t * (q[k] - p[k]);
      }
      dp = dq;
    }
  };
  clip(in, half, lo, 1.0);
  clip(half, out, hi, -1.0);
}

template <int Out = 48, int In>
PolygonOf<Out> clipToSlab(const PolygonOf<In>& in, int axis, double lo, double hi) {
  PolygonOf<Out> out;
  clipToSlabInto(in, axis, lo, hi, out);
  return out;
}

// `in` within the slab [c, c + 1) of `axis`: `in` itself when its extent
// [lo, hi] along the axis lies inside (its own clip: every vertex kept, none
// added), else its clip, made in `scratch`.
template <int N>
const PolygonOf<N>& slabPiece(const PolygonOf<N>& in, int axis, int64_t c, double lo, double hi,
                              PolygonOf<N>& scratch) {
  if (lo >= double(c) && hi <= double(c + 1)) return in;
  clipToSlabInto(in, axis, double(c), double(c + 1), scratch);
  return scratch;
}

// The cells along `axis` that a polygon computed by clipToSlab may touch,
// its computed coordinates widened by `margin`.
void cellsOfPolygon(const Polygon& poly, int axis, double margin, int64_t& first, int64_t& last) {
  double lo = INFINITY, hi = -INFINITY;
  for (int i = 0; i < poly.size; ++i)
    lo = std::min(lo, poly.p[i][axis]), hi = std::max(hi, poly.p[i][axis]);
  constexpr double kBeyondAnyGrid =
      double(int64_t{1} << (kMaxDepth + 1));  // clamped first: no overflow
  first = std::max(first, int64_t(std::ceil(std::clamp(lo - margin, -2.0, kBeyondAnyGrid))) - 1);
  last = std::min(last, int64_t(std::floor(std::clamp(hi + margin, -2.0, kBeyondAnyGrid))));
}

// The one bound on the cells a triangle may touch, for every mode: the
// triangle clipped to a row's slab pa <= x_a <= pa + 1 bounds the row's
// columns along b, and that piece clipped to a column's slab bounds its cells
// along c. Work then follows the triangle, not its bounding box (a sliver
// along the grid's diagonal has n^2 columns in its box, about n voxels).
class Footprint {
 public:
  // `extraMargin` (voxels) widens every slab and bound beyond the rounding.
  Footprint(const Vec3 v[3], const CellRange& range, double extraMargin) {
    double far = 1;
    whole_.size = 3;
    for (int k = 0; k < 3; ++k) {
      whole_.p[k] = v[k];
      for (int i = 0; i < 3; ++i) far = std::max(far, std::abs(v[k][i]));
      far = std::max(far, double(std::max(std::abs(range.lo[k]), std::abs(range.hi[k])) + 1));
    }
    margin_ = 1e-9 * far + extraMargin;  // far above the clipping's rounding (about 1e-15 of `far`)
    usable_ =
        far < 0x1p60;  // beyond 2^60 voxels the clipping's differences could overflow: no narrowing
  }

  // Narrows [first, last] to the rows along a where the triangle meets
  // `box`; false when it misses the box. A tile's window cuts a sliver's
  // bounding box in many tiles the sliver itself never reaches.
  bool rowsInBox(int a, const CellRange& box, int64_t& first, int64_t& last) const {
    if (!usable_) return true;
    const int b = (a + 1) % 3, c = (a + 2) % 3;
    Polygon piece =
        clipToSlab(whole_, b, double(box.lo[b]) - margin_, double(box.hi[b] + 1) + margin_);
    if (piece.size > 0)
      piece = clipToSlab(piece, c, double(box.lo[c]) - margin_, double(box.hi[c] + 1) + margin_);
    if (piece.size == 0) return false;
    cellsOfPolygon(piece, a, margin_, first, last);
    return first <= last;
  }

  // Narrows [first, last] to the columns along b of row pa that the
  // triangle may touch; false when it misses the row.
  bool row(int a, int64_t pa, int b, int64_t& first, int64_t& last) {
    if (!usable_) return true;
    row_ = clipToSlab(whole_, a, double(pa) - margin_, double(pa + 1) + margin_);
    if (row_.size == 0) return false;
    cellsOfPolygon(row_, b, margin_, first, last);
    return first <= last;
  }

  // Narrows [first, last] to the cells along c of column pb of the last row.
  bool column(int b, int64_t pb, int c, int64_t& first, int64_t& last) const {
    if (!usable_) return true;
    const Polygon piece = clipToSlab(row_, b, double(pb) - margin_, double(pb + 1) + margin_);
    if (piece.size == 0) return false;
    cellsOfPolygon(piece, c, margin_, first, last);
    return first <= last;
  }

 private:
  Polygon whole_, row_;
  double margin_;
  bool usable_;
};

}  // namespace

Voxelizer::Voxelizer(const WorldTransform& transform, int depth, VoxelMode mode, Fill fill)
    : transform_(transform),
      depth_(depth),
      gridSize_(int64_t{1} << depth),
      mode_(mode),
      fill_(fill),
      bricks_(depth),
      colourSums_(depth) {
  for (int a = 0; a < 3; ++a) window_.lo[a] = 0, window_.hi[a] = gridSize_ - 1;
  if (depth < kMinDepth || depth > kMaxDepth)
    throw Error(ErrorKind::Usage, "depth " + std::to_string(depth) + " out of range");
  if (!transform.isValid()) throw Error(ErrorKind::Usage, "the world transform is not valid");
}

void Voxelizer::add(std::span<const Triangle> triangles) {
  Vec3 v[3];
  for (const Triangle& t : triangles) {
    // Division, not multiplication by the inverse: one rounding per coordinate.
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a)
        v[k][a] = (t.v[k][a] - transform_.origin[a]) / transform_.voxelSize;
    addInVoxelUnits(v);
  }
}

void Voxelizer::enableColour(const std::vector<Texture>& textures) {
  if (fill_ == Fill::Solid)
    throw Error(ErrorKind::Usage, "colour is not computed with --fill solid; give --no-colour");
  textures_ = &textures;
}

void Voxelizer::add(std::span<const Triangle> triangles, std::span<const SurfaceColour> colours) {
  if (colours.size() != triangles.size())
    throw Error(ErrorKind::Internal, "a colour for each triangle expected");
  Vec3 v[3];
  for (size_t i = 0; i < triangles.size(); ++i) {
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a)
        v[k][a] = (triangles[i].v[k][a] - transform_.origin[a]) / transform_.voxelSize;
    addInVoxelUnits(v);
    if (textures_ && colours[i].coloured && !outsideGrid(v, gridSize_)) {
      if (colourQueue_.size() == colourQueue_.capacity())  // the queue counts in the share
        colourSums_.checkLimit(2 * colourQueue_.capacity() * sizeof(QueuedColour));
      colourQueue_.push_back({{v[0], v[1], v[2]}, colours[i]});
    }
  }
}

namespace {

// A convex polygon in the plane (x_a, x_b) of a triangle's projection: three
// vertices, clipped by at most six lines (a row's, a column's, a cell's
// heights); a rounded clip emits at most two vertices per edge: 3 * 2^6.
struct Polygon2 {
  double p[192][2];
  int size = 0;
};

// The part of `in` with lo <= ka x_a + kb x_b <= hi (Sutherland-Hodgman,
// twice; closed: a polygon touching a bound keeps its points on it).
void clipBetween(const Polygon2& in, double ka, double kb, double lo, double hi, Polygon2& out) {
  Polygon2 half;
  auto clip = [ka, kb](const Polygon2& from, Polygon2& to, double bound, double side) {
    to.size = 0;
    if (from.size == 0) return;
    auto value = [&](const double* x) { return ka * x[0] + kb * x[1]; };
    double vp = value(from.p[0]);
    for (int i = 0; i < from.size; ++i) {
      const double* p = from.p[i];
      const double* q = from.p[i + 1 < from.size ? i + 1 : 0];
      const double vq = value(q);
      if (side * (vp - bound) >= 0) to.p[to.size][0] = p[0], to.p[to.size][1] = p[1], ++to.size;
      if ((side * (vp - bound) < 0) != (side * (vq - bound) < 0)) {
        const double t = std::clamp((bound - vp) / (vq - vp), 0.0, 1.0);
        double* x = to.p[to.size++];
        for (int k = 0; k < 2; ++k) x[k] = p[k] + t * (q[k] - p[k]);
      }
      vp = vq;
    }
  };
  clip(in, half, lo, 1.0);
  clip(half, out, hi, -1.0);
}

// A polygon's area and centroid (its vertices' mean where it has no area),
// the shoelace taken about `origin` (small numbers: no cancellation).
void measure(const Polygon2& poly, double originA, double originB, double& area, double& xa,
             double& xb) {
  double twice = 0, sa = 0, sb = 0, ma = 0, mb = 0;
  for (int i = 0; i < poly.size; ++i) {
    const double* p = poly.p[i];
    const double* q = poly.p[i + 1 < poly.size ? i + 1 : 0];
    const double pu = p[0] - originA, pw = p[1] - originB;
    const double qu = q[0] - originA, qw = q[1] - originB;
    const double cross2 = pu * qw - qu * pw;
    twice += cross2, sa += (pu + qu) * cross2, sb += (pw + qw) * cross2;
    ma += pu, mb += pw;
  }
  area = 0.5 * std::abs(twice);
  const bool flat = !(std::abs(twice) > 1e-12);
  xa = originA + (flat ? ma / poly.size : sa / (3 * twice));
  xb = originB + (flat ? mb / poly.size : sb / (3 * twice));
}

// The fraction of a unit square on which p u + q w (u, w in [0, 1], p >= q >= 0)
// is at most x: the distribution of a plane's height over a column.
[[gnu::always_inline]] inline double squareBelow(double x, double p, double q) {
  if (x <= 0) return 0;
  if (x >= p + q) return 1;
  if (q == 0) return x / p;
  if (x <= q) return x * x / (2 * p * q);
  if (x <= p) return (x - q / 2) / p;
  const double y = p + q - x;
  return 1 - y * y / (2 * p * q);
}

// A piece's weight (ColourSum's units) from its area in voxel^2.
// Through int64_t: x86-64's conversion to uint64_t branches; an area in a cell is below 2^43.
uint64_t colourWeight(double area) { return uint64_t(int64_t(area / kColourAreaUnit + 0.5)) + 1; }

}  // namespace

// Column by column along the triangle's dominant axis c (docs/colour.md, "How
// it is computed"): one colour per column where the triangle lies over it,
// split among the column's cells by the area the plane has in each. Every
// number depends only on the triangle and the cell, not on the window.
// Two builds (core/cpu_features.h): x86-64-v2 rounds ceil and floor in one
// instruction where the baseline calls libm, and counts a brick's bits with
// popcnt; every number is the baseline's.
SVODAG_BUILT_FOR_X86_64_V2 void Voxelizer::colourTriangle(const Vec3 v[3],
                                                          const SurfaceColour& colour) {
  const CellRange loop = intersect(touchedCells(v, gridSize_), window_);
  if (loop.empty()) return;
  const Vec3 n = cross(sub(v[1], v[0]), sub(v[2], v[0]));
  const int c = dominantAxis(n);
  if (!(std::abs(n[c]) > 0) || !std::isfinite(length(n))) return;  // no area: no colour
  const int a = (c + 1) % 3, b = (c + 2) % 3;
  const TriangleColour surface(v, n, c, colour, *textures_);
  // Height along c over (x_a, x_b); area of the surface per unit of projected area.
  const double ga = -n[a] / n[c], gb = -n[b] / n[c], t0 = dot(n, v[0]) / n[c];
  const double areaScale = length(n) / std::abs(n[c]);
  const double slope2 = ga * ga + gb * gb;
  const double slopeHi = std::max(std::abs(ga), std::abs(gb)),
               slopeLo = std::min(std::abs(ga), std::abs(gb));
  const double cLo = std::min({v[0][c], v[1][c], v[2][c]}),
               cHi = std::max({v[0][c], v[1][c], v[2][c]});
  double far = 1;
  for (int k = 0; k < 3; ++k)
    for (int i = 0; i < 3; ++i) far = std::max(far, std::abs(v[k][i]));
  const double margin = 1e-9 * far;  // far above the clips' rounding: a cell is not lost to it
  // Edge functions, >= 0 inside the projection: a column whose square they all
  // pass at its worst corner lies inside it.
  const double orientation = n[c] > 0 ? 1.0 : -1.0;
  double edgeA[3], edgeB[3], edgeK[3];
  for (int i = 0; i < 3; ++i) {
    const Vec3 e = sub(v[(i + 1) % 3], v[i]);
    edgeA[i] = -e[b] * orientation;
    edgeB[i] = e[a] * orientation;
    edgeK[i] = -(edgeA[i] * v[i][a] + edgeB[i] * v[i][b]) + std::min(0.0, edgeA[i]) +
               std::min(0.0, edgeB[i]);
  }
  Polygon2 whole, row, piece, band;
  whole.size = 3;
  for (int k = 0; k < 3; ++k) whole.p[k][0] = v[k][a], whole.p[k][1] = v[k][b];
  const uint64_t maskC = 0x1249249249249249ULL << c;  // the Morton key bits of axis c
  for (int64_t pa = loop.lo[a]; pa <= loop.hi[a]; ++pa) {
    clipBetween(whole, 1, 0, double(pa), double(pa + 1), row);
    if (row.size == 0) continue;
    double wLo = INFINITY, wHi = -INFINITY;
    for (int i = 0; i < row.size; ++i)
      wLo = std::min(wLo, row.p[i][1]), wHi = std::max(wHi, row.p[i][1]);
    const int64_t pbFirst = std::max(loop.lo[b], int64_t(std::ceil(wLo - margin)) - 1);
    const int64_t pbLast = std::min(loop.hi[b], int64_t(std::floor(wHi + margin)));
    const uint64_t rowKey = spreadBits3(uint64_t(pa)) << a;
    for (int64_t pb = pbFirst; pb <= pbLast; ++pb) {
      bool inside = true;  // the square inside the projection
      for (int i = 0; i < 3; ++i)
        inside = inside && edgeA[i] * double(pa) + edgeB[i] * double(pb) + edgeK[i] > 0;
      const uint64_t columnKey = rowKey | spreadBits3(uint64_t(pb)) << b;
      if (inside) {
        // The whole square: the plane's heights over it are h +- (|ga| + |gb|) / 2,
        // their distribution squareBelow; each cell's colour at the point moved
        // along the slope to the middle of the cell's heights (about the
        // centroid of its part: the colour is affine, so about its mean there).
        const double xa = double(pa) + 0.5, xb = double(pb) + 0.5;
        const double h = t0 + ga * xa + gb * xb, half = 0.5 * (slopeHi + slopeLo);
        const double hLo = h - half, hHi = h + half;
        // The column's cells, then those in the window (whether it has one
        // cell or several must not depend on the window).
        const int64_t cellFirst = int64_t(std::ceil(hLo - margin)) - 1,
                      cellLast = int64_t(std::floor(hHi + margin));
        const int64_t first = std::max(loop.lo[c], cellFirst),
                      last = std::min(loop.hi[c], cellLast);
        if (first > last) continue;
        const bool oneColour = cellFirst == cellLast || !(hHi > hLo);
        std::array<uint64_t, 3> rgb = surface.at(xa, xb);
        uint64_t keyC = spreadBits3(uint64_t(first)) << c;
        // The fraction below the cell's floor: the one below the last cell's top.
        double below = squareBelow(double(first) - hLo, slopeHi, slopeLo);
        for (int64_t pc = first; pc <= last; ++pc, keyC = ((keyC | ~maskC) + 1) & maskC) {
          const double belowTop = squareBelow(double(pc + 1) - hLo, slopeHi, slopeLo);
          // A plane without slope counts fully in each cell it lies in.
          const double share = !(hHi > hLo) ? 1.0 : belowTop - below;
          below = belowTop;
          if (!oneColour) {
            const double middle = 0.5 * (std::max(hLo, double(pc)) + std::min(hHi, double(pc + 1)));
            const double t = (middle - h) / slope2;
            rgb = surface.at(xa + ga * t, xb + gb * t);
          }
          colourSums_.add(columnKey | keyC, colourWeight(share * areaScale), rgb);
        }
        continue;
      }
      // A part of the square: the piece over it, cut at each cell's heights.
      clipBetween(row, 0, 1, double(pb), double(pb + 1), piece);
      if (piece.size == 0) continue;
      double hLo = INFINITY, hHi = -INFINITY;
      for (int i = 0; i < piece.size; ++i) {
        const double h = t0 + ga * piece.p[i][0] + gb * piece.p[i][1];
        hLo = std::min(hLo, h), hHi = std::max(hHi, h);
      }
      hLo = std::max(hLo, cLo), hHi = std::min(hHi, cHi);
      const int64_t cellFirst = int64_t(std::ceil(hLo - margin)) - 1,
                    cellLast = int64_t(std::floor(hHi + margin));
      const int64_t first = std::max(loop.lo[c], cellFirst), last = std::min(loop.hi[c], cellLast);
      uint64_t keyC = first <= last ? spreadBits3(uint64_t(first)) << c : 0;
      for (int64_t pc = first; pc <= last; ++pc, keyC = ((keyC | ~maskC) + 1) & maskC) {
        // One cell, or a plane without slope: the whole piece (counted fully
        // in each cell it lies in); else its part between the cell's heights.
        const bool whole = cellFirst == cellLast || !(slope2 > 0);
        if (!whole) clipBetween(piece, ga, gb, double(pc) - t0, double(pc + 1) - t0, band);
        const Polygon2& part = whole ? piece : band;
        if (part.size == 0) continue;
        double area, xa, xb;
        measure(part, double(pa), double(pb), area, xa, xb);
        colourSums_.add(columnKey | keyC, colourWeight(area * areaScale), surface.at(xa, xb));
      }
    }
  }
}

void Voxelizer::colourQueued(const std::vector<Brick>& bricks,
                             const std::vector<Voxelizer*>& from) {
  uint64_t held = 0;
  for (const Voxelizer* share : from) held += share->colourQueue_.capacity() * sizeof(QueuedColour);
  if (held == 0) return;
  colourSums_.index(bricks, held);
  // In the Morton order of their centres (any order gives the same integer
  // sums): the walk then meets the dense sums about in their order, in cache.
  std::vector<std::pair<uint64_t, const QueuedColour*>> order;
  for (const Voxelizer* share : from)
    for (const QueuedColour& t : share->colourQueue_) {
      uint32_t cell[3];
      for (int a = 0; a < 3; ++a) {
        const double centre = (t.v[0][a] + t.v[1][a] + t.v[2][a]) / 3;
        cell[a] = centre > 0 ? uint32_t(std::min(centre, double(gridSize_ - 1))) : 0;
      }
      order.push_back({mortonEncode({cell[0], cell[1], cell[2]}), &t});
    }
  std::sort(order.begin(), order.end(),
            [](const auto& x, const auto& y) { return x.first < y.first; });
  for (const auto& [key, t] : order) colourTriangle(t->v, t->colour);
  for (Voxelizer* share : from) freeVector(share->colourQueue_);
}

std::vector<ColourSum> Voxelizer::takeColourSums() {
  // Not finished: no voxels to keep the sums beside, every piece a stray.
  for (const QueuedColour& t : colourQueue_) colourTriangle(t.v, t.colour);
  freeVector(colourQueue_);
  return colourSums_.takeSorted();
}

std::vector<ColourSum> Voxelizer::takeColourSumsTogether(std::vector<Voxelizer>& shares) {
  std::vector<ColourSums*> parts;
  for (Voxelizer& share : shares) {
    for (const QueuedColour& t : share.colourQueue_) share.colourTriangle(t.v, t.colour);
    freeVector(share.colourQueue_);
    parts.push_back(&share.colourSums_);
  }
  return ColourSums::takeSortedUnion(parts);
}

void Voxelizer::addInVoxelUnits(const Vec3 v[3]) {
  ++stats_.triangles;
  if (outsideGrid(v, gridSize_)) return;
  if (fill_ == Fill::Solid) return collectCrossings(v);
  switch (mode_) {
    case VoxelMode::Conservative:
      return conservative(v, false);
    case VoxelMode::Exact:
      return conservative(v, true);
    case VoxelMode::Thin:
      return thin(v);
    case VoxelMode::Sample:
      return sample(v);
  }
}

// Three builds of the hot loop (core/cpu_features.h): SSE4.1 rounds (ceil,
// floor) in one instruction where SSE2 needs eight, and x86-64-v3 has AVX2
// and fused multiply-adds. Fusing changes roundings, never voxels: every
// decision is taken against an error bound far above either rounding, and
// the ambiguous ones exactly, so each build gives `exact`'s voxels.
SVODAG_BUILT_FOR_X86_64_V2_V3 void Voxelizer::conservative(const Vec3 v[3], bool exactOnly) {
  // `range` bounds the error estimates; `loop` (range within the window) bounds
  // the cells visited, so a window changes which cells are visited, never how
  // a cell is decided.
  const CellRange range = touchedCells(v, gridSize_);
  const CellRange loop = intersect(range, window_);
  if (loop.empty()) return;
  auto exact = [&](const int64_t cell[3]) {
    ++stats_.exactTests;
    if (exactTriangleTouchesCell(v[0], v[1], v[2], {cell[0], cell[1], cell[2]}))
      bricks_.set(cell[0], cell[1], cell[2]);
  };
  const int sign[3] = {exactNormalSign(v, 0), exactNormalSign(v, 1), exactNormalSign(v, 2)};
  const Vec3 n = cross(sub(v[1], v[0]), sub(v[2], v[0]));
  const int c = dominantAxis(n);
  if ((sign[0] == 0 && sign[1] == 0 && sign[2] == 0) || n[c] == 0) {
    // Zero area (a segment or a point): walk the slabs along the segment's
    // longest axis; each slab's piece of the segment bounds its cells.
    Vec3 lo = v[0], hi = v[0];
    for (int k = 1; k < 3; ++k)
      for (int a = 0; a < 3; ++a)
        lo[a] = std::min(lo[a], v[k][a]), hi[a] = std::max(hi[a], v[k][a]);
    int longest = 0;
    for (int a = 1; a < 3; ++a)
      if (hi[a] - lo[a] > hi[longest] - lo[longest]) longest = a;
    // The segment's extreme points along the longest axis.
    const Vec3* p = &v[0];
    const Vec3* q = &v[0];
    for (int k = 1; k < 3; ++k) {
      if (v[k][longest] < (*p)[longest]) p = &v[k];
      if (v[k][longest] > (*q)[longest]) q = &v[k];
    }
    // On grid lines and planes the cells need no oracle: a segment with two
    // coordinates fixed is its own bounding box, so every cell of `loop`
    // touches it; one in a plane x_f = h (exactly collinear) touches the cells
    // of `loop` along f whose square in the other two axes it meets.
    int flatAxes = 0, flat = 0;
    for (int a = 0; a < 3; ++a)
      if (lo[a] == hi[a]) ++flatAxes, flat = a;
    if (flatAxes >= 2 && !exactOnly) {
      for (int64_t x = loop.lo[0]; x <= loop.hi[0]; ++x)
        for (int64_t y = loop.lo[1]; y <= loop.hi[1]; ++y)
          for (int64_t z = loop.lo[2]; z <= loop.hi[2]; ++z) bricks_.set(x, y, z);
      stats_.candidatePairs += uint64_t(loop.hi[0] - loop.lo[0] + 1) *
                               uint64_t(loop.hi[1] - loop.lo[1] + 1) *
                               uint64_t(loop.hi[2] - loop.lo[2] + 1);
      return;
    }
    const bool inPlane =
        !exactOnly && flatAxes == 1 && sign[0] == 0 && sign[1] == 0 && sign[2] == 0;
    const Vec3 ends[2] = {*p, *q};
    const Vec3 d = sub(*q, *p);
    int64_t cell[3];
    for (int64_t k = loop.lo[longest]; k <= loop.hi[longest]; ++k) {
      double t0 = 0, t1 = 1;
      if (d[longest] != 0) {
        t0 = std::clamp((double(k) - (*p)[longest]) / d[longest], 0.0, 1.0);
        t1 = std::clamp((double(k + 1) - (*p)[longest]) / d[longest], 0.0, 1.0);
      }
      int64_t lo2[3], hi2[3];
      for (int a = 0; a < 3; ++a) {
        const double x0 = (*p)[a] + d[a] * t0, x1 = (*p)[a] + d[a] * t1;
        const double margin = 1e-9 * (1 + std::abs(x0) + std::abs(x1));
        lo2[a] = std::max(loop.lo[a], int64_t(std::ceil(std::min(x0, x1) - margin)) - 1);
        hi2[a] = std::min(loop.hi[a], int64_t(std::floor(std::max(x0, x1) + margin)));
      }
      lo2[longest] = hi2[longest] = k;
      // Each pair sent to the oracle is a candidate too: the report's "N of M decided exactly" has
      // N <= M.
      if (lo2[0] <= hi2[0] && lo2[1] <= hi2[1] && lo2[2] <= hi2[2])
        stats_.candidatePairs += uint64_t(hi2[0] - lo2[0] + 1) * uint64_t(hi2[1] - lo2[1] + 1) *
                                 uint64_t(hi2[2] - lo2[2] + 1);
      for (cell[0] = lo2[0]; cell[0] <= hi2[0]; ++cell[0])
        for (cell[1] = lo2[1]; cell[1] <= hi2[1]; ++cell[1])
          for (cell[2] = lo2[2]; cell[2] <= hi2[2]; ++cell[2]) {
            if (!inPlane) {
              exact(cell);
            } else if (polygonTouchesSquare(ends, 2, (flat + 1) % 3, (flat + 2) % 3, 1,
                                            cell[(flat + 1) % 3], cell[(flat + 2) % 3])) {
              bricks_.set(cell[0], cell[1], cell[2]);
            }
          }
    }
    return;
  }
  // Walk columns along the axis c where the normal is largest: the plane
  // bounds each column's cells along c, the projection onto (a, b) decides
  // the column, the other two projections and the plane decide each cell.
  const int a = (c + 1) % 3, b = (c + 2) % 3;
  const TriangleConstraints tests(v, n, sign, a, b, c, range);
  // The plane's height along c over a column is linear in (pa, pb); its
  // extremes over the column's square are at corners. The candidates are
  // widened by the rounding the computed normal can carry (large only for
  // slivers); the tests then decide each candidate rigorously.
  const double ga = -n[a] / n[c], gb = -n[b] / n[c], t0 = dot(n, v[0]) / n[c];
  const double lowCorner = std::min(0.0, ga) + std::min(0.0, gb),
               highCorner = std::max(0.0, ga) + std::max(0.0, gb);
  double normalError = 0, extent = 0;
  for (int k = 0; k < 3; ++k) {
    normalError += tests.normalError[k];
    extent = std::max(extent, double(range.hi[k] - range.lo[k] + 2));
  }
  const double margin = exactOnly ? 1.0 : 1e-9;
  // One widening for the whole triangle: the rounding of t (a few operations
  // on terms up to |t0|, |pa|, |pb|, |t|) and of the normal.
  const double farA = double(std::max(std::abs(range.lo[a]), std::abs(range.hi[a])) + 1);
  const double farB = double(std::max(std::abs(range.lo[b]), std::abs(range.hi[b])) + 1);
  const double farT = std::abs(t0) + std::abs(ga) * farA + std::abs(gb) * farB + 2;
  const double widen = margin * (1 + std::abs(t0) + farA + farB + 2 * farT) +
                       kTolerance * normalError / std::abs(n[c]) * (extent + 1);
  // A plane exactly on c = v[0][c] (the exact normal lies along c; faces of
  // boxes, walls, floors): the plane test is exact, touchedCells already gives
  // the cells along c that touch it (both sides of a grid plane), and the
  // column's square against the projected triangle decides them all, exactly.
  const bool onAxisPlane =
      !exactOnly && sign[a] == 0 && sign[b] == 0;  // `exact` stays CGAL's on every pair
  // A sliver's computed normal is noise, and the plane bounds its columns'
  // cells by a wide window: the footprint bounds them instead by what the
  // triangle reaches there (and the row's columns when the projection onto
  // (a, b) has no exact area). `exact` visits every cell the plane's window
  // and the footprint (its slabs half a voxel wider than the other modes') leave.
  Footprint footprint(v, range, exactOnly ? 0.5 : 0.0);
  const bool clipToColumns = exactOnly || (!onAxisPlane && (widen > 1 || tests.columnAlways));
  // Every cell set touches the triangle: the rows where it meets the window.
  int64_t paFirst = loop.lo[a], paLast = loop.hi[a];
  if (!covers(window_, range) && !footprint.rowsInBox(a, window_, paFirst, paLast)) return;
  const uint64_t maskC = 0x1249249249249249ULL << c;  // the Morton key bits of axis c
  int64_t cell[3];
  double base[8];
  uint64_t candidates =
      0;  // counted here, added to stats_ once: a member would be stored every column
  stats_.rows += uint64_t(std::max<int64_t>(0, paLast - paFirst + 1));
  for (int64_t pa = paFirst; pa <= paLast; ++pa) {
    // The columns of this row that the projection onto (a, b) may touch. A
    // column outside [lo, hi] has a computed edge function below -colError
    // (the bound is far above the rounding of lo and hi), so it is out; each
    // column inside is still decided by the rigorous test.
    int64_t pbFirst = loop.lo[b], pbLast = loop.hi[b];
    int64_t insideFirst = 1,
            insideLast = 0;  // columns [insideFirst, insideLast] lie inside the projection
    // Narrows [lo, hi] to the columns of this row where every edge function
    // colA pa + colB pb + k + errorSign * colError is >= 0 (> 0 with
    // `strict`), as far as the division can tell.
    auto narrow = [&](const double k[3], double errorSign, bool strict, double& lo, double& hi) {
      for (int i = 0; i < 3; ++i) {
        const double constant = tests.colA[i] * double(pa) + k[i] + errorSign * tests.colError[i];
        if (tests.colB[i] > 0)
          lo = std::max(lo, -constant / tests.colB[i]);
        else if (tests.colB[i] < 0)
          hi = std::min(hi, -constant / tests.colB[i]);
        else if (strict ? !(constant > 0) : constant < 0)
          lo = hi + 1;  // the whole row fails
      }
    };
    if (!exactOnly && !tests.columnAlways) {
      double lo = double(pbFirst) - 1, hi = double(pbLast) + 1;
      narrow(tests.colK, 1, false, lo, hi);
      if (!(lo <= hi)) continue;
      pbFirst = std::max<int64_t>(pbFirst, int64_t(std::floor(lo)));
      pbLast = std::min<int64_t>(pbLast, int64_t(std::ceil(hi)));
      // The columns that lie inside the projection: an approximate interval,
      // kept only where its two ends pass the rigorous test (then, by
      // linearity, every column between them does); an end that fails moves
      // one column inward once.
      double insideLo = lo, insideHi = hi;
      narrow(tests.colInsideK, -1, true, insideLo, insideHi);
      if (insideLo <= insideHi) {
        insideFirst = std::max<int64_t>(pbFirst, int64_t(std::ceil(insideLo)));
        insideLast = std::min<int64_t>(pbLast, int64_t(std::floor(insideHi)));
        if (insideFirst <= insideLast && !tests.columnInside(double(pa), double(insideFirst)))
          ++insideFirst;
        if (insideFirst <= insideLast && !tests.columnInside(double(pa), double(insideLast)))
          --insideLast;
        if (insideFirst > insideLast || !tests.columnInside(double(pa), double(insideFirst)) ||
            !tests.columnInside(double(pa), double(insideLast)))
          insideFirst = 1, insideLast = 0;
      }
    }
    if (clipToColumns && !footprint.row(a, pa, b, pbFirst, pbLast)) continue;
    const uint64_t rowKey = spreadBits3(uint64_t(pa)) << a;
    for (int64_t pb = pbFirst; pb <= pbLast; ++pb) {
      const bool inside = pb >= insideFirst && pb <= insideLast;
      Decision column = exactOnly ? Decision::Maybe
                        : inside  ? Decision::In
                                  : tests.column(double(pa), double(pb));
      if (onAxisPlane) {
        if (column == Decision::Maybe)
          column = polygonTouchesSquare(v, 3, a, b, sign[c], pa, pb) ? Decision::In : Decision::Out;
        if (column == Decision::Out) continue;
        const uint64_t columnKey = rowKey | spreadBits3(uint64_t(pb)) << b;
        for (int64_t pc = loop.lo[c]; pc <= loop.hi[c]; ++pc)
          bricks_.setKey(columnKey | spreadBits3(uint64_t(pc)) << c);
        candidates += uint64_t(loop.hi[c] - loop.lo[c] + 1);
        continue;
      }
      if (column == Decision::Out) continue;
      const double t = t0 + ga * double(pa) + gb * double(pb);
      const double lo = t + lowCorner, hi = t + highCorner;
      int64_t first =
          std::max<int64_t>(loop.lo[c], int64_t(std::max(-2.0, std::ceil(lo - widen))) - 1);
      int64_t last = std::min<int64_t>(
          loop.hi[c], int64_t(std::min(double(gridSize_), std::floor(hi + widen))));
      if (first > last || (clipToColumns && !footprint.column(b, pb, c, first, last))) continue;
      cell[a] = pa;
      cell[b] = pb;
      candidates += uint64_t(last - first + 1);
      if (exactOnly) {
        for (int64_t pc = first; pc <= last; ++pc) cell[c] = pc, exact(cell);
        continue;
      }
      tests.columnBases(double(pa), double(pb), base, inside ? 2 : 8);
      const bool columnMaybe = column == Decision::Maybe;
      // Cells in [sureFirst, sureLast] surely touch the plane: the exact
      // heights lie within `widen` of lo and hi.
      const double sureLo = std::ceil(lo + widen) - 1, sureHi = std::floor(hi - widen);
      const uint64_t columnKey = rowKey | spreadBits3(uint64_t(pb)) << b;
      uint64_t keyC = spreadBits3(uint64_t(first)) << c;
      for (int64_t pc = first; pc <= last; ++pc, keyC = ((keyC | ~maskC) + 1) & maskC) {
        const double z = double(pc);
        const Decision plane = z >= sureLo && z <= sureHi ? Decision::In : tests.planeCell(base, z);
        if (plane == Decision::Out) continue;
        const Decision d =
            inside ? plane : tests.edgeCell(base, z, columnMaybe || plane == Decision::Maybe);
        if (d == Decision::In) {
          bricks_.setKey(columnKey | keyC);
        } else if (d == Decision::Maybe) {
          cell[c] = pc;
          exact(cell);
        }
      }
    }
  }
  stats_.candidatePairs += candidates;
}

bool Voxelizer::cellsAlongCMeetWindow(double cLo, double cHi, double normalC, int c) const {
  const int sign = normalC > 0 ? 1 : -1;
  return cellOfHeight(cHi, sign, gridSize_) >= window_.lo[c] &&
         cellOfHeight(cLo, sign, gridSize_) <= window_.hi[c];
}

void Voxelizer::thin(const Vec3 v[3]) {
  const CellRange touched = touchedCells(v, gridSize_);
  const CellRange range = intersect(touched, window_);
  if (range.empty()) return;
  const Vec3 n = cross(sub(v[1], v[0]), sub(v[2], v[0]));
  const int c = dominantAxis(n);
  if (n[c] == 0) return;  // zero area: no surface to separate
  const int a = (c + 1) % 3, b = (c + 2) % 3;
  const double orientation = n[c] > 0 ? 1.0 : -1.0;
  // The projected triangle against each column's diamond |x - cx| + |y - cy| <= 1/2
  // (separating axes: the three edge normals and the diamond's two).
  double na[3], nb[3], d[3], uLo = INFINITY, uHi = -INFINITY, wLo = INFINITY, wHi = -INFINITY;
  for (int i = 0; i < 3; ++i) {
    const Vec3 e = sub(v[(i + 1) % 3], v[i]);
    na[i] = -e[b] * orientation;
    nb[i] = e[a] * orientation;
    d[i] = -(na[i] * v[i][a] + nb[i] * v[i][b]) + 0.5 * std::max(std::abs(na[i]), std::abs(nb[i]));
    uLo = std::min(uLo, v[i][a] + v[i][b]), uHi = std::max(uHi, v[i][a] + v[i][b]);
    wLo = std::min(wLo, v[i][a] - v[i][b]), wHi = std::max(wHi, v[i][a] - v[i][b]);
  }
  const double cLo = std::min({v[0][c], v[1][c], v[2][c]}),
               cHi = std::max({v[0][c], v[1][c], v[2][c]});
  // Heights are clamped to [cLo, cHi] and cellOfHeight is monotone: when
  // those cells miss the window, so does every column (a face on the grid's
  // floor whose cell lies behind it, outside), and the columns are not walked.
  if (!cellsAlongCMeetWindow(cLo, cHi, n[c], c)) return;
  const double planeOffset = dot(n, v[0]);
  // A column's diamond lies in its square: the footprint's columns hold
  // every one the test can pass. Its voxel lies within a cell along c of
  // the triangle's points over the square (|n_a|, |n_b| <= |n_c|), so the
  // window, two cells taller, holds every triangle that sets one of its voxels.
  Footprint footprint(v, touched, 0.0);
  CellRange box = window_;
  box.lo[c] -= 2, box.hi[c] += 2;
  int64_t paFirst = range.lo[a], paLast = range.hi[a];
  if (!covers(box, touched) && !footprint.rowsInBox(a, box, paFirst, paLast)) return;
  int64_t cell[3];
  stats_.rows += uint64_t(std::max<int64_t>(0, paLast - paFirst + 1));
  for (int64_t pa = paFirst; pa <= paLast; ++pa) {
    int64_t pbFirst = range.lo[b], pbLast = range.hi[b];
    if (!footprint.row(a, pa, b, pbFirst, pbLast)) continue;
    stats_.candidatePairs += uint64_t(pbLast - pbFirst + 1);
    for (int64_t pb = pbFirst; pb <= pbLast; ++pb) {
      const double ca = double(pa) + 0.5, cb = double(pb) + 0.5;
      if (ca + cb + 0.5 < uLo || ca + cb - 0.5 > uHi || ca - cb + 0.5 < wLo || ca - cb - 0.5 > wHi)
        continue;
      if (na[0] * ca + nb[0] * cb + d[0] < 0 || na[1] * ca + nb[1] * cb + d[1] < 0 ||
          na[2] * ca + nb[2] * cb + d[2] < 0)
        continue;
      const double t = std::clamp((planeOffset - n[a] * ca - n[b] * cb) / n[c], cLo, cHi);
      const int64_t pc = cellOfHeight(t, n[c] > 0 ? 1 : -1, gridSize_);
      if (pc < window_.lo[c] || pc > window_.hi[c]) continue;
      cell[a] = pa, cell[b] = pb, cell[c] = pc;
      bricks_.set(cell[0], cell[1], cell[2]);
    }
  }
}

void Voxelizer::sample(const Vec3 v[3]) {
  const Vec3 n = cross(sub(v[1], v[0]), sub(v[2], v[0]));
  const double planeOffset = dot(n, v[0]);
  // A ray through a column's centre meets the triangle only inside the footprint's columns.
  const CellRange touched = touchedCells(v, gridSize_);
  Footprint footprint(v, touched, 0.0);
  int64_t cell[3];
  for (int c = 0; c < 3; ++c) {
    if (n[c] == 0) continue;  // the rays along c run parallel to the triangle
    const int a = (c + 1) % 3, b = (c + 2) % 3;
    const double orientation = n[c] > 0 ? 1.0 : -1.0;
    double na[3], nb[3], d[3];
    for (int i = 0; i < 3; ++i) {
      const Vec3 e = sub(v[(i + 1) % 3], v[i]);
      na[i] = -e[b] * orientation;
      nb[i] = e[a] * orientation;
      d[i] = -(na[i] * v[i][a] + nb[i] * v[i][b]);
    }
    const double cLo = std::min({v[0][c], v[1][c], v[2][c]}),
                 cHi = std::max({v[0][c], v[1][c], v[2][c]});
    if (!cellsAlongCMeetWindow(cLo, cHi, n[c], c)) continue;  // as in thin
    // Rays through the centres (pa + 1/2, pb + 1/2) inside the projected bounds.
    const auto first = [&](int axis) {
      return std::max(window_.lo[axis],
                      firstCentre(std::min({v[0][axis], v[1][axis], v[2][axis]})));
    };
    const auto last = [&](int axis) {
      return std::min(window_.hi[axis],
                      lastCentre(std::max({v[0][axis], v[1][axis], v[2][axis]}), gridSize_));
    };
    // The crossing's height is clamped to the triangle's, maybe far from the
    // exact one where n_c is rounding: the footprint bounds only a and b.
    CellRange box = window_;
    box.lo[c] = touched.lo[c], box.hi[c] = touched.hi[c];
    int64_t paFirst = first(a), paLast = last(a);
    if (!covers(box, touched) && !footprint.rowsInBox(a, box, paFirst, paLast)) continue;
    // Whether no ray through [pa0, pa1] x [pb0, pb1] can cross inside the
    // window along c: the computed heights lie within twice their rounding
    // of those at the four corner rays (t is affine in the ray).
    const bool cutAlongC = window_.lo[c] > touched.lo[c] || window_.hi[c] < touched.hi[c];
    auto missesWindow = [&](int64_t pa0, int64_t pa1, int64_t pb0, int64_t pb1) {
      if (!cutAlongC || pa0 > pa1 || pb0 > pb1) return false;
      double tLo = INFINITY, tHi = -INFINITY, scale = 0;
      for (int64_t pa : {pa0, pa1})
        for (int64_t pb : {pb0, pb1}) {
          const double ca = double(pa) + 0.5, cb = double(pb) + 0.5;
          const double t = (planeOffset - n[a] * ca - n[b] * cb) / n[c];
          tLo = std::min(tLo, t), tHi = std::max(tHi, t);
          scale =
              std::max(scale, std::abs(planeOffset) + std::abs(n[a] * ca) + std::abs(n[b] * cb));
        }
      const double error = 2 * kTolerance * scale / std::abs(n[c]);
      if (!std::isfinite(tLo) || !std::isfinite(tHi) || !std::isfinite(error)) return false;
      const int side = n[c] > 0 ? 1 : -1;
      return cellOfHeight(std::clamp(tHi + error, cLo, cHi), side, gridSize_) < window_.lo[c] ||
             cellOfHeight(std::clamp(tLo - error, cLo, cHi), side, gridSize_) > window_.hi[c];
    };
    if (missesWindow(paFirst, paLast, first(b), last(b))) continue;
    stats_.rows += uint64_t(std::max<int64_t>(0, paLast - paFirst + 1));
    for (int64_t pa = paFirst; pa <= paLast; ++pa) {
      int64_t pbFirst = first(b), pbLast = last(b);
      if (!footprint.row(a, pa, b, pbFirst, pbLast) || missesWindow(pa, pa, pbFirst, pbLast))
        continue;
      stats_.candidatePairs += uint64_t(pbLast - pbFirst + 1);
      for (int64_t pb = pbFirst; pb <= pbLast; ++pb) {
        const double ca = double(pa) + 0.5, cb = double(pb) + 0.5;
        if (na[0] * ca + nb[0] * cb + d[0] < 0 || na[1] * ca + nb[1] * cb + d[1] < 0 ||
            na[2] * ca + nb[2] * cb + d[2] < 0)
          continue;
        const double t = (planeOffset - n[a] * ca - n[b] * cb) / n[c];
        const int64_t pc =
            cellOfHeight(std::isfinite(t) ? std::clamp(t, cLo, cHi) : 0.5 * (cLo + cHi),
                         n[c] > 0 ? 1 : -1, gridSize_);
        if (pc < window_.lo[c] || pc > window_.hi[c]) continue;
        cell[a] = pa, cell[b] = pb, cell[c] = pc;
        bricks_.set(cell[0], cell[1], cell[2]);
      }
    }
  }
}

void Voxelizer::collectCrossings(const Vec3 v[3]) {
  // Rays along z through voxel centres. A centre exactly on an edge or vertex
  // counts for exactly one of the triangles sharing it (top-left rule on the
  // projection made counter-clockwise), so a closed mesh gives each ray an
  // even number of crossings.
  const int sign = exactNormalSign(v, 2);
  if (sign == 0) return;
  const Vec3* p[3] = {&v[0], sign > 0 ? &v[1] : &v[2], sign > 0 ? &v[2] : &v[1]};
  const Vec3 n = cross(sub(v[1], v[0]), sub(v[2], v[0]));
  const double planeOffset = dot(n, v[0]);
  auto ownsEdge = [](const Vec3& from, const Vec3& to) {
    const double dx = to[0] - from[0], dy = to[1] - from[1];
    return dy < 0 || (dy == 0 && dx < 0);  // left edges and top edges
  };
  bool owns[3];
  for (int i = 0; i < 3; ++i) owns[i] = ownsEdge(*p[i], *p[(i + 1) % 3]);
  const double zLo = std::min({v[0][2], v[1][2], v[2][2]}),
               zHi = std::max({v[0][2], v[1][2], v[2][2]});
  // The window limits the rays (x, y), never the crossings along a ray: the
  // parity of a centre depends on every crossing below it.
  const auto first = [&](int axis) {
    return std::max(window_.lo[axis], firstCentre(std::min({v[0][axis], v[1][axis], v[2][axis]})));
  };
  const auto last = [&](int axis) {
    return std::min(window_.hi[axis],
                    lastCentre(std::max({v[0][axis], v[1][axis], v[2][axis]}), gridSize_));
  };
  // A centre exactly inside the projection lies in one of the footprint's columns.
  const CellRange touched = touchedCells(v, gridSize_);
  Footprint footprint(v, touched, 0.0);
  CellRange box = window_;
  box.lo[2] = touched.lo[2], box.hi[2] = touched.hi[2];
  int64_t xFirst = first(0), xLast = last(0);
  if (!covers(box, touched) && !footprint.rowsInBox(0, box, xFirst, xLast)) return;
  stats_.rows += uint64_t(std::max<int64_t>(0, xLast - xFirst + 1));
  for (int64_t x = xFirst; x <= xLast; ++x) {
    int64_t yFirst = first(1), yLast = last(1);
    if (!footprint.row(0, x, 1, yFirst, yLast)) continue;
    stats_.candidatePairs += uint64_t(yLast - yFirst + 1);
    for (int64_t y = yFirst; y <= yLast; ++y) {
      const double cx = double(x) + 0.5, cy = double(y) + 0.5;
      bool inside = true;  // the square inside the projection
      for (int i = 0; i < 3 && inside; ++i) {
        const Vec3& s = *p[i];
        const Vec3& t = *p[(i + 1) % 3];
        const int side = orientation2d(s[0], s[1], t[0], t[1], cx, cy);
        inside = side > 0 || (side == 0 && owns[i]);
      }
      if (!inside) continue;
      // The exact orientation may be non-zero where the computed n[2] is 0:
      // keep the height within the triangle, and finite.
      const double z = (planeOffset - n[0] * cx - n[1] * cy) / n[2];
      if (crossings_.size() >= crossingLimit_)
        throw MemoryShareExceeded("more than " + std::to_string(crossingLimit_) +
                                  " ray crossings of solid fill");
      crossings_.push_back({uint64_t(x) * uint64_t(gridSize_) + uint64_t(y),
                            std::isfinite(z) ? std::clamp(z, zLo, zHi) : 0.5 * (zLo + zHi)});
      ++stats_.crossings;
    }
  }
}

void Voxelizer::fillSolid() {
  std::sort(crossings_.begin(), crossings_.end(), [](const Crossing& l, const Crossing& r) {
    return l.column != r.column ? l.column < r.column : l.z < r.z;
  });
  // Centres z + 1/2 in [enter, leave) of each pair of crossings are inside.
  // A ray with an odd number of crossings runs through a hole of an open
  // mesh: it is skipped whole rather than filled from a wrong pairing.
  for (size_t i = 0; i < crossings_.size();) {
    size_t end = i;
    while (end < crossings_.size() && crossings_[end].column == crossings_[i].column) ++end;
    if ((end - i) % 2 != 0) {
      ++stats_.openRays;
      i = end;
      continue;
    }
    const int64_t x = int64_t(crossings_[i].column / uint64_t(gridSize_)),
                  y = int64_t(crossings_[i].column % uint64_t(gridSize_));
    for (; i < end; i += 2) {
      const int64_t from = int64_t(std::clamp(std::ceil(crossings_[i].z - 0.5),
                                              double(window_.lo[2]), double(window_.hi[2] + 1)));
      const int64_t to = int64_t(std::clamp(std::ceil(crossings_[i + 1].z - 0.5),
                                            double(window_.lo[2]), double(window_.hi[2] + 1)));
      for (int64_t z = from; z < to; ++z) bricks_.set(x, y, z);
    }
  }
  crossings_.clear();
  crossings_.shrink_to_fit();
}

void Voxelizer::setMemoryLimit(uint64_t bytes) {
  // A brick takes about 64 bytes from the map to the DAG (kBytesPerSolidBrick
  // in build.cpp); a crossing 16, twice while its vector grows.
  bricks_.setLimit(size_t(bytes / 64));
  crossingLimit_ = size_t(bytes / 32);
  // The colour sums (32 bytes a voxel, beside the bricks) and the queued
  // triangles get the same share: the tile estimate gives colour 16 times the
  // shape's bytes a voxel (budget.cpp).
  colourSums_.setLimit(bytes);
}

void Voxelizer::setWindow(const std::array<int64_t, 3>& lo, const std::array<int64_t, 3>& hi) {
  for (int a = 0; a < 3; ++a) {
    if (lo[a] < 0 || hi[a] >= gridSize_ || lo[a] > hi[a])
      throw Error(ErrorKind::Internal, "voxelizer window outside the grid");
    window_.lo[a] = lo[a], window_.hi[a] = hi[a];
  }
}

VoxelSet Voxelizer::finish() {
  if (fill_ == Fill::Solid) fillSolid();
  VoxelSet set;
  set.depth = depth_;
  set.bricks = bricks_.takeSorted();
  colourQueued(set.bricks, {this});
  return set;
}

VoxelSet Voxelizer::finishTogether(std::vector<Voxelizer>& shares, VoxelizeStats* total) {
  if (shares.empty()) throw Error(ErrorKind::Internal, "finishTogether: no voxelizers");
  Voxelizer& first = shares.front();
  VoxelSet set;
  if (first.fill_ == Fill::Solid) {
    // Parity needs every crossing of a ray in one place.
    for (size_t i = 1; i < shares.size(); ++i) {
      first.crossings_.insert(first.crossings_.end(), shares[i].crossings_.begin(),
                              shares[i].crossings_.end());
      shares[i].crossings_.clear();
      shares[i].crossings_.shrink_to_fit();
    }
    set = first.finish();
  } else {
    // The shares' buckets are merged and sorted together, a run of buckets
    // per thread.
    std::vector<BrickMap*> maps;
    for (Voxelizer& share : shares) maps.push_back(&share.bricks_);
    set.depth = first.depth_;
    set.bricks = BrickMap::takeSortedUnion(maps, int(shares.size()));
    std::vector<Voxelizer*> all;
    for (Voxelizer& share : shares) all.push_back(&share);
    first.colourQueued(set.bricks, all);
  }
  if (total) {
    *total = {};
    for (const Voxelizer& share : shares) {
      total->triangles += share.stats_.triangles;
      total->candidatePairs += share.stats_.candidatePairs;
      total->exactTests += share.stats_.exactTests;
      total->rows += share.stats_.rows;
      total->crossings += share.stats_.crossings;
      total->openRays += share.stats_.openRays;
    }
  }
  return set;
}

VoxelSet voxelizeMesh(const TriangleMesh& mesh, const WorldTransform& transform, int depth,
                      VoxelMode mode, Fill fill, VoxelizeStats* stats, int threads) {
  threads = std::max(1, threads);
  std::vector<Voxelizer> shares;
  for (int i = 0; i < threads; ++i) shares.emplace_back(transform, depth, mode, fill);
  // Chunks of consecutive triangles, dealt round robin: each thread's writes
  // stay local within a chunk, and the threads get even work even where the
  // mesh is denser in one half than in the other.
  constexpr size_t kChunk = 4096;
  auto work = [&](int share) {
    std::vector<Triangle> batch;
    for (size_t begin = size_t(share) * kChunk; begin < mesh.triangles.size();
         begin += size_t(threads) * kChunk) {
      batch.clear();
      for (size_t i = begin; i < std::min(begin + kChunk, mesh.triangles.size()); ++i) {
        const auto& t = mesh.triangles[i];
        batch.push_back({{mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]]}});
      }
      shares[share].add(batch);
    }
  };
  onThreads(threads, work);
  return Voxelizer::finishTogether(shares, stats);
}

bool triangleTouchesVoxel(const Vec3& v0, const Vec3& v1, const Vec3& v2,
                          const std::array<int64_t, 3>& cell) {
  const Vec3 centre = {double(cell[0]) + 0.5, double(cell[1]) + 0.5, double(cell[2]) + 0.5};
  const Vec3 w[3] = {sub(v0, centre), sub(v1, centre), sub(v2, centre)};
  const Vec3 e[3] = {sub(w[1], w[0]), sub(w[2], w[1]), sub(w[0], w[2])};
  auto separates = [&](const Vec3& axis) {
    const double r = 0.5 * (std::abs(axis[0]) + std::abs(axis[1]) + std::abs(axis[2]));
    const double p0 = dot(w[0], axis), p1 = dot(w[1], axis), p2 = dot(w[2], axis);
    return std::min({p0, p1, p2}) > r || std::max({p0, p1, p2}) < -r;
  };
  for (int k = 0; k < 3; ++k) {
    Vec3 axis{0, 0, 0};
    axis[k] = 1;
    if (separates(axis)) return false;
    for (int i = 0; i < 3; ++i)
      if (separates(cross(e[i], axis))) return false;
  }
  return !separates(cross(e[0], e[1]));
}

}  // namespace svodag
