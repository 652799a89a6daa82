#pragma once
// XXH3-64 of bytes given piece by piece. The state is freed however its
// scope ends: a write that throws between two pieces (a full disk, a file
// size limit) leaked it when each caller freed it by hand (docs/robustness.md,
// "Sanitizers").

#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>

#include <xxhash.h>

namespace svodag {

class Xxh3Stream {
 public:
  Xxh3Stream() : state_(XXH3_createState()) {
    if (!state_) throw std::bad_alloc();
    reset();
  }
  // Starts over: the digest of what comes next.
  void reset() { XXH3_64bits_reset(state_.get()); }
  void update(const void* data, size_t bytes) { XXH3_64bits_update(state_.get(), data, bytes); }
  uint64_t digest() const { return XXH3_64bits_digest(state_.get()); }

 private:
  struct Free {
    void operator()(XXH3_state_t* state) const { XXH3_freeState(state); }
  };
  std::unique_ptr<XXH3_state_t, Free> state_;
};

}  // namespace svodag
