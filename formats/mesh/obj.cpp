// Wavefront OBJ: "v x y z" vertices and "f" polygons, whose corners may be
// written v, v/vt, v//vn or v/vt/vn with 1-based or negative (counted back
// from the latest vertex) indices. Everything else - texture coordinates,
// normals, groups, materials, smoothing - plays no part in the shape and is
// skipped. A face may only use the vertices before it, so one pass suffices.
#include <string_view>

#include "formats/mesh/indexed_mesh.h"
#include "formats/mesh/mapped_file.h"
#include "formats/mesh/readers.h"
#include "formats/mesh/text_scan.h"

namespace svodag {

namespace {

class ObjParser final : public IndexedMeshParser {
 public:
  explicit ObjParser(const MeshSource& source)
      : IndexedMeshParser(Indexing::FromOneOrBack),
        path_(source.path),
        file_(source),
        lines_(path_, text::textStart(path_, file_.begin(), file_.end()), file_.end(),
               /*joinContinuations=*/true) {}

  std::string place() const override {
    return where() + (lastWasFace_ ? ": face " + std::to_string(faceIndex_ - 1)
                                   : ": vertex " + std::to_string(vertexIndex_ - 1));
  }

  Item next(Point3& vertex, std::vector<int64_t>& polygon) override {
    file_.consumedUpTo(lines_.position());
    std::string_view line;
    while (lines_.next(line)) {
      const char* end = line.data() + line.size();
      const char* p = line.data();
      const std::string_view keyword = text::nextWord(p, end);
      if (keyword == "v") {
        readVertex(p, end, vertex);
        ++vertexIndex_;
        lastWasFace_ = false;
        return Item::Vertex;
      }
      if (keyword == "f" || keyword == "fo") {
        readFace(p, end, polygon);
        ++faceIndex_;
        lastWasFace_ = true;
        return Item::Polygon;
      }
    }
    file_.throwIfChanged();  // grown or rewritten while read: what was read is not the file
    return Item::End;
  }

 private:
  std::string where() const { return path_ + ":" + std::to_string(lines_.lineNumber()); }
  [[noreturn]] void fail(const std::string& fault) const {
    throwInputError(where() + ": " + fault);
  }

  void readVertex(const char* p, const char* end, Point3& vertex) {
    for (double& c : vertex) {
      p = text::skipBlanks(p, end);
      if (!text::parseDouble(p, end, c)) fail("expected 3 numbers");
    }
  }

  void readFace(const char* p, const char* end, std::vector<int64_t>& polygon) {
    polygon.clear();
    for (p = text::skipBlanks(p, end); p < end && *p != '#'; p = text::skipBlanks(p, end)) {
      const char* corner = p;
      int64_t index = 0;
      // Only the position index, before any '/', matters here.
      if (!text::parseInt(p, end, index) || (p < end && *p != '/' && !text::isSpace(*p)))
        fail("face " + std::to_string(faceIndex_) + ": " + text::quoteWord(corner, end) +
             " is not a vertex index");
      polygon.push_back(index);
      p = text::wordEnd(p, end);
    }
  }

  std::string path_;
  MappedFile file_;
  text::LineReader lines_;
  uint64_t vertexIndex_ = 0, faceIndex_ = 0;  // of the next one
  bool lastWasFace_ = false;
};

}  // namespace

std::unique_ptr<TriangleStream> openObjStream(const MeshSource& source,
                                              const ReadOptions& options) {
  return makeIndexedTriangleStream(source.path, std::make_unique<ObjParser>(source), options);
}

TriangleMesh readObj(const std::string& path, std::vector<std::string>* warnings) {
  ObjParser parser(MeshSource{path, std::nullopt});
  return collectIndexedMesh(parser, path, warnings);
}

}  // namespace svodag
