#include "apps/commands.h"

#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <new>

#include "core/error.h"
#include "formats/file_io.h"

namespace svodag {

void addVdbCommands(CLI::App& app, VdbCommands& c) {
  c.stats =
      app.add_subcommand("stats", "sizes of the seed's encodings and OpenVDB on the file's voxels");
  c.stats->add_option("file", c.path)->required();
  c.stats->add_flag("--json", c.json, "one JSON object instead of tables");
  c.stats->add_option(
      "--colour-reference", c.colourReference,
      "a .svdag of the same voxels with lossless colour: the colour's max error and "
      "PSNR against it");
  const char* expansionMemory =
      "the most memory the expansion of the DAG may take, e.g. 8G (default: half of the machine's, "
      "or of the cgroup limit)";
  c.stats->add_option("--memory", c.memory, expansionMemory);

  c.exportVdb = app.add_subcommand("export", "write the voxels in another format");
  c.exportVdb->add_flag("--vdb", c.vdb, "as an OpenVDB grid")->required();
  c.exportVdb->add_option("input", c.in, "the .svdag file")->required();
  c.exportVdb->add_option("output", c.out, "the .vdb file")->required();
  c.exportVdb
      ->add_option(
          "--grid-type", c.gridType,
          "bool (default: what most readers take, OpenVDB's Python module among them) or mask")
      ->check(CLI::IsMember({"bool", "mask"}));
  c.exportVdb->add_option("--memory", c.memory, expansionMemory);
  c.exportVdb->add_flag("-f,--force", c.force, "replace the output if it exists");
  c.exportVdb->add_flag("!--no-colour", c.colour,
                        "leave the colours out (default: a coloured file's go into a Vec3 grid "
                        "named colour, in linear light)");
  c.importVdb = app.add_subcommand("import", "make a .svdag file from another format");
  c.importVdb->add_flag("--vdb", c.vdb, "from an OpenVDB grid's active voxels")->required();
  c.importVdb->add_option("input", c.in, "the .vdb file")->required();
  c.importVdb->add_option("-o,--output", c.out, "the .svdag file")->required();
  c.importVdb->add_option("--grid", c.gridName, "the grid to take (default: the first)");
  c.importVdb->add_option("--memory", c.memory,
                          "the most memory OpenVDB's reader and the voxels may take (default: half "
                          "of the machine's, or of the cgroup limit)");
  c.importVdb->add_flag("-f,--force", c.force, "replace the output if it exists");
  c.importVdb->add_option("--colour-grid", c.colourGrid,
                          "the Vec3 grid of the voxels' linear-light colours, when the file has "
                          "it (default: colour)");
  c.importVdb->add_flag("!--no-colour", c.colour, "leave the colour grid out");
  c.importVdb
      ->add_option("--colour-error", c.colourMaxError,
                   "bound on each colour channel's error in the file, 0..255 sRGB codes "
                   "(default: 0, lossless)")
      ->check(CLI::Range(0, 255));
}

namespace {

// A number in [lo, hi]; CLI::Range lets NaN through (no comparison with it
// fails), which rendered a picture of nothing and exited 0.
CLI::Validator finiteIn(double lo, double hi) {
  return CLI::Validator(
      [lo, hi](const std::string& text) -> std::string {
        double value = 0;
        if (!CLI::detail::lexical_cast(text, value) || !std::isfinite(value) || value < lo ||
            value > hi)
          return "a number in " + CLI::detail::to_string(lo) + " .. " + CLI::detail::to_string(hi) +
                 " expected, not " + text;
        return "";
      },
      "NUMBER in " + CLI::detail::to_string(lo) + " .. " + CLI::detail::to_string(hi));
}

}  // namespace

void addRenderCommand(CLI::App& app, RenderCommand& c) {
  c.command = app.add_subcommand("render",
                                 "a picture of a .svdag file (framed to fit) or of a scene file "
                                 "(.json): camera, size, shading, shadows, ambient occlusion");
  c.command->add_option("input", c.in, "the .svdag file, or a scene .json (docs/rendering.md)")
      ->required();
  c.command
      ->add_option("-o,--output", c.out,
                   "the image (.png for people; .exr with depth and normal channels; any "
                   "OpenImageIO format)")
      ->required();
  c.width = c.command->add_option("--width", c.defaults.width, "pixels (default 1024)");
  c.height = c.command->add_option("--height", c.defaults.height, "pixels (default 1024)");
  c.azimuth = c.command
                  ->add_option("--azimuth", c.defaults.camera.azimuthDegrees,
                               "camera azimuth in degrees around +y (default 35)")
                  ->check(finiteIn(-3600, 3600));
  c.elevation = c.command
                    ->add_option("--elevation", c.defaults.camera.elevationDegrees,
                                 "camera elevation in degrees (default 20)")
                    ->check(finiteIn(-90, 90));
  c.lod = c.command
              ->add_option("--lod", c.defaults.lodPixels,
                           "stop primary rays at cubes no wider than this many pixels "
                           "(default 0: every ray to its voxel)")
              ->check(finiteIn(0, 64));
  c.command->add_option("-t,--threads", c.threads, "threads (default: one per core)");
  c.command
      ->add_option("--layout", c.layout,
                   "in-place: trace the file where it lies (default); tracing: copy the DAG into "
                   "the traversal's layout first "
                   "(faster rays, about 1.6 times the DAG's bytes in memory)")
      ->check(CLI::IsMember({"in-place", "tracing"}));
  c.command->add_flag("-f,--force", c.force, "replace the output if it exists");
}

std::optional<int> parseCommandLine(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : static_cast<int>(ErrorKind::Usage);
  }
  return std::nullopt;
}

