#include "core/machine_memory.h"

#include <unistd.h>

#include <fstream>

namespace svodag {

MachineMemory machineMemory() {
  MachineMemory m{uint64_t(::sysconf(_SC_PHYS_PAGES)) * uint64_t(::sysconf(_SC_PAGESIZE)),
                  "this machine's memory"};
  std::ifstream cgroup("/sys/fs/cgroup/memory.max");  // "max" when there is no limit
  uint64_t limit = 0;
  if (cgroup >> limit && limit > 0 && limit < m.bytes)
    m = {limit, "the memory limit of this cgroup (/sys/fs/cgroup/memory.max)"};
  return m;
}

}  // namespace svodag
