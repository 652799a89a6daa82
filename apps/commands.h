#pragma once
// What svodag and the executables beside it share. The commands that need
// OpenVDB or OpenImageIO are defined here once: svodag parses every command
// and, for these, runs svodag-vdb (stats, export, import) or svodag-render
// (render) in its place with the same arguments; they parse them again with
// the same definitions. So `svodag build` never loads the heavy libraries
// (docs/memory.md).
#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "render/render.h"  // Scene, the render command's defaults

namespace svodag {

struct VdbCommands {
  CLI::App *stats = nullptr, *exportVdb = nullptr, *importVdb = nullptr;
  std::string path;  // stats
  bool json = false;
  std::string colourReference;    // stats: the lossless file to measure the colour error against
  std::string in, out, gridName;  // export, import
  std::string gridType = "bool";  // export
  std::string memory;             // all three: the bound on what the expansion or the reader takes
  bool vdb = false, force = false;
  bool colour = true;                 // export, import: off with --no-colour
  std::string colourGrid = "colour";  // import: the Vec3 grid of the voxels' colours
  int colourMaxError = 0;             // import
  bool chosen() const { return stats->parsed() || exportVdb->parsed() || importVdb->parsed(); }
};
// stats, export --vdb and import --vdb.
void addVdbCommands(CLI::App& app, VdbCommands& commands);

struct RenderCommand {
  CLI::App* command = nullptr;
  std::string in, out;
  Scene defaults;
  CLI::Option *width = nullptr, *height = nullptr, *azimuth = nullptr, *elevation = nullptr,
              *lod = nullptr;
  int threads = 0;
  std::string layout = "in-place";
  bool force = false;
  bool chosen() const { return command->parsed(); }
  bool viewOptionsGiven() const {
    return width->count() + height->count() + azimuth->count() + elevation->count() + lod->count() >
           0;
  }
};
void addRenderCommand(CLI::App& app, RenderCommand& command);

// Parses; an exit code when the process should stop here (help, version,
// a usage error: 2), nothing when the command should run.
std::optional<int> parseCommandLine(CLI::App& app, int argc, char** argv);

// First in main: a write past `ulimit -f` fails with EFBIG and is reported
// as an error naming the file, instead of SIGXFSZ killing the process
// without a word (exit 153).
void ignoreFileSizeSignal();

// Call in a catch (...): says what failed on stderr and gives the exit code
// of its class (docs/cli.md).
int reportFailure();

// Each executable's main returns through it, with its command's exit code:
// a command that did its work but whose standard output could not be
// written (`>/dev/full`, a full disk, a closed pipe where SIGPIPE is
// ignored) failed, exit 5 with the error on stderr, not 0. Its errno (and
// so a full disk's failure-kind line) only where the last flush failed: of
// a write before it, stdio keeps only that it failed.
int finishStandardOutput(int exitCode);

class Error;
// What reportFailure writes for `e`: "svodag: error: MESSAGE\n", the
// message on one line (a newline or carriage return in it, from a file's
// name, written as \n or \r; another control byte as \xHH), then
// "svodag: failure-kind: disk-full\n"
// when its cause is a full disk (Error::diskFull). So that line, when
// last, is the build's own: no name in a message can forge it.
std::string failureReport(const Error& e);

// An output path that is a directory is refused, --force or not; an
// existing file is refused unless `force`.
void refuseDirectory(const std::string& path);
void refuseToReplace(const std::string& path, bool force);

// `name` beside the running executable: they are built and installed together.
std::string siblingExecutable(const std::string& name);

// Runs `name` (beside this executable) in place of this process with the
// same arguments; returns only by throwing, when it cannot be run.
[[noreturn]] void runSiblingInstead(const std::string& name, char** argv);

}  // namespace svodag
