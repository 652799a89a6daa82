#pragma once
// DAG files for the service's tests, and a validation held where a test
// wants it: the catalogue's validations of one id wait at a gate until the
// test opens it (the others are validated as always).
#include <sys/stat.h>

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <vector>

#include "formats/svdag.h"
#include "service/catalog.h"

namespace svodag::testing {

// A valid DAG of `depth` levels, every node full: 8^(depth-2) × 64 voxels.
inline void writeFullDag(const std::string& path, int depth,
                         const std::string& metadataJson = R"({"sources":[{"name":"test"}]})") {
  const std::vector<uint32_t> node = {0xff, 0, 0, 0, 0, 0, 0, 0, 0};
  const std::span<const uint8_t> nodeBytes(reinterpret_cast<const uint8_t*>(node.data()),
                                           node.size() * 4);
  const uint64_t leaf = ~uint64_t{0};
  std::vector<LevelSource> levels(size_t(depth - 2), {nodeBytes, {}, 1});
  levels.push_back(
      {std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(&leaf), sizeof leaf), {}, 1});
  uint64_t voxels = 64;
  for (int l = 0; l + 2 < depth; ++l) voxels *= 8;
  writeSvdagLevels(path, depth, levels, {{0, 0, 0}, 1.0}, voxels, metadataJson);
}

struct ValidationGate {
  std::mutex mutex;
  std::condition_variable changed;
  bool open = false;
  int entered = 0;  // validations that reached the gate

  void waitEntered(int n) {
    std::unique_lock lock(mutex);
    changed.wait(lock, [&] { return entered >= n; });
  }
  int enteredSoFar() {
    std::lock_guard lock(mutex);
    return entered;
  }
  void release() {
    std::lock_guard lock(mutex);
    open = true;
    changed.notify_all();
  }
};

// A describer whose validations of `held` wait at `gate`. The validator
// thread shares the gate: it may outlive the test's scope.
inline service::Catalog::Describer gatedDescriber(std::shared_ptr<ValidationGate> gate,
                                                  const std::string& held) {
  return
      [gate, held](const std::string& id, const std::string& name, const struct stat& st, int fd) {
        if (id == held) {
          std::unique_lock lock(gate->mutex);
          ++gate->entered;
          gate->changed.notify_all();
          gate->changed.wait(lock, [&] { return gate->open; });
        }
        return service::describeDag(id, name, st, fd);
      };
}

}  // namespace svodag::testing
