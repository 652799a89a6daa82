// Draco (.drc) through libdraco. Draco decodes a whole buffer at once, so
// unlike the other readers this one holds the decoded mesh in memory; .drc
// files are compressed ~10x or more, which keeps that acceptable.
#include <algorithm>

#include <draco/compression/decode.h>
#include <draco/mesh/mesh.h>

#include "formats/mesh/mapped_file.h"
#include "formats/mesh/readers.h"

namespace svodag {

namespace {

struct DecodedDraco {
  std::unique_ptr<draco::Mesh> mesh;
  const draco::PointAttribute* positions = nullptr;
};

DecodedDraco decodeDraco(const MeshSource& source) {
  const std::string& path = source.path;
  const MappedFile file(source);
  draco::DecoderBuffer buffer;
  buffer.Init(file.begin(), file.size());
  const auto type = draco::Decoder::GetEncodedGeometryType(&buffer);
  if (!type.ok()) throwInputError(path + ": not a Draco file: " + type.status().error_msg_string());
  if (type.value() == draco::POINT_CLOUD)
    throwInputError(path + ": a Draco point cloud, not a mesh");
  if (type.value() != draco::TRIANGULAR_MESH)
    throwInputError(path + ": not a Draco mesh (unknown geometry type)");
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
  file.throwIfChanged();  // decoded from zero pages: not the file's content
  if (!decoded.ok())
    throwInputError(path +
                    ": cannot decode the Draco mesh: " + decoded.status().error_msg_string());
  DecodedDraco result;
  result.mesh = std::move(decoded).value();
  result.positions = result.mesh->GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (result.positions == nullptr)
    throwInputError(path + ": the Draco mesh has no position attribute");
  return result;
}

enum class PointFault { None, Unreadable, NotFinite };

// A point's position; 2-component positions get z = 0.
PointFault positionOf(const DecodedDraco& d, uint32_t point, Point3& p) {
  p = {0, 0, 0};
  // False for a data type libdraco cannot convert, or a value past the end of
  // the attribute's buffer.
  if (!d.positions->ConvertValue<double>(d.positions->mapped_index(draco::PointIndex(point)), 3,
                                         p.data()))
    return PointFault::Unreadable;
  return isFinite(p) ? PointFault::None : PointFault::NotFinite;
}

[[noreturn]] void badPoint(const std::string& path, uint32_t point, PointFault fault) {
  throwInputError(path + ": vertex " + std::to_string(point) + ": " +
                  (fault == PointFault::Unreadable ? "its position cannot be read (the position "
                                                     "attribute has no such value, or a data type "
                                                     "that does not convert to numbers)"
                                                   : "NaN or infinite coordinate"));
}

[[noreturn]] void badIndex(const std::string& path, uint32_t face, uint32_t point,
                           uint32_t points) {
  throwInputError(path + ": face " + std::to_string(face) + ": vertex index " +
                  std::to_string(point) + " out of range (" + std::to_string(points) +
                  " vertices)");
}

class DracoTriangleStream final : public TriangleStream {
 public:
  DracoTriangleStream(const MeshSource& source, const ReadOptions& options)
      : TriangleStream(source.path), decoded_(decodeDraco(source)), skipBad_(options.skipBad) {
    // A colour attribute (docs/colour.md): sRGB, as the PLY it was encoded from.
    if (options.colour)
      colours_ = decoded_.mesh->GetNamedAttribute(draco::GeometryAttribute::COLOR);
    // The same rule as the other readers: without skipBad a bad vertex is an
    // error even when no triangle uses it.
    Point3 p;
    if (!skipBad_)
      for (uint32_t i = 0; i < decoded_.mesh->num_points(); ++i)
        if (const PointFault fault = positionOf(decoded_, i, p); fault != PointFault::None)
          badPoint(this->path(), i, fault);
  }

  size_t next(std::vector<Triangle>& out, size_t max) override {
    out.clear();
    colour_.clear();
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
        } else if (const PointFault fault = positionOf(decoded_, point, t.v[k]);
                   fault != PointFault::None) {
          if (!skipBad_) badPoint(path(), point, fault);
          good = false;
        }
      }
      if (good) {
        out.push_back(t);
        if (colours_) colour_.push_back(colourOf(corners));
      } else {
        ++skipped_;
      }
      ++face_;
    }
    return out.size();
  }

  uint64_t skippedTriangles() const override { return skipped_; }
  const std::vector<SurfaceColour>* colours() const override {
    return colours_ ? &colour_ : nullptr;
  }

 private:
  SurfaceColour colourOf(const draco::Mesh::Face& corners) const {
    SurfaceColour s;
    s.coloured = true;
    for (int k = 0; k < 3; ++k) {
      float rgb[3] = {1, 1, 1};
      const int8_t read = int8_t(std::min<int>(3, colours_->num_components()));
      const auto vertex = [&] { return path() + ": vertex " + std::to_string(corners[k].value()); };
      if (!colours_->ConvertValue<float>(colours_->mapped_index(corners[k]), read, rgb) ||
          !std::isfinite(rgb[0]) || !std::isfinite(rgb[1]) || !std::isfinite(rgb[2]))
        throwInputError(vertex() + ": its colour cannot be read");
      // Integer colours convert normalized to [0, 1]; a float one past it (0..255 written as
      // floats) would be clamped to a wrong colour: refused, as PLY's and glTF's are.
      for (int c = 0; c < 3; ++c) {
        if (!isColourFraction(rgb[c]))
          throwColourOutside(vertex() + ": COLOR component " + std::to_string(c), rgb[c]);
        s.corner[size_t(k)][size_t(c)] = srgbToLinear(rgb[c]);
      }
    }
    return s;
  }

  DecodedDraco decoded_;
  const draco::PointAttribute* colours_ = nullptr;
  std::vector<SurfaceColour> colour_;  // of the last batch
  bool skipBad_;
  uint32_t face_ = 0;
  uint64_t skipped_ = 0;
};

}  // namespace

std::unique_ptr<TriangleStream> openDracoStream(const MeshSource& source,
                                                const ReadOptions& options) {
  return std::make_unique<DracoTriangleStream>(source, options);
}

TriangleMesh readDraco(const std::string& path) {
  const DecodedDraco decoded = decodeDraco(MeshSource{path, std::nullopt});
  TriangleMesh mesh;
  const uint32_t points = decoded.mesh->num_points();
  mesh.vertices.resize(points);
  for (uint32_t i = 0; i < points; ++i)
    if (const PointFault fault = positionOf(decoded, i, mesh.vertices[i]);
        fault != PointFault::None)
      badPoint(path, i, fault);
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
