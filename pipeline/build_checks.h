#pragma once
// The checks a build makes before and between its stages, so that a bad
// parameter, a full disk or a limit stops it with a message before the work
// (pipeline/build.cpp, pipeline/stages.cpp, pipeline/cluster.cpp).
#include <cstdint>
#include <string>
#include <vector>

namespace svodag {

class InputFile;
class WorkDir;
struct BuildOptions;

// --depth or --voxel-size, and a voxel size that is a size (Error Usage).
void checkGridChoice(const BuildOptions& options);
// What is wrong with tiles of depth `tileDepth` in a grid of `depth`; ""
// when nothing is. A build checks --tile-depth, a shard or merge the plan's.
std::string tileDepthProblem(int tileDepth, int depth);
// The open-file limit covers `threads` tiles and `inputs` held open; a soft
// limit below that is raised up to the hard one.
void checkOpenFileLimit(int threads, size_t inputs = 0);
// A folder the output cannot be written in is found before the work.
void checkOutputFolderWritable(const std::string& output);
// An input saved over during the build is refused before anything is written.
void checkUnchanged(const std::vector<InputFile>& inputs, const WorkDir& work);
// Refuses a write of `needed` bytes in `dir` that would fill its disk, before it starts.
void checkFreeSpace(const std::string& dir, uint64_t needed, const std::string& stage);
// --max-disk: refuses a stage that would take the work directory, which
// holds `used` bytes, past the limit; `stage` is "at tile T", "before ...".
void checkDiskLimit(uint64_t maxDisk, uint64_t used, uint64_t needed, const std::string& stage);
// The bytes of the files that exist among `paths`.
uint64_t filesBytes(const std::vector<std::string>& paths);

}  // namespace svodag
