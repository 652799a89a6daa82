#include "formats/mesh/indexed_mesh.h"

#include <limits>
#include <sstream>

#include "formats/mesh/polygon.h"
#include "formats/mesh/readers.h"
#include "formats/mesh/vertex_store.h"

namespace svodag {

namespace {

// A resolved index that names no vertex (under skipBad), and a strip's restart.
constexpr int64_t kBad = -1;
constexpr int64_t kRestart = -2;

// The 0-based vertex that a written index names among `count`, or kBad.
int64_t resolveIndex(IndexedMeshParser::Indexing indexing, int64_t written, uint64_t count) {
  int64_t index = written;
  if (indexing == IndexedMeshParser::Indexing::FromOneOrBack)
    index = written > 0 ? written - 1 : written < 0 ? static_cast<int64_t>(count) + written : -1;
  return index >= 0 && static_cast<uint64_t>(index) < count ? index : kBad;
}

[[noreturn]] void rejectIndex(const IndexedMeshParser& parser, int64_t written, uint64_t count) {
  throwInputError(parser.place() + ": vertex index " + std::to_string(written) + " out of range (" +
                  std::to_string(count) + " vertices)");
}

// Resolves the written indices of the polygon next() returned. A bad index is
// an error, or under skipBad becomes kBad so that the triangles using it are
// dropped. False when the polygon has too few vertices to make any triangle
// (only under skipBad).
bool resolvePolygon(const IndexedMeshParser& parser, const std::vector<int64_t>& written,
                    uint64_t count, bool skipBad, std::vector<int64_t>& resolved) {
  if (written.size() < 3) {
    if (skipBad) return false;
    throwInputError(parser.place() + ": " + std::to_string(written.size()) +
                    " vertices, a face needs 3");
  }
  resolved.resize(written.size());
  for (size_t k = 0; k < written.size(); ++k) {
    resolved[k] = resolveIndex(parser.indexing(), written[k], count);
    if (resolved[k] == kBad && !skipBad) rejectIndex(parser, written[k], count);
  }
  return true;
}

// The same for a strip, whose -1 entries are restarts.
void resolveStrip(const IndexedMeshParser& parser, const std::vector<int64_t>& written,
                  uint64_t count, bool skipBad, std::vector<int64_t>& resolved) {
  resolved.resize(written.size());
  for (size_t k = 0; k < written.size(); ++k) {
    resolved[k] = written[k] == -1 ? kRestart : resolveIndex(parser.indexing(), written[k], count);
    if (resolved[k] == kBad && !skipBad) rejectIndex(parser, written[k], count);
  }
}

[[noreturn]] void rejectVertex(const IndexedMeshParser& parser) {
  throwInputError(parser.place() + ": NaN or infinite coordinate");
}

// The triangles of the face the parser returned last, handed out one at a
// time so that a huge polygon or strip is never copied: the fan of a polygon
// that the fan covers, the ears of one it does not, or a strip's triangles.
// Counts the polygons it doubts, for one warning each kind per file.
class FaceTriangles {
 public:
  // `resolved` must stay as it is until next() returns false.
  void startPolygon(const IndexedMeshParser& parser, const std::vector<int64_t>& resolved,
                    const std::function<const Point3&(uint64_t)>& vertexAt) {
    resolved_ = &resolved;
    strip_ = false;
    next_ = 0;
    split_.fan = true;
    split_.triangles.clear();
    for (int64_t index : resolved)
      if (index == kBad) return;  // under skipBad: the fan, less the triangles of the bad index
    triangulatePolygon(
        resolved.size(),
        [&](uint64_t k) -> const Point3& { return vertexAt(static_cast<uint64_t>(resolved[k])); },
        split_);
    if (split_.tooLarge)
      throwInputError(parser.place() + ": a concave polygon of " + std::to_string(resolved.size()) +
                      " vertices, too large to triangulate (at most " +
                      std::to_string(kMaxEarClipCorners) + " vertices, and " +
                      std::to_string(kMaxEarClipWork) + " steps)");
    nonPlanar_.note(split_.nonPlanar, parser);
    selfIntersecting_.note(split_.selfIntersecting, parser);
  }

