#include "render/render.h"

#include <unistd.h>

#include <immintrin.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>
#include <tuple>

#include "core/error.h"
#include "core/parallel.h"
#include "formats/file_io.h"

namespace svodag {

namespace {

// --- scenes ------------------------------------------------------------------

using Json = nlohmann::json;

class SceneReader {
 public:
  explicit SceneReader(std::string name) : name_(std::move(name)) {}

  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    throw Error(ErrorKind::Usage, name_ + ": " + key + ": " + what);
  }
  void onlyKeys(const Json& object, const std::string& key, std::initializer_list<const char*> allowed) const {
    if (!object.is_object()) fail(key, "expected an object");
    for (const auto& [k, v] : object.items()) {
      bool known = false;
      for (const char* a : allowed) known = known || k == a;
      if (!known) fail(key.empty() ? k : key + "." + k, "unknown key");
    }
  }
  double number(const Json& v, const std::string& key, double lo, double hi) const {
    if (!v.is_number()) fail(key, "expected a number");
    const double x = v.get<double>();
    if (!std::isfinite(x) || x < lo || x > hi) fail(key, "must be in " + format(lo) + " .. " + format(hi));
    return x;
  }
  int integer(const Json& v, const std::string& key, int lo, int hi) const {
    if (!v.is_number_integer()) fail(key, "expected an integer");
    const int64_t x = v.get<int64_t>();
    if (x < lo || x > hi) fail(key, "must be in " + std::to_string(lo) + " .. " + std::to_string(hi));
    return int(x);
  }
  Vec3 vector(const Json& v, const std::string& key, bool nonZero) const {
    if (!v.is_array() || v.size() != 3) fail(key, "expected [x, y, z]");
    Vec3 out;
    for (size_t i = 0; i < 3; ++i) out[i] = number(v[i], key + "[" + std::to_string(i) + "]", -1e300, 1e300);
    if (nonZero && !(length(out) > 0)) fail(key, "must not be zero");
    return out;
  }

 private:
  static std::string format(double x) {
    std::ostringstream s;
    s << x;
    return s.str();
  }
  std::string name_;
};

}  // namespace

