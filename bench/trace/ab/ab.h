#pragma once
// The A/B of the encoded tracers (ab_encoded.sh): one interface to a
// tracer built from this tree's render/trace.cpp (ab_new.cpp) and one to
// an older commit's, compiled into namespace svodag_old (ab_old.cpp).
// Only standard types cross it, so the two never see each other's types.
#include <array>
#include <cstdint>
#include <memory>
#include <span>

namespace ab {

struct Hit {
  bool hit = false;
  double t = 0;
  std::array<int64_t, 3> voxel{};
  uint64_t steps = 0;
  friend bool operator==(const Hit&, const Hit&) = default;
};

// `encoding`: the index of svodag::Encoding (pointer, mask-pointer,
// breadth-first SVO, mask-pointer DAG); `bytes` outlive the tracer.
struct Tracer {
  virtual ~Tracer() = default;
  // The rays from `eye` along `directions`, in batches of `batch` (a beam).
  virtual void trace(const std::array<double, 3>& eye,
                     std::span<const std::array<double, 3>> directions, size_t batch,
                     Hit* hits) const = 0;
};
std::unique_ptr<Tracer> makeNew(int encoding, std::span<const uint8_t> bytes, int depth);
std::unique_ptr<Tracer> makeOld(int encoding, std::span<const uint8_t> bytes, int depth);

}  // namespace ab
