#include "render/scene.h"

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.h"
#include "formats/file_io.h"

namespace svodag {

namespace {

using Json = nlohmann::json;

class SceneReader {
 public:
  explicit SceneReader(std::string name) : name_(std::move(name)) {}

  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    throw Error(ErrorKind::Usage, name_ + ": " + key + ": " + what);
  }
  void onlyKeys(const Json& object, const std::string& key,
                std::initializer_list<const char*> allowed) const {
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
    if (!std::isfinite(x) || x < lo || x > hi)
      fail(key, "must be in " + format(lo) + " .. " + format(hi));
    return x;
  }
  int integer(const Json& v, const std::string& key, int lo, int hi) const {
    if (!v.is_number_integer()) fail(key, "expected an integer");
    const int64_t x = v.get<int64_t>();
    if (x < lo || x > hi)
      fail(key, "must be in " + std::to_string(lo) + " .. " + std::to_string(hi));
    return int(x);
  }
  Vec3 vector(const Json& v, const std::string& key, bool nonZero) const {
    if (!v.is_array() || v.size() != 3) fail(key, "expected [x, y, z]");
    Vec3 out;
    for (size_t i = 0; i < 3; ++i)
      out[i] = number(v[i], key + "[" + std::to_string(i) + "]", -1e300, 1e300);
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

Scene parseScene(const std::string& text, const std::string& name,
                 const std::string& baseDirectory) {
  const SceneReader r(name);
  Json j;
  try {
    j = Json::parse(text);
  } catch (const Json::parse_error& e) {
    throw Error(ErrorKind::Usage,
                name + ": not JSON: byte " + std::to_string(e.byte) + ": " + e.what());
  }
  r.onlyKeys(j, "", {"dag", "camera", "width", "height", "effects", "lod", "beams", "threads"});
  Scene scene;
  if (!j.contains("dag") || !j["dag"].is_string() || j["dag"].get<std::string>().empty())
    r.fail("dag", "expected the path of a .svdag file");
  const std::filesystem::path dag = j["dag"].get<std::string>();
  scene.dag =
      (dag.is_absolute() || baseDirectory.empty() ? dag
                                                  : std::filesystem::path(baseDirectory) / dag)
          .string();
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
        r.fail("camera.fit", cam.fit ? "expected true (no position is given)"
                                     : "expected false (a position is given)");
      if (c.contains("fov")) cam.fovDegrees = r.number(c["fov"], "camera.fov", 1, 170);
      if (cam.fit) {
        for (const char* k : {"target", "up"})
          if (c.contains(k))
            r.fail(std::string("camera.") + k,
                   "needs a position (a fit camera aims at the voxels)");
        if (c.contains("azimuth"))
          cam.azimuthDegrees = r.number(c["azimuth"], "camera.azimuth", -3600, 3600);
        if (c.contains("elevation"))
          cam.elevationDegrees = r.number(c["elevation"], "camera.elevation", -90, 90);
      } else {
        for (const char* k : {"azimuth", "elevation"})
          if (c.contains(k)) r.fail(std::string("camera.") + k, "only for a fit camera");
        if (!c.contains("target")) r.fail("camera.target", "needed with a position");
        cam.position = r.vector(c["position"], "camera.position", false);
        cam.target = r.vector(c["target"], "camera.target", false);
        if (c.contains("up")) cam.up = r.vector(c["up"], "camera.up", true);
        const Vec3 forward = sub(cam.target, cam.position);
        if (!(length(forward) > 0)) r.fail("camera.target", "is the camera's position");
        if (!(length(cross(normalize(forward), normalize(cam.up))) > 1e-9))
          r.fail("camera.up", "is parallel to the view direction");
      }
    }
  }
  if (j.contains("effects")) {
    const Json& e = j["effects"];
    r.onlyKeys(e, "effects", {"shading", "light", "shadows", "ao"});
    Effects& fx = scene.effects;
    if (e.contains("shading")) {
      const std::string s = e["shading"].is_string() ? e["shading"].get<std::string>() : "";
      if (s == "lambert")
        fx.shading = Shading::Lambert;
      else if (s == "normal")
        fx.shading = Shading::Normal;
      else if (s == "depth")
        fx.shading = Shading::Depth;
      else
        r.fail("effects.shading", "expected \"lambert\", \"normal\" or \"depth\"");
    }
    if (e.contains("light")) fx.light = r.vector(e["light"], "effects.light", true);
    if (e.contains("shadows")) {
      r.onlyKeys(e["shadows"], "effects.shadows", {"sun"});
      if (!e["shadows"].contains("sun"))
        r.fail("effects.shadows.sun", "expected the direction towards the sun");
      fx.shadowSun = r.vector(e["shadows"]["sun"], "effects.shadows.sun", true);
      if (e.contains("light"))
        r.fail("effects.light", "the light is the shadows' sun; give one of them");
      fx.light = *fx.shadowSun;
    }
    if (e.contains("ao")) {
      r.onlyKeys(e["ao"], "effects.ao", {"samples", "radius"});
      AmbientOcclusion ao;
      if (e["ao"].contains("samples"))
        ao.samples = r.integer(e["ao"]["samples"], "effects.ao.samples", 1, 4096);
      if (e["ao"].contains("radius"))
        ao.radiusVoxels = r.number(e["ao"]["radius"], "effects.ao.radius", 1e-3, 1e9);
      fx.ao = ao;
    }
  }
  return scene;
}

Scene readScene(const std::string& path) {
  const InputFile file(path);  // a FIFO or a device is refused, not waited on or read forever
  std::string text;
  readDescriptorInChunks(file.fd(), path,
                         [&](const char* data, size_t bytes) { text.append(data, bytes); });
  return parseScene(text, path, std::filesystem::path(path).parent_path().string());
}

}  // namespace svodag
