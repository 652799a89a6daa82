#include "render/render.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "core/error.h"
#include "core/parallel.h"
#include "render/shading.h"

namespace svodag {

Image render(const Tracer& tracer, const WorldTransform& transform, const Scene& scene,
             RenderStats* stats) {
  if (scene.width < 1 || scene.height < 1 || scene.width > 16384 || scene.height > 16384)
    throw Error(ErrorKind::Usage, "render: image size " + std::to_string(scene.width) + "x" +
                                      std::to_string(scene.height) + " outside 1..16384");
  const int n = int(std::lround(std::sqrt(scene.samples)));
  if (scene.samples < 1 || scene.samples > 64 || n * n != scene.samples)
    throw Error(ErrorKind::Usage, "render: " + std::to_string(scene.samples) +
                                      " samples per pixel: must be a square, 1 .. 64");
  const auto start = std::chrono::steady_clock::now();
  // The picture starts as the background: no voxel anywhere.
  const size_t pixels = size_t(scene.width) * size_t(scene.height);
  Image image{scene.width,
              scene.height,
              std::vector<float>(pixels * 3),
              std::vector<float>(pixels, INFINITY),
              std::vector<float>(pixels * 3, 0.0f),
              std::vector<float>(pixels, 0.0f)};
  // The camera, framed on the occupied voxels or where the scene puts it.
  const Box box = framingBox(tracer);
  CameraRays camera = cameraRays(scene, transform, box);
  // The primary rays, each beam's hits shaded as they come, once per sample
  // (each pass adds to the pixels, in sample order: the same sums on any
  // number of threads).
  const int threads = threadCount(scene.threads);
  Shader shader(tracer, transform, scene, camera, box, threads, image);
  PrimaryStats primary;
  // The shader asks colourAt of every hit: their ranks then come from the walks' paths.
  const bool ranks =
      scene.effects.colours && scene.effects.shading == Shading::Lambert && tracer.hasColours();
  for (int sample = 0; sample < scene.samples; ++sample) {
    std::tie(camera.sampleX, camera.sampleY) = samplePoint(sample, scene.samples);
    shader.setSample(sample);
    PrimaryStats pass;
    tracePrimaryRays(tracer, camera, {scene.lodPixels, scene.beams, threads, ranks}, shader, &pass);
    primary.rays += pass.rays, primary.hits += pass.hits, primary.steps += pass.steps;
    primary.beams += pass.beams, primary.emptyBeams += pass.emptyBeams;
  }
  if (scene.samples > 1) {
    const float share = 1.0f / float(scene.samples);
    for (float& c : image.rgb) c *= share;
    for (float& a : image.alpha) a *= share;
  }
  if (stats) {
    *stats = {};
    stats->primaryRays = primary.rays;
    stats->hits = primary.hits;
    stats->beams = primary.beams;
    stats->emptyBeams = primary.emptyBeams;
    stats->steps = primary.steps;
    for (const Shader::Counts& c : shader.counts()) {
      stats->steps += c.steps;
      stats->shadowRays += c.shadowRays;
      stats->aoRays += c.aoRays;
    }
    stats->seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  return image;
}

}  // namespace svodag