Scene parseScene(const std::string& text, const std::string& name, const std::string& baseDirectory) {
  const SceneReader r(name);
  Json j;
  try {
    j = Json::parse(text);
  } catch (const Json::parse_error& e) {
    throw Error(ErrorKind::Usage, name + ": not JSON: byte " + std::to_string(e.byte) + ": " + e.what());
  }
  r.onlyKeys(j, "", {"dag", "camera", "width", "height", "effects", "lod", "beams", "threads"});
  Scene scene;
  if (!j.contains("dag") || !j["dag"].is_string() || j["dag"].get<std::string>().empty()) r.fail("dag", "expected the path of a .svdag file");
  const std::filesystem::path dag = j["dag"].get<std::string>();
  scene.dag = (dag.is_absolute() || baseDirectory.empty() ? dag : std::filesystem::path(baseDirectory) / dag).string();
  if (j.contains("width")) scene.width = r.integer(j["width"], "width", 1, 16384);
  if (j.contains("height")) scene.height = r.integer(j["height"], "height", 1, 16384);
  if (j.contains("lod")) scene.lodPixels = r.number(j["lod"], "lod", 0, 64);
  if (j.contains("beams")) {
    if (!j["beams"].is_boolean()) r.fail("beams", "expected true or false");
    scene.beams = j["beams"].get<bool>();
  }
  if (j.contains("threads")) scene.threads = r.integer(j["threads"], "threads", 0, 1024);
  if (j.contains("camera")) {
    const Json& c = j["camera"];
    if (c.is_string()) {
      if (c.get<std::string>() != "fit") r.fail("camera", "expected \"fit\" or an object");
    } else {
      r.onlyKeys(c, "camera", {"fit", "azimuth", "elevation", "position", "target", "up", "fov"});
      Camera& cam = scene.camera;
      cam.fit = !c.contains("position");
      if (c.contains("fit") && (!c["fit"].is_boolean() || c["fit"].get<bool>() != cam.fit))
        r.fail("camera.fit", cam.fit ? "expected true (no position is given)" : "expected false (a position is given)");
      if (c.contains("fov")) cam.fovDegrees = r.number(c["fov"], "camera.fov", 1, 170);
      if (cam.fit) {
        for (const char* k : {"target", "up"})
          if (c.contains(k)) r.fail(std::string("camera.") + k, "needs a position (a fit camera aims at the voxels)");
        if (c.contains("azimuth")) cam.azimuthDegrees = r.number(c["azimuth"], "camera.azimuth", -3600, 3600);
        if (c.contains("elevation")) cam.elevationDegrees = r.number(c["elevation"], "camera.elevation", -90, 90);
      } else {
        for (const char* k : {"azimuth", "elevation"})
          if (c.contains(k)) r.fail(std::string("camera.") + k, "only for a fit camera");
        if (!c.contains("target")) r.fail("camera.target", "needed with a position");
        cam.position = r.vector(c["position"], "camera.position", false);
        cam.target = r.vector(c["target"], "camera.target", false);
        if (c.contains("up")) cam.up = r.vector(c["up"], "camera.up", true);
        const Vec3 forward = sub(cam.target, cam.position);
        if (!(length(forward) > 0)) r.fail("camera.target", "is the camera's position");
        if (!(length(cross(normalize(forward), normalize(cam.up))) > 1e-9)) r.fail("camera.up", "is parallel to the view direction");
      }
    }
  }
  if (j.contains("effects")) {
    const Json& e = j["effects"];
    r.onlyKeys(e, "effects", {"shading", "light", "shadows", "ao"});
    Effects& fx = scene.effects;
    if (e.contains("shading")) {
      const std::string s = e["shading"].is_string() ? e["shading"].get<std::string>() : "";
      if (s == "lambert") fx.shading = Shading::Lambert;
      else if (s == "normal") fx.shading = Shading::Normal;
      else if (s == "depth") fx.shading = Shading::Depth;
      else r.fail("effects.shading", "expected \"lambert\", \"normal\" or \"depth\"");
    }
    if (e.contains("light")) fx.light = r.vector(e["light"], "effects.light", true);
    if (e.contains("shadows")) {
      r.onlyKeys(e["shadows"], "effects.shadows", {"sun"});
      if (!e["shadows"].contains("sun")) r.fail("effects.shadows.sun", "expected the direction towards the sun");
      fx.shadowSun = r.vector(e["shadows"]["sun"], "effects.shadows.sun", true);
      if (e.contains("light")) r.fail("effects.light", "the light is the shadows' sun; give one of them");
      fx.light = *fx.shadowSun;
    }
    if (e.contains("ao")) {
      r.onlyKeys(e["ao"], "effects.ao", {"samples", "radius"});
      AmbientOcclusion ao;
      if (e["ao"].contains("samples")) ao.samples = r.integer(e["ao"]["samples"], "effects.ao.samples", 1, 4096);
      if (e["ao"].contains("radius")) ao.radiusVoxels = r.number(e["ao"]["radius"], "effects.ao.radius", 1e-3, 1e9);
      fx.ao = ao;
    }
  }
  return scene;
}

Scene readScene(const std::string& path) {
  const InputFile file(path);  // a FIFO or a device is refused, not waited on or read forever
  std::string text;
  readDescriptorInChunks(file.fd(), path, [&](const char* data, size_t bytes) { text.append(data, bytes); });
  return parseScene(text, path, std::filesystem::path(path).parent_path().string());
}

// --- framing -----------------------------------------------------------------

Box framingBox(const Tracer& tracer) {
  const VoxelBox& b = tracer.occupied();
  if (b.empty()) return {};
  return {{double(b.lo[0]), double(b.lo[1]), double(b.lo[2])}, {double(b.hi[0]), double(b.hi[1]), double(b.hi[2])}};
}

// (directionsInLanes below computes the same, operation for operation: a
// change here is a change there.)
Vec3 CameraRays::directionAt(double x, double y) const {
  const double u = (2 * x / width - 1) * tanHalfFov * aspect;
  const double v = (1 - 2 * y / height) * tanHalfFov;
  return normalize(add(forward, add(scale(right, u), scale(up, v))));
}

