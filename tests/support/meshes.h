#pragma once
// Small meshes for tests, built in code.
#include <cmath>

#include "formats/mesh/mesh.h"

namespace svodag::testing {

// An axis-aligned closed box from `lo` to `hi`, 12 outward-facing triangles.
inline TriangleMesh box(const std::array<double, 3>& lo, const std::array<double, 3>& hi) {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i)
    m.vertices.push_back({i & 1 ? hi[0] : lo[0], i & 2 ? hi[1] : lo[1], i & 4 ? hi[2] : lo[2]});
  const uint32_t faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : faces) {
    m.triangles.push_back({f[0], f[1], f[2]});
    m.triangles.push_back({f[0], f[2], f[3]});
  }
  return m;
}

// A closed UV sphere, bumpy so that its triangles face every way.
inline TriangleMesh sphere(const std::array<double, 3>& centre, double radius, int rings,
                           int segments) {
  TriangleMesh m;
  m.vertices.push_back({centre[0], centre[1], centre[2] + radius});
  for (int r = 1; r < rings; ++r)
    for (int s = 0; s < segments; ++s) {
      const double theta = M_PI * r / rings, phi = 2 * M_PI * s / segments;
      const double rr = radius * (1.0 + 0.08 * std::sin(5 * phi) * std::sin(3 * theta));
      m.vertices.push_back({centre[0] + rr * std::sin(theta) * std::cos(phi),
                            centre[1] + rr * std::sin(theta) * std::sin(phi),
                            centre[2] + rr * std::cos(theta)});
    }
  m.vertices.push_back({centre[0], centre[1], centre[2] - radius});
  const uint32_t south = uint32_t(m.vertices.size() - 1);
  auto ring = [&](int r, int s) { return uint32_t(1 + (r - 1) * segments + (s % segments)); };
  for (int s = 0; s < segments; ++s) {
    m.triangles.push_back({0, ring(1, s), ring(1, s + 1)});
    m.triangles.push_back({south, ring(rings - 1, s + 1), ring(rings - 1, s)});
  }
  for (int r = 1; r + 1 < rings; ++r)
    for (int s = 0; s < segments; ++s) {
      m.triangles.push_back({ring(r, s), ring(r + 1, s), ring(r + 1, s + 1)});
      m.triangles.push_back({ring(r, s), ring(r + 1, s + 1), ring(r, s + 1)});
    }
  return m;
}

}  // namespace svodag::testing
