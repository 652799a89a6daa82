// svodag-render: `svodag render`, which writes the picture through
// OpenImageIO. svodag runs it in its own place for that command, with the
// same arguments (apps/commands.h), so that only this command loads
// OpenImageIO.
#include <algorithm>
#include <cstdio>
#include <filesystem>

#include "apps/commands.h"
#include "core/error.h"
#include "formats/svdag.h"
#include "render/image_file.h"
#include "render/render.h"
#include "render/trace.h"

using namespace svodag;

namespace {

// `in` is a .svdag file (rendered with `defaults`, framed to fit) or a scene
// file (.json); the command line's view options are for the former only.
int runRender(const std::string& in, const std::string& out, Scene defaults, bool viewOptionsGiven, int threads,
              const std::string& layout, bool force) {
  Scene scene;
  if (std::filesystem::path(in).extension() == ".json") {
    if (viewOptionsGiven)
      throw Error(ErrorKind::Usage, in + ": a scene file sets the image size and the camera; leave out --width, --height, --azimuth, --elevation, --lod");
    scene = readScene(in);
  } else {
    scene = std::move(defaults);
    scene.dag = in;
  }
  if (threads > 0) scene.threads = threads;
  refuseToReplace(out, force);
  const SvdagFile file = SvdagFile::open(scene.dag);
  const auto tracer = makeDagTracer(file.contents().dag, layout == "tracing" ? DagLayout::Tracing : DagLayout::InPlace);
  RenderStats stats;
  const Image image = render(*tracer, file.contents().transform, scene, &stats);
  file.throwIfChanged();  // cut short or rewritten while it was traced: the picture is void
  writeImage(image, out);
  // Only the effects the scene lists are traced; the counts show it.
  std::fprintf(stderr, "%s: %dx%d, primary %llu rays (%llu hit, %llu beams, %llu empty), shadow %llu rays, ao %llu rays, %.1f Mrays/s, %.2f steps per ray, %.2f s\n",
               out.c_str(), scene.width, scene.height, static_cast<unsigned long long>(stats.primaryRays),
               static_cast<unsigned long long>(stats.hits), static_cast<unsigned long long>(stats.beams),
               static_cast<unsigned long long>(stats.emptyBeams), static_cast<unsigned long long>(stats.shadowRays),
               static_cast<unsigned long long>(stats.aoRays), double(stats.rays()) / stats.seconds / 1e6,
               double(stats.steps) / double(std::max<uint64_t>(1, stats.rays())), stats.seconds);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  ignoreFileSizeSignal();
  CLI::App app{"svodag-render: `svodag render`, which writes pictures through OpenImageIO (svodag runs it for that command)"};
  app.require_subcommand(1);
  RenderCommand c;
  addRenderCommand(app, c);
  if (const std::optional<int> stop = parseCommandLine(app, argc, argv)) return *stop;
  try {
    return runRender(c.in, c.out, c.defaults, c.viewOptionsGiven(), c.threads, c.layout, c.force);
  } catch (...) {
    return reportFailure();
  }
}