namespace {

// CameraRays::directionAt's arithmetic for four pixels of a row at once,
// operation for operation (none fused; each is exactly rounded at any
// width), so every direction is the same bits as the scalar one's.
[[gnu::target("avx2")]] void directionsInLanes(const CameraRays& c, int x0, int y0, int x1, int y1, Vec3* out) {
  const int across = x1 - x0;
  __m256d across4[2];  // u of each column, the same on every row
  for (int k = 0; k < across; k += 4) {
    const __m256d x = _mm256_add_pd(_mm256_setr_pd(x0 + k, x0 + k + 1, x0 + k + 2, x0 + k + 3), _mm256_set1_pd(0.5));
    across4[k / 4] = _mm256_mul_pd(
        _mm256_mul_pd(_mm256_sub_pd(_mm256_div_pd(_mm256_mul_pd(_mm256_set1_pd(2), x), _mm256_set1_pd(c.width)), _mm256_set1_pd(1)),
                      _mm256_set1_pd(c.tanHalfFov)),
        _mm256_set1_pd(c.aspect));
  }
  for (int y = y0; y < y1; ++y) {
    const double v = (1 - 2 * (y + 0.5) / c.height) * c.tanHalfFov;
    for (int k = 0; k < across; k += 4) {
      const __m256d u = across4[k / 4];
      __m256d d[3];
      for (int a = 0; a < 3; ++a)
        d[a] = _mm256_add_pd(_mm256_set1_pd(c.forward[a]),
                             _mm256_add_pd(_mm256_mul_pd(_mm256_set1_pd(c.right[a]), u), _mm256_set1_pd(c.up[a] * v)));
      const __m256d squared = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(d[0], d[0]), _mm256_mul_pd(d[1], d[1])), _mm256_mul_pd(d[2], d[2]));
      const __m256d inverse = _mm256_div_pd(_mm256_set1_pd(1), _mm256_sqrt_pd(squared));
      alignas(32) double lanes[3][4];
      for (int a = 0; a < 3; ++a) _mm256_store_pd(lanes[a], _mm256_mul_pd(d[a], inverse));
      for (int i = 0; i < 4 && k + i < across; ++i) *out++ = {lanes[0][i], lanes[1][i], lanes[2][i]};
    }
  }
}

}  // namespace

void CameraRays::directions(int x0, int y0, int x1, int y1, Vec3* out) const {
  if (x1 - x0 > 8) throw Error(ErrorKind::Internal, "CameraRays::directions: more than 8 pixels across");
  static const bool lanes = __builtin_cpu_supports("avx2");
  if (lanes) return directionsInLanes(*this, x0, y0, x1, y1, out);
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) *out++ = direction(x, y);
}

CameraRays cameraRays(const Scene& scene, const WorldTransform& transform, const Box& box) {
  const Camera& cam = scene.camera;
  CameraRays out;
  out.width = scene.width, out.height = scene.height;
  out.aspect = double(scene.width) / scene.height;
  const double halfFov = cam.fovDegrees * M_PI / 360;
  out.tanHalfFov = std::tan(halfFov);
  Vec3 upHint{0, 1, 0};
  if (cam.fit) {
    // A sphere around the occupied box fills the field of view.
    const Vec3 centre = scale(add(box.lo, box.hi), 0.5);
    const double radius = 0.5 * length(sub(box.hi, box.lo)) + 1;
    const double az = cam.azimuthDegrees * M_PI / 180, el = cam.elevationDegrees * M_PI / 180;
    const Vec3 toCamera = {std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az)};
    out.eye = add(centre, scale(toCamera, radius / std::sin(halfFov)));
    out.forward = scale(toCamera, -1);
  } else {
    auto toVoxels = [&](const Vec3& w) { return scale(sub(w, transform.origin), 1.0 / transform.voxelSize); };
    out.eye = toVoxels(cam.position);
    out.forward = normalize(sub(toVoxels(cam.target), out.eye));
    upHint = normalize(cam.up);
  }
  if (length(cross(out.forward, upHint)) < 1e-3) upHint = std::abs(out.forward[2]) < 0.9 ? Vec3{0, 0, 1} : Vec3{1, 0, 0};
  out.right = normalize(cross(out.forward, upHint));
  out.up = cross(out.right, out.forward);
  return out;
}

// --- rendering ---------------------------------------------------------------

namespace {

// A hash of (pixel, sample) to [0, 1): the same picture on any number of
// threads.
double uniform(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  x ^= x >> 31;
  return double(x >> 11) * 0x1.0p-53;
}

// Secondary rays leave the face a little above it, so they do not hit the
// voxel they start from.
constexpr double kFaceOffset = 1e-4;

}  // namespace

