#pragma once
// What PLY, OBJ and OFF share: a parser yields vertices and polygons (as
// indices into the vertices before them), and one place turns those into
// checked, fan-triangulated triangles - either streamed through a
// VertexStore or collected into a TriangleMesh for readMesh().
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "formats/mesh/mesh.h"
#include "formats/mesh/triangle_stream.h"

namespace svodag {

class IndexedMeshParser {
 public:
  enum class Item { Vertex, Polygon, End };
  // How a polygon's written indices name vertices.
  enum class Indexing {
    FromZero,        // PLY, OFF
    FromOneOrBack,   // OBJ: 1 is the first vertex, -1 the latest one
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

  Indexing indexing() const { return indexing_; }

 protected:
  explicit IndexedMeshParser(Indexing indexing) : indexing_(indexing) {}

 private:
  Indexing indexing_;
};

std::unique_ptr<TriangleStream> makeIndexedTriangleStream(const std::string& path,
                                                          std::unique_ptr<IndexedMeshParser> parser,
                                                          const ReadOptions& options);

// The whole mesh, strictly (any bad vertex or polygon is an error).
TriangleMesh collectIndexedMesh(IndexedMeshParser& parser);

}  // namespace svodag
