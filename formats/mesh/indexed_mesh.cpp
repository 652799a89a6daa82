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

  // The next triangle's vertex indices (kBad where an index was bad) and
  // which of the face's corners they are; false when the face has no more.
  bool next(std::array<int64_t, 3>& t, std::array<size_t, 3>& corners) {
    if (!resolved_) return false;
    const std::vector<int64_t>& r = *resolved_;
    if (strip_) {
      if (!nextOfStrip(r, corners)) return false;
    } else if (!split_.fan) {
      if (next_ >= split_.triangles.size()) return false;
      const auto& c = split_.triangles[next_++];
      corners = {c[0], c[1], c[2]};
    } else {
      if (next_ == 0) next_ = 1;
      if (next_ + 1 >= r.size()) return false;
      corners = {0, next_, next_ + 1};
      ++next_;
    }
    t = {r[corners[0]], r[corners[1]], r[corners[2]]};
    return true;
  }
  bool next(std::array<int64_t, 3>& t) {
    std::array<size_t, 3> corners;
    return next(t, corners);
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
  bool nextOfStrip(const std::vector<int64_t>& r, std::array<size_t, 3>& c) {
    while (next_ + 2 < r.size()) {
      const size_t k = next_++;
      if (r[k] == kRestart || r[k + 1] == kRestart || r[k + 2] == kRestart) {
        if (r[k] == kRestart) runStart_ = k + 1;
        continue;
      }
      c = (k - runStart_) % 2 == 0 ? std::array<size_t, 3>{k, k + 1, k + 2}
                                   : std::array<size_t, 3>{k + 1, k, k + 2};
      const int64_t t0 = r[c[0]], t1 = r[c[1]], t2 = r[c[2]];
      if (t0 >= 0 && (t0 == t1 || t1 == t2 || t0 == t2)) continue;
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
        colour_(options.colour && parser_->readsColour()),
        vertices_(options.vertexMemoryBudget, options.temporaryDirectory) {
    vertices_.reserve(parser_->vertexCountHint());
  }

  size_t next(std::vector<Triangle>& out, size_t max) override {
    out.clear();
    colours_.clear();
    Point3 vertex;
    std::array<int64_t, 3> t;
    std::array<size_t, 3> corners;
    const auto vertexAt = [this](uint64_t i) -> const Point3& { return vertices_[i]; };
    while (out.size() < max) {
      if (face_.next(t, corners)) {
        emit(out, t, corners);
        continue;
      }
      if (ended_) break;
      switch (parser_->next(vertex, written_)) {
        case IndexedMeshParser::Item::Vertex:
          // Under skipBad a NaN vertex is kept, and the triangles using it dropped.
          if (!skipBad_ && !isFinite(vertex)) rejectVertex(*parser_);
          vertices_.push(vertex);
          if (LinearRgb c; colour_ && parser_->vertexColour(c)) vertexColours_.push_back(c);
          break;
        case IndexedMeshParser::Item::Polygon:
          if (colour_) parser_->polygonSurface(surface_);
          surfaceUsed_ = false;
          if (resolvePolygon(*parser_, written_, vertices_.size(), skipBad_, resolved_)) {
            face_.startPolygon(*parser_, resolved_, vertexAt);
          } else {
            face_.clear();
            ++skipped_;
          }
          break;
        case IndexedMeshParser::Item::Strip:
          if (colour_) parser_->polygonSurface(surface_);
          surfaceUsed_ = false;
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
  const std::vector<SurfaceColour>* colours() const override {
    return colour_ ? &colours_ : nullptr;
  }
  std::vector<TextureRef> textures() const override { return parser_->textures(); }
  std::vector<std::string> filesRead() const override { return parser_->filesRead(); }

  std::vector<std::string> warnings() const override {
    std::vector<std::string> all = parser_->warnings();
    face_.addWarnings(path(), all);
    return all;
  }

 private:
  void emit(std::vector<Triangle>& out, const std::array<int64_t, 3>& t,
            const std::array<size_t, 3>& corners) {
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
    if (colour_ && !surfaceUsed_) parser_->surfaceUsed(surface_);
    surfaceUsed_ = true;
    out.push_back(triangle);
    if (colour_) colours_.push_back(surfaceOf(t, corners));
  }

  // A face's own colour, else its vertices' (PLY's per-face colour wins).
  SurfaceColour surfaceOf(const std::array<int64_t, 3>& t,
                          const std::array<size_t, 3>& corners) const {
    SurfaceColour s;
    if (surface_.coloured) {
      s.coloured = true;
      s.corner = {surface_.colour, surface_.colour, surface_.colour};
      s.texture = surface_.texture;
      if (s.texture >= 0)
        for (int k = 0; k < 3; ++k) s.uv[size_t(k)] = surface_.uv[corners[size_t(k)]];
    } else if (!vertexColours_.empty()) {
      s.coloured = true;
      for (int k = 0; k < 3; ++k)
        s.corner[size_t(k)] = vertexColours_[static_cast<uint64_t>(t[size_t(k)])];
    }
    return s;
  }

  std::unique_ptr<IndexedMeshParser> parser_;
  bool skipBad_;
  bool colour_;
  std::vector<LinearRgb> vertexColours_;       // one per vertex, when vertices have colour
  IndexedMeshParser::PolygonSurface surface_;  // of the face being split
  bool surfaceUsed_ = false;                   // a triangle of that face has been read
  std::vector<SurfaceColour> colours_;         // of the last batch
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
