#pragma once
// What PLY, OBJ and OFF share: a parser yields vertices and polygons (as
// indices into the vertices before them), and one place turns those into
// checked triangles (polygons split by triangulatePolygon, polygon.h) -
// either streamed through a VertexStore or collected into a TriangleMesh
// for readMesh().
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "formats/mesh/mesh.h"
#include "formats/mesh/triangle_stream.h"

namespace svodag {

class IndexedMeshParser {
 public:
  // A Strip is a PLY triangle strip: triangles (k, k+1, k+2) of its indices,
  // every other one turned to keep the winding, -1 starting a new strip.
  enum class Item { Vertex, Polygon, Strip, End };
  // How a polygon's written indices name vertices.
  enum class Indexing {
    FromZero,       // PLY, OFF
    FromOneOrBack,  // OBJ: 1 is the first vertex, -1 the latest one
  };

  virtual ~IndexedMeshParser() = default;

  // The next vertex or polygon in file order; the polygon's indices as written.
  // Throws Error(Input) on malformed input.
  virtual Item next(Point3& vertex, std::vector<int64_t>& polygon) = 0;
  // Where the item next() returned last is, to prefix a message:
  // "scan.ply: face 12", "model.obj:812: vertex 17".
  virtual std::string place() const = 0;
  // The vertex count when the file states it up front (0 when it does not).
  virtual uint64_t vertexCountHint() const { return 0; }

  // Colour (docs/colour.md); a parser that reads none keeps these defaults.
  // Whether the format can give colours at all (then the stream hands them out).
  virtual bool readsColour() const { return false; }
  // The colour of the vertex next() returned last, when vertices have one.
  virtual bool vertexColour(LinearRgb& colour) const { return false; }
  // The surface of the polygon next() returned last: `s.coloured` false when
  // it has none; with a texture, `uv` holds one entry per corner.
  struct PolygonSurface {
    bool coloured = false;
    LinearRgb colour{};  // a flat colour, or the texture's factor
    int32_t texture = -1;
    std::vector<std::array<float, 2>> uv;
  };
  virtual void polygonSurface(PolygonSurface& s) const {
    s.coloured = false, s.texture = -1, s.uv.clear();
  }
  // Called before the first triangle of that polygon is read (never for one
  // whose triangles are all dropped under skipBad): a parser may refuse the
  // surface (OBJ: its material's fault) or settle it (its texture listed).
  virtual void surfaceUsed(PolygonSurface&) {}
  virtual std::vector<TextureRef> textures() const { return {}; }
  virtual std::vector<std::string> filesRead() const { return {}; }  // TriangleStream's

  Indexing indexing() const { return indexing_; }
  // What the parser accepted but doubts, one message each ("scan.ply:3: ...").
  const std::vector<std::string>& warnings() const { return warnings_; }

 protected:
  explicit IndexedMeshParser(Indexing indexing) : indexing_(indexing) {}
  void warn(std::string message) { warnings_.push_back(std::move(message)); }

 private:
  Indexing indexing_;
  std::vector<std::string> warnings_;
};

std::unique_ptr<TriangleStream> makeIndexedTriangleStream(const std::string& path,
                                                          std::unique_ptr<IndexedMeshParser> parser,
                                                          const ReadOptions& options);

// The whole mesh, strictly (any bad vertex or polygon is an error); with
// `warnings`, the stream's warnings appended there.
TriangleMesh collectIndexedMesh(IndexedMeshParser& parser, const std::string& path,
                                std::vector<std::string>* warnings);

}  // namespace svodag
