// The body of ab_new.cpp and ab_old.cpp: `svodag` names this tree's
// namespace in one and, by -Dsvodag=svodag_old, the old commit's in the other.
#include <vector>

#include "bench/trace/ab/ab.h"
#include "render/trace.h"

namespace {

class Adapter final : public ab::Tracer {
 public:
  explicit Adapter(std::unique_ptr<svodag::Tracer> tracer) : tracer_(std::move(tracer)) {}
  void trace(const std::array<double, 3>& eye, std::span<const std::array<double, 3>> directions, size_t batch,
             ab::Hit* hits) const override {
    std::vector<svodag::RayHit> found(batch);
    for (size_t at = 0; at < directions.size(); at += batch) {
      const size_t n = std::min(batch, directions.size() - at);
      tracer_->traceMany(svodag::RayBatch(std::span(&eye, 1), directions.subspan(at, n)), svodag::kNoLimit, 0, 0,
                         std::span(found.data(), n));
      for (size_t i = 0; i < n; ++i) hits[at + i] = {found[i].hit, found[i].t, found[i].voxel, found[i].steps};
    }
  }

 private:
  std::unique_ptr<svodag::Tracer> tracer_;
};

}  // namespace

namespace ab {
std::unique_ptr<Tracer> AB_MAKE(int encoding, std::span<const uint8_t> bytes, int depth) {
  return std::make_unique<Adapter>(svodag::makeEncodedTracer(svodag::Encoding(encoding), bytes, depth));
}
}  // namespace ab