namespace {

// Bounds on the distance from `eye` to any point of the box (through the
// sphere around it): near is 0 when the eye is inside.
std::pair<double, double> distancesTo(const Box& box, const Vec3& eye) {
  const double radius = 0.5 * length(sub(box.hi, box.lo));
  const double centre = length(sub(scale(add(box.lo, box.hi), 0.5), eye));
  return {std::max(0.0, centre - radius), centre + radius};
}

}  // namespace

void tracePrimaryRays(const Tracer& tracer, const CameraRays& camera, const PrimaryRays& options, PixelSink& sink,
                      PrimaryStats* stats) {
  // Pixels go out in square tiles: neighbouring rays visit the same nodes,
  // which then stay in cache. Each tile's rays go out in beams of
  // kBeam x kBeam pixels that start where their pyramid stops being empty,
  // found on cubes about half a beam wide where the model is nearest (and,
  // with a cone, no smaller than any cube a cone stops at, so that a beam
  // never starts inside such a cube).
  constexpr int kTile = 16, kBeam = 8;
  static const std::array<RayHit, kBeam * kBeam> kMisses{};  // an empty beam's hits: none, no step
  const Box box = framingBox(tracer);
  const auto [nearT, farT] = distancesTo(box, camera.eye);
  const double pixelSlope = 2 * camera.tanHalfFov / camera.height;
  const double coneSlope = options.lodPixels * pixelSlope;
  // Cells no larger than the grid (larger ones gain nothing), which also
  // ends both loops for any eye, however far or infinite.
  const int64_t gridSize = int64_t{1} << tracer.depth();
  int64_t beamCell = 1;
  while (beamCell < gridSize && double(beamCell * 2) <= 0.5 * kBeam * pixelSlope * nearT) beamCell *= 2;
  while (beamCell < gridSize && !(double(beamCell) >= coneSlope * farT)) beamCell *= 2;
  const int tilesAcross = (camera.width + kTile - 1) / kTile;
  const int tiles = tilesAcross * ((camera.height + kTile - 1) / kTile);
  const int threads = options.threads > 0 ? options.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  std::atomic<int> nextTile{0};
  std::atomic<uint64_t> hits{0}, steps{0}, beams{0}, emptyBeams{0};
  auto work = [&](int worker) {
    uint64_t myHits = 0, mySteps = 0, myBeams = 0, myEmptyBeams = 0;
    for (int tile; (tile = nextTile.fetch_add(1)) < tiles;) {
      const int tx = tile % tilesAcross * kTile, ty = tile / tilesAcross * kTile;
      for (int by = ty; by < std::min(ty + kTile, camera.height); by += kBeam)
        for (int bx = tx; bx < std::min(tx + kTile, camera.width); bx += kBeam) {
          const int bx1 = std::min(bx + kBeam, camera.width), by1 = std::min(by + kBeam, camera.height);
          double tStart = 0;
          if (options.beams) {
            // The pyramid through the beam's outer pixel edges: half a pixel
            // wider than its rays' centres on every side.
            const std::array<Vec3, 4> corners = {camera.directionAt(bx, by), camera.directionAt(bx1, by),
                                                 camera.directionAt(bx1, by1), camera.directionAt(bx, by1)};
            tStart = tracer.beamStart(camera.eye, corners, beamCell);
            ++myBeams;
            myEmptyBeams += tStart == kNoLimit;
          }
          // The beam's rays traced together; an empty beam's all miss and
          // are not even set up.
          std::array<Vec3, kBeam * kBeam> directions;
          const size_t count = size_t(bx1 - bx) * size_t(by1 - by);
          camera.directions(bx, by, bx1, by1, directions.data());
          if (tStart == kNoLimit) {
            sink.beam(worker, bx, by, bx1, by1, std::span(directions.data(), count), std::span(kMisses.data(), count));
            continue;
          }
          std::array<RayHit, kBeam * kBeam> found;
          tracer.traceMany(RayBatch(std::span(&camera.eye, 1), std::span(directions.data(), count)), kNoLimit, coneSlope, tStart,
                           std::span(found.data(), count));
          for (size_t i = 0; i < count; ++i) mySteps += found[i].steps, myHits += found[i].hit;
          sink.beam(worker, bx, by, bx1, by1, std::span(directions.data(), count), std::span(found.data(), count));
        }
    }
    hits += myHits, steps += mySteps, beams += myBeams, emptyBeams += myEmptyBeams;
  };
  // The first exception a sink throws is rethrown once every thread has
  // stopped (the others stop taking tiles).
  onThreads(threads, [&](int worker) {
    try {
      work(worker);
    } catch (...) {
      nextTile = tiles;
      throw;
    }
  });
  if (stats) {
    stats->rays = uint64_t(camera.width) * uint64_t(camera.height);
    stats->hits = hits;
    stats->steps = steps;
    stats->beams = beams;
    stats->emptyBeams = emptyBeams;
  }
}