  void startStrip(const std::vector<int64_t>& resolved) {
    resolved_ = &resolved;
    strip_ = true;
    next_ = runStart_ = 0;
  }

  void clear() { resolved_ = nullptr; }

  // The next triangle's vertex indices (kBad where an index was bad); false
  // when the face has no more.
  bool next(std::array<int64_t, 3>& t) {
    if (!resolved_) return false;
    const std::vector<int64_t>& r = *resolved_;
    if (strip_) return nextOfStrip(r, t);
    if (!split_.fan) {
      if (next_ >= split_.triangles.size()) return false;
      const auto& c = split_.triangles[next_++];
      t = {r[c[0]], r[c[1]], r[c[2]]};
      return true;
    }
    if (next_ == 0) next_ = 1;
    if (next_ + 1 >= r.size()) return false;
    t = {r[0], r[next_], r[next_ + 1]};
    ++next_;
    return true;
  }

  void addWarnings(const std::string& path, std::vector<std::string>& out) const {
    std::ostringstream tolerance;
    tolerance << kNonPlanarTolerance;
    nonPlanar_.report(path,
                      "not planar (a corner is off their plane by more than " + tolerance.str() +
                          " of their size): each is split as its fan or its ears, which is a guess "
                          "at the surface",
                      out);
    selfIntersecting_.report(
        path, "self-intersecting outlines: triangulated anyway, and may cover area outside them",
        out);
  }

 private:
  // Triangles (k, k+1, k+2) of each run between restarts, every other one
  // turned; those with a repeated vertex (the joins of strips) have no area.
  bool nextOfStrip(const std::vector<int64_t>& r, std::array<int64_t, 3>& t) {
    while (next_ + 2 < r.size()) {
      const size_t k = next_++;
      if (r[k] == kRestart || r[k + 1] == kRestart || r[k + 2] == kRestart) {
        if (r[k] == kRestart) runStart_ = k + 1;
        continue;
      }
      t = (k - runStart_) % 2 == 0 ? std::array<int64_t, 3>{r[k], r[k + 1], r[k + 2]}
                                   : std::array<int64_t, 3>{r[k + 1], r[k], r[k + 2]};
      if (t[0] >= 0 && (t[0] == t[1] || t[1] == t[2] || t[0] == t[2])) continue;
      return true;
    }
    return false;
  }

  struct Doubt {
    uint64_t count = 0;
    std::string first;
    void note(bool doubted, const IndexedMeshParser& parser) {
      if (doubted && count++ == 0) first = parser.place();
    }
    void report(const std::string& path, const std::string& what,
                std::vector<std::string>& out) const {
      if (count > 0)
        out.push_back(path + ": " + std::to_string(count) +
                      (count == 1 ? " polygon is " : " polygons are ") + what +
                      " (the first: " + first + ")");
    }
  };

  const std::vector<int64_t>* resolved_ = nullptr;
  bool strip_ = false;
  size_t next_ = 0;
  size_t runStart_ = 0;
  PolygonTriangulation split_;
  Doubt nonPlanar_, selfIntersecting_;
};

class IndexedTriangleStream final : public TriangleStream {
 public:
  IndexedTriangleStream(const std::string& path, std::unique_ptr<IndexedMeshParser> parser,
                        const ReadOptions& options)
      : TriangleStream(path),
        parser_(std::move(parser)),
        skipBad_(options.skipBad),
        vertices_(options.vertexMemoryBudget, options.temporaryDirectory) {
    vertices_.reserve(parser_->vertexCountHint());
  }

