// Draco (.drc) through libdraco. Draco decodes a whole buffer at once, so
// unlike the other readers this one holds the decoded mesh in memory; .drc
// files are compressed ~10x or more, which keeps that acceptable.
#include <draco/compression/decode.h>
#include <draco/mesh/mesh.h>

#include <cmath>

#include "formats/mesh/mapped_file.h"
#include "formats/mesh/readers.h"

namespace svodag {

namespace {

struct DecodedDraco {
  std::unique_ptr<draco::Mesh> mesh;
  const draco::PointAttribute* positions = nullptr;
};

DecodedDraco decodeDraco(const std::string& path) {
  const MappedFile file(path);
  draco::DecoderBuffer buffer;
  buffer.Init(file.begin(), file.size());
  const auto type = draco::Decoder::GetEncodedGeometryType(&buffer);
  if (!type.ok()) throwInputError(path + ": not a Draco file: " + type.status().error_msg_string());
  if (type.value() == draco::POINT_CLOUD) throwInputError(path + ": a Draco point cloud, not a mesh");
  if (type.value() != draco::TRIANGULAR_MESH) throwInputError(path + ": not a Draco mesh (unknown geometry type)");
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
  if (!decoded.ok()) throwInputError(path + ": cannot decode the Draco mesh: " + decoded.status().error_msg_string());
  DecodedDraco result;
  result.mesh = std::move(decoded).value();
  result.positions = result.mesh->GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (result.positions == nullptr) throwInputError(path + ": the Draco mesh has no position attribute");
  return result;
}

// A point's position; 2-component positions get z = 0.
bool positionOf(const DecodedDraco& d, uint32_t point, Point3& p) {
  p = {0, 0, 0};
  if (!d.positions->ConvertValue<double>(d.positions->mapped_index(draco::PointIndex(point)), 3, p.data())) return false;
  return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
}

[[noreturn]] void badPoint(const std::string& path, uint32_t point) {
  throwInputError(path + ": vertex " + std::to_string(point) + ": NaN or infinite coordinate");
}

[[noreturn]] void badIndex(const std::string& path, uint32_t face, uint32_t point, uint32_t points) {
  throwInputError(path + ": face " + std::to_string(face) + ": vertex index " + std::to_string(point) + " out of range (" +
                  std::to_string(points) + " vertices)");
}

class DracoTriangleStream final : public TriangleStream {
 public:
  DracoTriangleStream(const std::string& path, const ReadOptions& options)
      : TriangleStream(path), decoded_(decodeDraco(path)), skipBad_(options.skipBad) {
    // The same rule as the other readers: without skipBad a bad vertex is an
    // error even when no triangle uses it.
    Point3 p;
    if (!skipBad_)
      for (uint32_t i = 0; i < decoded_.mesh->num_points(); ++i)
        if (!positionOf(decoded_, i, p)) badPoint(this->path(), i);
  }

  size_t next(std::vector<Triangle>& out, size_t max) override {
    out.clear();
    const uint32_t faces = decoded_.mesh->num_faces();
    const uint32_t points = decoded_.mesh->num_points();
    while (out.size() < max && face_ < faces) {
      const auto& corners = decoded_.mesh->face(draco::FaceIndex(face_));
      Triangle t;
      bool good = true;
      for (int k = 0; k < 3 && good; ++k) {
        const uint32_t point = corners[k].value();
        if (point >= points) {
          if (!skipBad_) badIndex(path(), face_, point, points);
          good = false;
        } else if (!positionOf(decoded_, point, t.v[k])) {
          if (!skipBad_) badPoint(path(), point);
          good = false;
        }
      }
      ++face_;
      if (good) out.push_back(t);
      else ++skipped_;
    }
    return out.size();
  }

  uint64_t skippedTriangles() const override { return skipped_; }

 private:
  DecodedDraco decoded_;
  bool skipBad_;
  uint32_t face_ = 0;
  uint64_t skipped_ = 0;
};

}  // namespace

std::unique_ptr<TriangleStream> openDracoStream(const std::string& path, const ReadOptions& options) {
  return std::make_unique<DracoTriangleStream>(path, options);
}

TriangleMesh readDraco(const std::string& path) {
  const DecodedDraco decoded = decodeDraco(path);
  TriangleMesh mesh;
  const uint32_t points = decoded.mesh->num_points();
  mesh.vertices.resize(points);
  for (uint32_t i = 0; i < points; ++i)
    if (!positionOf(decoded, i, mesh.vertices[i])) badPoint(path, i);
  mesh.triangles.reserve(decoded.mesh->num_faces());
  for (uint32_t f = 0; f < decoded.mesh->num_faces(); ++f) {
    const auto& corners = decoded.mesh->face(draco::FaceIndex(f));
    std::array<uint32_t, 3> t{};
    for (int k = 0; k < 3; ++k) {
      t[k] = corners[k].value();
      if (t[k] >= points) badIndex(path, f, t[k], points);
    }
    mesh.triangles.push_back(t);
  }
  return mesh;
}

}  // namespace svodag