namespace {

// Shades each primary hit, tracing the shadow and AO rays the scene calls
// for, into the image. A beam's shadow rays are traced as one batch (they
// leave points near each other, in one direction: the tracer walks them
// in vector lanes), and so are each pixel's AO rays (they leave one point,
// and start in the node beside it, found once for all of them).
class Shader final : public PixelSink {
 public:
  struct alignas(64) Counts {  // one cache line per worker
    uint64_t steps = 0, shadowRays = 0, aoRays = 0;
  };
  Shader(const Tracer& tracer, const WorldTransform& transform, const Scene& scene, const CameraRays& camera, const Box& box,
         int threads, Image& image)
      : tracer(tracer), transform(transform), fx(scene.effects), camera(camera), width(scene.width), image(image),
        light(normalize(scene.effects.light)), counts(size_t(threads)), scratch(size_t(threads)) {
    // Depth shading spans the occupied box as seen from the eye.
    std::tie(nearT, farT) = distancesTo(box, camera.eye);
    farT = std::max(nearT + 1, farT);
  }

  void beam(int worker, int x0, int y0, int x1, int y1, std::span<const Vec3> directions, std::span<const RayHit> hits) override {
    Counts& mine = counts[size_t(worker)];
    Scratch& work = scratch[size_t(worker)];
    const size_t count = hits.size();
    // Each hit's face normal, and the point its secondary rays leave from:
    // the hit point, exactly on the face it entered, a little above it.
    work.normal.resize(count), work.from.resize(count), work.sunVisible.assign(count, 1.0);
    work.shadowFrom.clear(), work.shadowPixel.clear();
    for (size_t i = 0; i < count; ++i) {
      const RayHit& h = hits[i];
      if (!h.hit) continue;
      const size_t a = size_t(h.axis);
      Vec3 n{0, 0, 0};
      n[a] = h.normalSign != 0 ? double(h.normalSign) : (directions[i][a] > 0 ? -1.0 : 1.0);
      Vec3 at = add(camera.eye, scale(directions[i], h.t));
      if (h.normalSign != 0) at[a] = double(h.voxel[a] + (h.normalSign > 0 ? h.cubeSize : 0));
      work.normal[i] = n;
      work.from[i] = add(at, scale(n, kFaceOffset));
      if (fx.shadowSun && dot(n, light) > 0) work.shadowFrom.push_back(work.from[i]), work.shadowPixel.push_back(i);
    }
    if (!work.shadowFrom.empty()) {
      work.shadowHits.resize(work.shadowFrom.size());
      tracer.traceMany(RayBatch(work.shadowFrom, std::span(&light, 1)), kNoLimit, 0, 0, work.shadowHits);
      for (size_t k = 0; k < work.shadowHits.size(); ++k) {
        mine.steps += work.shadowHits[k].steps;
        if (work.shadowHits[k].hit) work.sunVisible[work.shadowPixel[k]] = 0;
      }
      mine.shadowRays += work.shadowHits.size();
    }
    const int bw = x1 - x0;
    for (size_t i = 0; i < count; ++i) {
      const int x = x0 + int(i) % bw, y = y0 + int(i) / bw;
      shade(mine, work, x, y, hits[i], work.normal[i], work.from[i], work.sunVisible[i]);
    }
  }

 private:
  // Per worker, reused from beam to beam.
  struct alignas(64) Scratch {
    std::vector<Vec3> normal, from, shadowFrom, aoDirections;
    std::vector<double> sunVisible;
    std::vector<size_t> shadowPixel;
    std::vector<RayHit> shadowHits, aoHits;
  };

