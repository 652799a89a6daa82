#include "render/render.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <thread>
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
  const CameraRays camera = cameraRays(scene, transform, box);
  // The primary rays, each beam's hits shaded as they come.
  const int threads = threadCount(scene.threads);
  Shader shader(tracer, transform, scene, camera, box, threads, image);
  PrimaryStats primary;
  tracePrimaryRays(tracer, camera, {scene.lodPixels, scene.beams, threads}, shader, &primary);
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