void ignoreFileSizeSignal() { ::signal(SIGXFSZ, SIG_IGN); }

std::string failureReport(const Error& e) {
  std::string report = "svodag: error: ";
  for (const char* c = e.what(); *c; ++c) {
    const auto byte = static_cast<unsigned char>(*c);
    if (byte == '\n') {
      report += "\\n";
    } else if (byte == '\r') {
      report += "\\r";
    } else if (byte < 0x20 || byte == 0x7f) {  // a name's escape sequences would drive a terminal
      char escaped[8];
      std::snprintf(escaped, sizeof escaped, "\\x%02x", byte);
      report += escaped;
    } else {
      report += *c;
    }
  }
  report += '\n';
  if (e.diskFull())
    report += std::string(kFailureKindPrefix) + std::string(kFailureKindDiskFull) + '\n';
  return report;
}

int reportFailure() {
  try {
    throw;
  } catch (const Error& e) {
    std::fputs(failureReport(e).c_str(), stderr);
    return static_cast<int>(e.kind());
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "svodag: error: out of memory\n");
    return static_cast<int>(ErrorKind::Io);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "svodag: internal error: %s\n", e.what());
    return static_cast<int>(ErrorKind::Internal);
  }
}

int finishStandardOutput(int exitCode) {
  // std::cout is synced with stdio: its writes went through stdout's buffer.
  errno = 0;
  const bool flushed = std::fflush(stdout) == 0;
  const int err = errno;
  if (exitCode != 0 || (flushed && !std::ferror(stdout) && std::cout.good())) return exitCode;
  try {
    if (!flushed && err != 0) throwIoError("standard output", "cannot write", err);
    // A write before the last failed (more output than stdio's buffer): its errno is gone.
    throw Error(ErrorKind::Io, "standard output: cannot write: an earlier write failed");
  } catch (...) {
    return reportFailure();
  }
}

void refuseDirectory(const std::string& path) {
  // Found before the work, not by the rename at its end.
  // Through error codes: a path through a symlink loop is an error naming it.
  std::error_code error;
  const bool directory = std::filesystem::is_directory(path, error);
  if (error && systemErrorOf(error) != ENOENT && systemErrorOf(error) != ENOTDIR)
    throwIoError(path, "cannot read its status", error);
  if (directory)
    throw Error(ErrorKind::Usage, path + ": is a directory; give the path of the file to write");
}

void refuseToReplace(const std::string& path, bool force) {
  refuseDirectory(path);
  if (!force && pathExists(path))
    throw Error(ErrorKind::Usage, path + ": exists already; give --force to replace it");
}

std::string siblingExecutable(const std::string& name) {
  char self[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", self, sizeof self - 1);
  if (n <= 0) return name;
  self[n] = 0;
  return (std::filesystem::path(self).parent_path() / name).string();
}

void runSiblingInstead(const std::string& name, char** argv) {
  const std::string path = siblingExecutable(name);
  ::execv(path.c_str(), argv);
  throw Error(ErrorKind::Usage,
              path + ": cannot run it (" + std::strerror(errno) + "); svodag runs " + name +
                  " for this command, and `ninja -C build svodag` builds it beside svodag");
}

}  // namespace svodag