  void shade(Counts& mine, Scratch& work, int x, int y, const RayHit& h, const Vec3& n, const Vec3& from, double sunVisible) {
    const size_t p = size_t(y) * size_t(width) + size_t(x);
    float* rgb = &image.rgb[p * 3];
    if (!h.hit) {
      rgb[0] = 0.11f, rgb[1] = 0.118f, rgb[2] = 0.141f;
      return;
    }
    const size_t a = size_t(h.axis);
    double skyVisible = 1;
    if (fx.ao) {
      // Cosine-weighted directions over the hemisphere of the face.
      const size_t t1 = (a + 1) % 3, t2 = (a + 2) % 3;
      work.aoDirections.resize(size_t(fx.ao->samples));
      for (int i = 0; i < fx.ao->samples; ++i) {
        const uint64_t seed = (uint64_t(p) << 12 | uint64_t(i)) * 2;
        const double r = std::sqrt(uniform(seed)), phi = 2 * M_PI * uniform(seed + 1);
        Vec3& d = work.aoDirections[size_t(i)];
        d = {0, 0, 0};
        d[a] = n[a] * std::sqrt(std::max(1e-12, 1 - r * r));
        d[t1] = r * std::cos(phi), d[t2] = r * std::sin(phi);
      }
      work.aoHits.resize(work.aoDirections.size());
      tracer.traceMany(RayBatch(std::span(&from, 1), work.aoDirections), fx.ao->radiusVoxels, 0, 0, work.aoHits);
      int occluded = 0;
      for (const RayHit& o : work.aoHits) mine.steps += o.steps, occluded += o.hit;
      mine.aoRays += uint64_t(fx.ao->samples);
      skyVisible = 1 - double(occluded) / fx.ao->samples;
    }
    Vec3 colour;
    switch (fx.shading) {
      case Shading::Lambert: {
        const double direct = std::max(0.0, dot(n, light)) * sunVisible;
        const double shade = 0.22 * skyVisible + 0.78 * direct;
        colour = {0.86 * shade, 0.80 * shade, 0.70 * shade};
        break;
      }
      case Shading::Normal:
        colour = scale(add(n, {1, 1, 1}), 0.5 * skyVisible * (0.5 + 0.5 * sunVisible));
        break;
      case Shading::Depth: {
        const double g = std::clamp(1 - (h.t - nearT) / (farT - nearT), 0.0, 1.0) * skyVisible * (0.5 + 0.5 * sunVisible);
        colour = {g, g, g};
        break;
      }
    }
    for (size_t c = 0; c < 3; ++c) rgb[c] = float(std::clamp(colour[c], 0.0, 1.0));
    image.depth[p] = float(h.t * transform.voxelSize);
    for (size_t c = 0; c < 3; ++c) image.normal[p * 3 + c] = float(n[c]);
    image.alpha[p] = 1;
  }

 public:
  const Tracer& tracer;
  const WorldTransform& transform;
  const Effects& fx;
  const CameraRays& camera;
  int width;
  Image& image;
  Vec3 light;
  double nearT = 0, farT = 1;
  std::vector<Counts> counts;
  std::vector<Scratch> scratch;
};

}  // namespace

Image render(const Tracer& tracer, const WorldTransform& transform, const Scene& scene, RenderStats* stats) {
  if (scene.width < 1 || scene.height < 1 || scene.width > 16384 || scene.height > 16384)
    throw Error(ErrorKind::Usage, "render: image size " + std::to_string(scene.width) + "x" + std::to_string(scene.height) +
                                      " outside 1..16384");
  const auto start = std::chrono::steady_clock::now();
  const size_t pixels = size_t(scene.width) * size_t(scene.height);
  Image image{scene.width, scene.height, std::vector<float>(pixels * 3), std::vector<float>(pixels, INFINITY),
              std::vector<float>(pixels * 3, 0.0f), std::vector<float>(pixels, 0.0f)};
  const Box box = framingBox(tracer);
  const CameraRays camera = cameraRays(scene, transform, box);
  const int threads = scene.threads > 0 ? scene.threads : int(std::max(1u, std::thread::hardware_concurrency()));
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
    for (const Shader::Counts& c : shader.counts) {
      stats->steps += c.steps;
      stats->shadowRays += c.shadowRays;
      stats->aoRays += c.aoRays;
    }
    stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  return image;
}

}  // namespace svodag
