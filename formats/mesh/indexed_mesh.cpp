#include "formats/mesh/indexed_mesh.h"

#include <limits>

#include "formats/mesh/readers.h"
#include "formats/mesh/vertex_store.h"

namespace svodag {

namespace {

// The 0-based vertex that a written index names among `count`, or -1.
int64_t resolveIndex(IndexedMeshParser::Indexing indexing, int64_t written, uint64_t count) {
  int64_t index = written;
  if (indexing == IndexedMeshParser::Indexing::FromOneOrBack)
    index = written > 0 ? written - 1 : written < 0 ? static_cast<int64_t>(count) + written : -1;
  return index >= 0 && static_cast<uint64_t>(index) < count ? index : -1;
}

// Resolves the written indices of the polygon next() returned. A bad index is
// an error, or under skipBad becomes -1 so that the triangles using it are
// dropped. False when the polygon has too few vertices to make any triangle
// (only under skipBad).
bool resolvePolygon(const IndexedMeshParser& parser, const std::vector<int64_t>& written, uint64_t count,
                    bool skipBad, std::vector<int64_t>& resolved) {
  if (written.size() < 3) {
    if (skipBad) return false;
    throwInputError(parser.place() + ": " + std::to_string(written.size()) + " vertices, a face needs 3");
  }
  resolved.resize(written.size());
  for (size_t k = 0; k < written.size(); ++k) {
    resolved[k] = resolveIndex(parser.indexing(), written[k], count);
    if (resolved[k] < 0 && !skipBad)
      throwInputError(parser.place() + ": vertex index " + std::to_string(written[k]) + " out of range (" +
                      std::to_string(count) + " vertices)");
  }
  return true;
}

[[noreturn]] void rejectVertex(const IndexedMeshParser& parser) {
  throwInputError(parser.place() + ": NaN or infinite coordinate");
}

class IndexedTriangleStream final : public TriangleStream {
 public:
  IndexedTriangleStream(const std::string& path, std::unique_ptr<IndexedMeshParser> parser, const ReadOptions& options)
      : TriangleStream(path),
        parser_(std::move(parser)),
        skipBad_(options.skipBad),
        vertices_(options.vertexMemoryBudget, options.temporaryDirectory) {
    vertices_.reserve(parser_->vertexCountHint());
  }

  size_t next(std::vector<Triangle>& out, size_t max) override {
    out.clear();
    Point3 vertex;
    while (out.size() < max) {
      if (fanNext_ + 1 < resolved_.size()) {
        emit(out, resolved_[0], resolved_[fanNext_], resolved_[fanNext_ + 1]);
        ++fanNext_;
        continue;
      }
      if (ended_) break;
      switch (parser_->next(vertex, written_)) {
        case IndexedMeshParser::Item::Vertex:
          // Under skipBad a NaN vertex is kept, and the triangles using it dropped.
          if (!skipBad_ && !isFinite(vertex)) rejectVertex(*parser_);
          vertices_.push(vertex);
          break;
        case IndexedMeshParser::Item::Polygon:
          fanNext_ = 1;
          if (!resolvePolygon(*parser_, written_, vertices_.size(), skipBad_, resolved_)) {
            resolved_.clear();
            ++skipped_;
          }
          break;
        case IndexedMeshParser::Item::End:
          ended_ = true;
          resolved_.clear();
          break;
      }
    }
    return out.size();
  }

  uint64_t skippedTriangles() const override { return skipped_; }

 private:
  void emit(std::vector<Triangle>& out, int64_t a, int64_t b, int64_t c) {
    if (a < 0 || b < 0 || c < 0) {
      ++skipped_;
      return;
    }
    const Triangle t{{vertices_[static_cast<uint64_t>(a)], vertices_[static_cast<uint64_t>(b)],
                      vertices_[static_cast<uint64_t>(c)]}};
    if (skipBad_ && !isFinite(t)) {
      ++skipped_;
      return;
    }
    out.push_back(t);
  }

  std::unique_ptr<IndexedMeshParser> parser_;
  bool skipBad_;
  VertexStore vertices_;
  std::vector<int64_t> written_;
  std::vector<int64_t> resolved_;  // the polygon being fanned out, across calls
  size_t fanNext_ = 0;
  bool ended_ = false;
  uint64_t skipped_ = 0;
};

}  // namespace

std::unique_ptr<TriangleStream> makeIndexedTriangleStream(const std::string& path,
                                                          std::unique_ptr<IndexedMeshParser> parser,
                                                          const ReadOptions& options) {
  return std::make_unique<IndexedTriangleStream>(path, std::move(parser), options);
}

TriangleMesh collectIndexedMesh(IndexedMeshParser& parser) {
  TriangleMesh mesh;
  mesh.vertices.reserve(parser.vertexCountHint());
  Point3 vertex;
  std::vector<int64_t> written, resolved;
  for (;;) {
    switch (parser.next(vertex, written)) {
      case IndexedMeshParser::Item::Vertex:
        if (!isFinite(vertex)) rejectVertex(parser);
        if (mesh.vertices.size() == std::numeric_limits<uint32_t>::max())
          throwInputError(parser.place() + ": more than 2^32 - 1 vertices (an indexed mesh has 32-bit indices)");
        mesh.vertices.push_back(vertex);
        break;
      case IndexedMeshParser::Item::Polygon:
        resolvePolygon(parser, written, mesh.vertices.size(), false, resolved);
        for (size_t k = 1; k + 1 < resolved.size(); ++k)
          mesh.triangles.push_back({static_cast<uint32_t>(resolved[0]), static_cast<uint32_t>(resolved[k]),
                                    static_cast<uint32_t>(resolved[k + 1])});
        break;
      case IndexedMeshParser::Item::End:
        return mesh;
    }
  }
}

}  // namespace svodag
