#include "formats/mesh/mesh.h"

// readMesh() on top of the per-format readers, and the mesh utilities.
#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/error.h"
#include "formats/file_io.h"
#include "formats/mesh/readers.h"

namespace svodag {

TriangleMesh readMesh(const std::string& path, std::vector<std::string>* warnings) {
  switch (meshFormatOf(path)) {
    case MeshFormat::Ply:
      return readPly(path, warnings);
    case MeshFormat::Obj:
      return readObj(path, warnings);
    case MeshFormat::Stl:
      return readStl(path, warnings);
    case MeshFormat::Off:
      return readOff(path, warnings);
    case MeshFormat::Draco:
      return readDraco(path);
    case MeshFormat::Gltf: {
      // Three vertices of its own per triangle, as STL's.
      auto stream = openTriangleStream(path);
      TriangleMesh mesh;
      std::vector<Triangle> batch;
      while (stream->next(batch, 4096) > 0)
        for (const Triangle& t : batch) {
          const auto first = uint32_t(mesh.vertices.size());
          for (const Point3& p : t.v) mesh.vertices.push_back(p);
          mesh.triangles.push_back({first, first + 1, first + 2});
        }
      if (warnings)
        for (std::string& w : stream->warnings()) warnings->push_back(std::move(w));
      return mesh;
    }
  }
  throw Error(ErrorKind::Internal, path + ": no reader for this mesh format");
}

void writeBinaryPly(const TriangleMesh& mesh, const std::string& path) {
  AtomicFileWriter out(path);
  const std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex " +
      std::to_string(mesh.vertices.size()) +
      "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
      std::to_string(mesh.triangles.size()) +
      "\nproperty list uchar uint vertex_indices\nend_header\n";
  out.write(header.data(), header.size());
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Point3& v = mesh.vertices[i];
    const float f[3] = {float(v[0]), float(v[1]), float(v[2])};
    // A finite coordinate past float's range would be written as infinity, which no reader takes
    // back.
    for (int a = 0; a < 3; ++a)
      if (std::isinf(f[a]) && std::isfinite(v[a])) {
        std::ostringstream value;
        value << v[a];
        throw Error(
            ErrorKind::Input,
            path + ": vertex " + std::to_string(i) + ": coordinate " + value.str() +
                " is past the range of float32 (about 3.4e38), which binary PLY is written in");
      }
    out.write(f, sizeof f);
  }
  for (const auto& t : mesh.triangles) {
    const uint8_t n = 3;
    const uint32_t idx[3] = {t[0], t[1], t[2]};
    out.write(&n, 1);
    out.write(idx, sizeof idx);
  }
  out.commit();
}

Bounds meshBounds(const TriangleMesh& mesh, const std::string& name) {
  if (mesh.triangles.empty()) throw Error(ErrorKind::Input, name + ": the mesh has no triangles");
  Bounds b;
  b.min = b.max = mesh.vertices[mesh.triangles[0][0]];
  for (const auto& t : mesh.triangles)
    for (uint32_t i : t)
      for (int a = 0; a < 3; ++a) {
        b.min[a] = std::min(b.min[a], mesh.vertices[i][a]);
        b.max[a] = std::max(b.max[a], mesh.vertices[i][a]);
      }
  return b;
}

}  // namespace svodag
