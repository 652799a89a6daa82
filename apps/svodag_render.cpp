// svodag-render: `svodag render`, which writes the picture through
// OpenImageIO. svodag runs it in its own place for that command, with the
// same arguments (apps/commands.h), so that only this command loads
// OpenImageIO. svodag-serve runs its `preview` command in a child process
// for each preview it renders (service/README.md), so that a DAG that
// changes under the trace, or any fault of the render, ends this process
// and never the server.
#include <algorithm>
#include <cstdio>
#include <filesystem>

#include "apps/commands.h"
#include "core/crash_point.h"
#include "core/error.h"
#include "formats/file_io.h"
#include "formats/svdag.h"
#include "render/compact_trace.h"
#include "render/image_file.h"
#include "render/render.h"
#include "render/trace.h"
#include "service/server.h"  // kPreviewChangedExit

using namespace svodag;

namespace {

// `in` is a .svdag file (rendered with `defaults`, framed to fit) or a scene
// file (.json); the command line's view options are for the former only.
int runRender(const std::string& in, const std::string& out, Scene defaults, bool viewOptionsGiven,
              int threads, const std::string& layout, bool force) {
  Scene scene;
  if (std::filesystem::path(in).extension() == ".json") {
    if (viewOptionsGiven)
      throw Error(ErrorKind::Usage, in + ": a scene file sets the image size and the camera; leave "
                                         "out --width, --height, --azimuth, --elevation, --lod");
    scene = readScene(in);
  } else {
    scene = std::move(defaults);
    scene.dag = in;
  }
  if (threads > 0) scene.threads = threads;
  refuseToReplace(out, force);
  // The tracing layout is copied from the plain DAG; in place, compact levels are not expanded.
  const SvdagFile file = SvdagFile::open(scene.dag, layout == "tracing");
  // A compact (version 2) file is traced in place too, not expanded.
  const auto tracer = [&] {
    try {
      return makeFileTracer(file.contents(),
                            layout == "tracing" ? DagLayout::Tracing : DagLayout::InPlace);
    } catch (const Error&) {
      file.throwIfChanged();  // the tracing layout's copy read a file rewritten under it
      throw;
    }
  }();
  if (file.contents().symmetryGroup != 0 && layout != "tracing")
    std::fprintf(stderr, "%s: compact levels (%d transforms) traced in place, %llu bytes\n",
                 scene.dag.c_str(), file.contents().symmetryGroup,
                 static_cast<unsigned long long>(tracer->bytes()));
  RenderStats stats;
  const Image image = render(*tracer, file.contents().transform, scene, &stats);
  file.throwIfContentChanged();  // cut short or rewritten while traced: the picture is void
  writeImage(image, out);
  // Only the effects the scene lists are traced; the counts show it.
  std::fprintf(
      stderr,
      "%s: %dx%d, primary %llu rays (%llu hit, %llu beams, %llu empty), shadow %llu rays, ao %llu "
      "rays, %.1f Mrays/s, %.2f steps per ray, %.2f s\n",
      out.c_str(), scene.width, scene.height, static_cast<unsigned long long>(stats.primaryRays),
      static_cast<unsigned long long>(stats.hits), static_cast<unsigned long long>(stats.beams),
      static_cast<unsigned long long>(stats.emptyBeams),
      static_cast<unsigned long long>(stats.shadowRays),
      static_cast<unsigned long long>(stats.aoRays), double(stats.rays()) / stats.seconds / 1e6,
      double(stats.steps) / double(std::max<uint64_t>(1, stats.rays())), stats.seconds);
  return 0;
}

// What svodag-serve asks for: the DAG on descriptor `fd` (the one its
// catalogue validated, inherited), called `name` in errors; `checksum` is
// the header checksum the catalogue saw. Prints "rays R steps S" on stdout.
struct PreviewCommand {
  CLI::App* command = nullptr;
  int fd = -1;
  std::string name, checksum, out;
  int width = 512, height = 512;
  double azimuth = 35, elevation = 20;
};

void addPreviewCommand(CLI::App& app, PreviewCommand& c) {
  c.command = app.add_subcommand(
      "preview", "for svodag-serve: the preview of a DAG on an inherited descriptor");
  c.command->add_option("--fd", c.fd, "the descriptor of the .svdag file")->required();
  c.command->add_option("--name", c.name, "what errors call the file")->required();
  c.command
      ->add_option("--checksum", c.checksum,
                   "its header checksum when it was validated (16 hex digits)")
      ->required();
  c.command->add_option("-o,--output", c.out, "the .png, replaced if it exists")->required();
  c.command->add_option("--width", c.width);
  c.command->add_option("--height", c.height);
  c.command->add_option("--azimuth", c.azimuth);
  c.command->add_option("--elevation", c.elevation);
}

int runPreview(const PreviewCommand& c) {
  // The catalogue validated these bytes whole (their header checksum is c.checksum, compared
  // below): the canonical check again, about 7 s for a compact file of 66 MB, would take a large
  // one's preview past its time limit. The structure is checked, so the walk is safe.
  const SvdagFile file =
      SvdagFile::openDescriptor(c.fd, c.name, false, CompactCheck::StructureOnly);
  // Changed in place since the catalogue validated it: its picture must not
  // be cached under the checksum of the bytes it replaced.
  if (hex64(file.contents().headerChecksum) != c.checksum) {
    const Error changed(ErrorKind::Io, c.name + ": changed since it was validated");
    std::fputs(failureReport(changed).c_str(), stderr);  // the CLI's one error line
    return service::kPreviewChangedExit;
  }
  crashPoint(
      "preview-traced");  // tests change or kill the renderer here, between validation and trace
  const auto tracer = makeFileTracer(file.contents());
  Scene scene;
  scene.width = c.width, scene.height = c.height;
  scene.camera.azimuthDegrees = c.azimuth, scene.camera.elevationDegrees = c.elevation;
  scene.threads = 1;
  // No deeper than a pixel: the cost is the picture's, not the DAG's
  // (a 1.7 KB DAG of depth 21 took 72 steps a ray to its voxels, 4 so).
  scene.lodPixels = 1;
  RenderStats stats;
  const Image image = render(*tracer, file.contents().transform, scene, &stats);
  file.throwIfContentChanged();  // cut short or rewritten while traced: the picture is void
  writeImage(image, c.out);
  std::printf("rays %llu steps %llu\n", static_cast<unsigned long long>(stats.rays()),
              static_cast<unsigned long long>(stats.steps));
  return 0;
}

}  // namespace

static int runSvodagRender(int argc, char** argv) {
  ignoreFileSizeSignal();
  CLI::App app{
      "svodag-render: `svodag render`, which writes pictures through OpenImageIO (svodag runs it "
      "for that command)"};
  app.require_subcommand(1);
  RenderCommand c;
  addRenderCommand(app, c);
  PreviewCommand preview;
  addPreviewCommand(app, preview);
  if (const std::optional<int> stop = parseCommandLine(app, argc, argv)) return *stop;
  try {
    if (preview.command->parsed()) return runPreview(preview);
    return runRender(c.in, c.out, c.defaults, c.viewOptionsGiven(), c.threads, c.layout, c.force);
  } catch (...) {
    return reportFailure();
  }
}

// What the command printed is part of its work (finishStandardOutput).
int main(int argc, char** argv) { return finishStandardOutput(runSvodagRender(argc, argv)); }