  size_t next(std::vector<Triangle>& out, size_t max) override {
    out.clear();
    Point3 vertex;
    std::array<int64_t, 3> t;
    const auto vertexAt = [this](uint64_t i) -> const Point3& { return vertices_[i]; };
    while (out.size() < max) {
      if (face_.next(t)) {
        emit(out, t);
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
          if (resolvePolygon(*parser_, written_, vertices_.size(), skipBad_, resolved_)) {
            face_.startPolygon(*parser_, resolved_, vertexAt);
          } else {
            face_.clear();
            ++skipped_;
          }
          break;
        case IndexedMeshParser::Item::Strip:
          resolveStrip(*parser_, written_, vertices_.size(), skipBad_, resolved_);
          face_.startStrip(resolved_);
          break;
        case IndexedMeshParser::Item::End:
          ended_ = true;
          face_.clear();
          break;
      }
    }
    return out.size();
  }

  uint64_t skippedTriangles() const override { return skipped_; }

  std::vector<std::string> warnings() const override {
    std::vector<std::string> all = parser_->warnings();
    face_.addWarnings(path(), all);
    return all;
  }

 private:
  void emit(std::vector<Triangle>& out, const std::array<int64_t, 3>& t) {
    if (t[0] < 0 || t[1] < 0 || t[2] < 0) {
      ++skipped_;
      return;
    }
    const Triangle triangle{{vertices_[static_cast<uint64_t>(t[0])],
                             vertices_[static_cast<uint64_t>(t[1])],
                             vertices_[static_cast<uint64_t>(t[2])]}};
    if (skipBad_ && !isFinite(triangle)) {
      ++skipped_;
      return;
    }
    out.push_back(triangle);
  }

  std::unique_ptr<IndexedMeshParser> parser_;
  bool skipBad_;
  VertexStore vertices_;
  std::vector<int64_t> written_;
  std::vector<int64_t> resolved_;  // the face being split, across calls
  FaceTriangles face_;
  bool ended_ = false;
  uint64_t skipped_ = 0;
};

}  // namespace

std::unique_ptr<TriangleStream> makeIndexedTriangleStream(const std::string& path,
                                                          std::unique_ptr<IndexedMeshParser> parser,
                                                          const ReadOptions& options) {
  return std::make_unique<IndexedTriangleStream>(path, std::move(parser), options);
}

TriangleMesh collectIndexedMesh(IndexedMeshParser& parser, const std::string& path,
                                std::vector<std::string>* warnings) {
  TriangleMesh mesh;
  mesh.vertices.reserve(parser.vertexCountHint());
  Point3 vertex;
  std::vector<int64_t> written, resolved;
  FaceTriangles face;
  const auto vertexAt = [&](uint64_t i) -> const Point3& { return mesh.vertices[i]; };
  for (;;) {
    switch (parser.next(vertex, written)) {
      case IndexedMeshParser::Item::Vertex:
        if (!isFinite(vertex)) rejectVertex(parser);
        if (mesh.vertices.size() == std::numeric_limits<uint32_t>::max())
          throwInputError(parser.place() +
                          ": more than 2^32 - 1 vertices (an indexed mesh has 32-bit indices)");
        mesh.vertices.push_back(vertex);
        continue;
      case IndexedMeshParser::Item::Polygon:
        resolvePolygon(parser, written, mesh.vertices.size(), false, resolved);
        face.startPolygon(parser, resolved, vertexAt);
        break;
      case IndexedMeshParser::Item::Strip:
        resolveStrip(parser, written, mesh.vertices.size(), false, resolved);
        face.startStrip(resolved);
        break;
      case IndexedMeshParser::Item::End:
        if (warnings) {
          warnings->insert(warnings->end(), parser.warnings().begin(), parser.warnings().end());
          face.addWarnings(path, *warnings);
        }
        return mesh;
    }
    for (std::array<int64_t, 3> t; face.next(t);)
      mesh.triangles.push_back(
          {static_cast<uint32_t>(t[0]), static_cast<uint32_t>(t[1]), static_cast<uint32_t>(t[2])});
  }
}

}  // namespace svodag
