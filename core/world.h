#pragma once
// The one affine map between world coordinates and voxel coordinates:
// voxel (i, j, k) is the closed cube [origin + i*s, origin + (i+1)*s] per axis.
#include <array>
#include <cmath>

namespace svodag {

struct WorldTransform {
  std::array<double, 3> origin{0.0, 0.0, 0.0};
  double voxelSize = 1.0;

  bool isValid() const {
    return std::isfinite(origin[0]) && std::isfinite(origin[1]) && std::isfinite(origin[2]) &&
           std::isfinite(voxelSize) && voxelSize > 0.0;
  }
  friend bool operator==(const WorldTransform&, const WorldTransform&) = default;
};

}  // namespace svodag
