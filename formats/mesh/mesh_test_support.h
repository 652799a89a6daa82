#pragma once
// For the mesh reader tests: one small reference mesh (a quad and four
// triangles: six triangles once fanned), files in the temporary directory,
// and whole streams collected for comparison.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/error.h"
#include "formats/mesh/mesh.h"
#include "formats/mesh/triangle_stream.h"

namespace svodag::test {

// Coordinates exact in float, so every format carries them unchanged.
inline const std::vector<Point3> kVertices = {
    {0, 0, 0}, {1, 0, 0}, {1, 1.75, 0}, {-2.5, 1, 0.25}, {0.5, 0.5, 3}};
inline const std::vector<std::vector<uint32_t>> kPolygons = {
    {0, 1, 2, 3}, {0, 1, 4}, {1, 2, 4}, {2, 3, 4}, {3, 0, 4}};

using FlatTriangle = std::array<double, 9>;

// The reference mesh's vertex lines, then its face lines ("count i j k..."):
// the body that ASCII PLY and OFF share.
inline std::string referenceBody() {
  std::string s;
  for (const Point3& v : kVertices)
    s += std::to_string(v[0]) + " " + std::to_string(v[1]) + " " + std::to_string(v[2]) + "\n";
  for (const auto& p : kPolygons) {
    s += std::to_string(p.size());
    for (uint32_t i : p) s += " " + std::to_string(i);
    s += "\n";
  }
  return s;
}

// The reference mesh as ASCII PLY.
inline std::string referencePly() {
  return "ply\nformat ascii 1.0\nelement vertex " + std::to_string(kVertices.size()) +
         "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
         std::to_string(kPolygons.size()) +
         "\nproperty list uchar int vertex_indices\nend_header\n" + referenceBody();
}

// Vertices and polygons (0-based) as OBJ.
inline std::string objOf(const std::vector<Point3>& vertices,
                         const std::vector<std::vector<uint32_t>>& faces) {
  std::string s;
  for (const Point3& v : vertices)
    s += "v " + std::to_string(v[0]) + " " + std::to_string(v[1]) + " " + std::to_string(v[2]) +
         "\n";
  for (const auto& f : faces) {
    s += "f";
    for (uint32_t i : f) s += " " + std::to_string(i + 1);
    s += "\n";
  }
  return s;
}

inline FlatTriangle flat(const Triangle& t) {
  FlatTriangle f{};
  for (int k = 0; k < 3; ++k)
    for (int a = 0; a < 3; ++a) f[size_t(3 * k + a)] = t.v[k][a];
  return f;
}

inline std::vector<FlatTriangle> flat(const std::vector<Triangle>& triangles) {
  std::vector<FlatTriangle> out;
  for (const Triangle& t : triangles) out.push_back(flat(t));
  return out;
}

// The reference mesh's triangles, fanned as the readers fan them.
inline std::vector<Triangle> referenceTriangles() {
  std::vector<Triangle> out;
  for (const auto& p : kPolygons)
    for (size_t k = 1; k + 1 < p.size(); ++k)
      out.push_back({{kVertices[p[0]], kVertices[p[k]], kVertices[p[k + 1]]}});
  return out;
}

inline std::vector<Triangle> trianglesOf(const TriangleMesh& mesh) {
  std::vector<Triangle> out;
  for (const auto& t : mesh.triangles)
    out.push_back({{mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]]}});
  return out;
}

// The same triangles in any order, each starting at any corner (Draco
// reorders both), orientation kept.
inline std::vector<FlatTriangle> canonical(const std::vector<Triangle>& triangles) {
  std::vector<FlatTriangle> out;
  for (const Triangle& t : triangles) {
    FlatTriangle best = flat(t);
    for (int r = 1; r < 3; ++r)
      best = std::min(best, flat(Triangle{{t.v[r], t.v[(r + 1) % 3], t.v[(r + 2) % 3]}}));
    out.push_back(best);
  }
  std::sort(out.begin(), out.end());
  return out;
}

// Base64 (RFC 4648), for data URIs.
inline std::string base64(const std::string& bytes) {
  static const char* const digits =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (size_t i = 0; i < bytes.size(); i += 3) {
    uint32_t n = uint32_t(uint8_t(bytes[i])) << 16;
    if (i + 1 < bytes.size()) n |= uint32_t(uint8_t(bytes[i + 1])) << 8;
    if (i + 2 < bytes.size()) n |= uint32_t(uint8_t(bytes[i + 2]));
    out += digits[n >> 18 & 63];
    out += digits[n >> 12 & 63];
    out += i + 1 < bytes.size() ? digits[n >> 6 & 63] : '=';
    out += i + 2 < bytes.size() ? digits[n & 63] : '=';
  }
  return out;
}

inline std::string tempPrefix() { return "svodag-test-" + std::to_string(::getpid()) + "-"; }

inline std::string tempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / (tempPrefix() + name)).string();
}

// Removes this process's test files when the test binary exits.
struct TempFileSweeper {
  ~TempFileSweeper() {
    std::error_code ec;
    const std::string prefix = tempPrefix();
    std::vector<std::filesystem::path> mine;
    for (const auto& entry :
         std::filesystem::directory_iterator(std::filesystem::temp_directory_path(ec), ec))
      if (entry.path().filename().string().starts_with(prefix)) mine.push_back(entry.path());
    for (const auto& path : mine) std::filesystem::remove_all(path, ec);
  }
};
inline TempFileSweeper tempFileSweeper;

inline std::string writeFile(const std::string& name, const std::string& bytes) {
  const std::string path = tempPath(name);
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

// Every triangle of the stream, read `batch` at a time.
inline std::vector<Triangle> streamAll(const std::string& path, const ReadOptions& options = {},
                                       uint64_t* skipped = nullptr, size_t batch = 4) {
  auto stream = openTriangleStream(path, options);
  std::vector<Triangle> all, part;
  while (stream->next(part, batch) > 0) all.insert(all.end(), part.begin(), part.end());
  if (skipped) *skipped = stream->skippedTriangles();
  return all;
}

// The message of the error that streaming the file throws, "" if none.
inline std::string streamError(const std::string& path, const ReadOptions& options = {}) {
  try {
    streamAll(path, options);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// The warnings of a stream read to its end.
inline std::vector<std::string> streamWarnings(const std::string& path) {
  auto stream = openTriangleStream(path);
  std::vector<Triangle> part;
  while (stream->next(part, 64) > 0) {
  }
  return stream->warnings();
}

// `text` with every "\n" replaced by `lineEnd`.
inline std::string withLineEnds(std::string text, const std::string& lineEnd) {
  std::string out;
  for (char c : text) out += c == '\n' ? lineEnd : std::string(1, c);
  return out;
}

inline std::string readMeshError(const std::string& path) {
  try {
    readMesh(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Little- or big-endian binary records.
class Bytes {
 public:
  explicit Bytes(bool bigEndian = false) : big_(bigEndian) {}
  template <typename T>
  Bytes& put(T value) {
    char raw[sizeof(T)];
    std::memcpy(raw, &value, sizeof(T));
    if (big_ != (std::endian::native == std::endian::big)) std::reverse(raw, raw + sizeof(T));
    bytes_.append(raw, sizeof(T));
    return *this;
  }
  Bytes& text(const std::string& s) {
    bytes_ += s;
    return *this;
  }
  const std::string& str() const { return bytes_; }

 private:
  bool big_;
  std::string bytes_;
};

}  // namespace svodag::test
