#pragma once
// Arithmetic written once for one ray (double) and for four in the lanes of
// an AVX2 register (__m256d: GCC's vector type, whose + - * / are the
// lane-wise instructions, and a double operand is taken into every lane).
// The scalar walk (traverse.h), the wide walk's set-up (traverse_wide.h,
// WideWalk::prepare), the beam bound's child test, a slab's decoding
// (slab.h) and the camera's one direction and its four (camera.cpp)
// compute through these templates, so one ray and four agree to the bit by
// construction rather than by keeping two copies in step. The wide walk's
// step alone writes them out in intrinsics, where the templates cost it
// speed (traverse_wide.h says how much). Nothing is fused: -std=c++20
// turns contraction off and the avx2 target has no FMA.
//
// The templates are inlined (always_inline) into their callers, so the
// four-lane instances are compiled with the callers' avx2 target, and the
// vector ABI GCC warns about (-Wpsabi, off for svodag_render) is never used.
#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <type_traits>

namespace svodag::detail {

#define SVODAG_LANES [[gnu::always_inline]] inline

// std::min's and std::max's rule, in one lane or four (where GCC makes
// vminpd and vmaxpd of them): a NaN or a tie gives a.
template <class D>
SVODAG_LANES D minOf(D a, D b) {
  return b < a ? b : a;
}
template <class D>
SVODAG_LANES D maxOf(D a, D b) {
  return a < b ? b : a;
}
// |x|: the sign bit cleared.
template <class D>
SVODAG_LANES D magnitude(D x) {
  if constexpr (std::is_same_v<D, double>)
    return std::abs(x);
  else
    return D(__m256i(x) & 0x7fffffffffffffffll);
}
// x in every lane.
template <class D>
SVODAG_LANES D splat(double x) {
  if constexpr (std::is_same_v<D, double>)
    return x;
  else
    return D{x, x, x, x};
}

// The time a ray meets the plane x_a = k: (k - origin) / |d|, taken as
// (k - base) * scale (RayWalk::start sets base and scale up).
template <class D>
SVODAG_LANES D planeTime(D k, D base, D scale) {
  return (k - base) * scale;
}

// How far inside a shared start node a start point must lie: far above
// the rounding of every plane time that places it (about 1e-16 of the
// same terms): `origin` and `reach` are the largest magnitudes of the
// origin's coordinates and of the direction's components.
template <class D>
SVODAG_LANES D startMargin(D origin, D t, D reach, D gridSize) {
  return 1e-9 * (origin + t * reach + gridSize);
}
// How far outside a slab (times 1e-9 of the distance travelled, below)
// a ray must stay for the walk to cross the slab's node: far above the
// rounding of the slab test's sums (about 1e-16 of the same terms).
template <class D>
SVODAG_LANES D slabMargin(D origin, D gridSize) {
  return 1e-9 * (origin + 2 * gridSize);
}

// A slab's normal and bounds (render/slab.h, decodeSlab) from its four
// 6-bit fields, each as a double: the normal's two codes, and the steps of
// 1/63 its bounds lie inside the node's range.
template <class D>
struct SlabPlanes {
  D n[3];
  D lo, hi;
};
template <class D>
SVODAG_LANES SlabPlanes<D> slabPlanes(D codeA, D codeB, D stepsLo, D stepsHi) {
  const D one = splat<D>(1.0), zero = splat<D>(0.0);
  const D a = minOf(one, (codeA - 31.0) * (1.0 / 31.0)),
          b = minOf(one, (codeB - 31.0) * (1.0 / 31.0));
  SlabPlanes<D> slab{
      {(a + b) * 0.5, (a - b) * 0.5, 1.0 - maxOf(magnitude(a), magnitude(b))}, zero, zero};
  const D least = minOf(slab.n[0], zero) + minOf(slab.n[1], zero);
  slab.lo = least + stepsLo * (1.0 / 63.0);
  slab.hi = least + 1.0 - stepsHi * (1.0 / 63.0);
  return slab;
}

// Where a ray runs against a slab (render/slab.h) of the cube `width`
// wide with centre `centre`, from t to tExit, where it leaves the cube:
// about the centre the slab is lo - n.(1/2, 1/2, 1/2) <= n.(x - m) / width
// <= hi - n.(1/2, 1/2, 1/2), and along the ray n.(x - m) is
// along + t * rate. In the walk's mirrored grid n is the slab's normal with
// the components negated on the axes the ray runs backwards along
// (`mirrored`); `lift` is the unmirrored n.(1/2, 1/2, 1/2). The bounds are
// widened by the margin (slabMargin above, plus 1e-9 of the distance).
template <class D>
struct SlabSpan {
  D atEntry, atExit;  // n.(x - m) where the ray enters and leaves
  D lo, hi;           // the slab's bounds on it, widened
  D rate;             // its change per unit of t
};
template <class D>
SVODAG_LANES SlabSpan<D> slabSpan(const auto& mirrored, D lift, D slabLo, D slabHi,
                                  const auto& origin, const auto& centre, const auto& speed,
                                  D width, D t, D tExit, D margin,
                                  D reach) {  // the three-vectors: D[3] or std::array<D, 3>
  D along{}, rate{};  // zero, plus each term: the sums as a loop from 0 gives them
  for (int a = 0; a < 3; ++a) {
    along = along + mirrored[a] * (origin[a] - centre[a]);
    rate = rate + mirrored[a] * speed[a];
  }
  const D widened = margin + 1e-9 * tExit * reach;
  return {along + t * rate, along + tExit * rate, width * (slabLo - lift) - widened,
          width * (slabHi - lift) + widened, rate};
}
// How long after t the ray meets `bound` (the nearer of lo and hi), taken a
// little short (far above the rounding).
template <class D>
SVODAG_LANES D slabAhead(const SlabSpan<D>& span, D bound) {
  return (bound - span.atEntry) / span.rate * (1 - 1e-9);
}

#undef SVODAG_LANES

}  // namespace svodag::detail
