#pragma once
// The memory this process may use at most: the machine's, or the cgroup's
// limit when lower (a container's). The one owner of that figure: the
// build's --memory default (pipeline/budget.h) and the readers' refusals of
// a DAG too large to expand or decode in memory (core/dag.h, formats/compact.h)
// all take it from here.
#include <cstdint>
#include <string>

namespace svodag {

struct MachineMemory {
  uint64_t bytes = 0;
  std::string source;  // which, for messages: "this machine's memory", "the memory limit of ..."
};
MachineMemory machineMemory();

}  // namespace svodag
