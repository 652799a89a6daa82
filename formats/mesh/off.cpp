// OFF (Object File Format), the text variant: "OFF", the vertex, face and
// edge counts, one vertex per line, one polygon per line; '#' comments.
// Colour and normal variants (COFF, NOFF, STOFF...) carry extra numbers on
// the same lines, which are ignored.
#include <algorithm>
#include <string_view>

#include "formats/mesh/indexed_mesh.h"
#include "formats/mesh/mapped_file.h"
#include "formats/mesh/readers.h"
#include "formats/mesh/text_scan.h"

namespace svodag {

namespace {

// "OFF" with the optional ST, C and N prefixes, in that order.
bool isOffMagic(std::string_view word) {
  if (word.starts_with("ST")) word.remove_prefix(2);
  if (word.starts_with("C")) word.remove_prefix(1);
  if (word.starts_with("N")) word.remove_prefix(1);
  return word == "OFF";
}

class OffParser final : public IndexedMeshParser {
 public:
  explicit OffParser(const MeshSource& source)
      : IndexedMeshParser(Indexing::FromZero),
        path_(source.path),
        file_(source),
        lines_(path_, text::textStart(path_, file_.begin(), file_.end()), file_.end()) {
    readHeader();
  }

  uint64_t vertexCountHint() const override {
    // A corrupt count must not size the store: a vertex line takes 6 bytes or more.
    return std::min(vertexCount_, file_.size() / 6);
  }

  std::string place() const override {
    return where() + (faceIndex_ > 0 ? ": face " + std::to_string(faceIndex_ - 1)
                                     : ": vertex " + std::to_string(vertexIndex_ - 1));
  }

  Item next(Point3& vertex, std::vector<int64_t>& polygon) override {
    file_.consumedUpTo(lines_.position());
    if (vertexIndex_ < vertexCount_) {
      readVertex(vertex);
      ++vertexIndex_;
      return Item::Vertex;
    }
    if (faceIndex_ < faceCount_) {
      readFace(polygon);
      ++faceIndex_;
      return Item::Polygon;
    }
    if (!checkedEnd_) checkNothingFollows();
    file_.throwIfChanged();  // grown or rewritten while read: what was read is not the file
    return Item::End;
  }

 private:
  // An empty file has no line 0 to blame; it is line 1 that is missing.
  std::string where() const {
    return path_ + ":" + std::to_string(std::max<uint64_t>(1, lines_.lineNumber()));
  }
  [[noreturn]] void fail(const std::string& fault) const {
    throwInputError(where() + ": " + fault);
  }

  // The next line that is not blank or only a comment, without its comment.
  std::string_view contentLine(const char* expecting) {
    std::string_view line;
    while (lines_.next(line)) {
      if (const size_t hash = line.find('#'); hash != std::string_view::npos)
        line = line.substr(0, hash);
      const char* p = text::skipBlanks(line.data(), line.data() + line.size());
      if (p != line.data() + line.size()) return line;
    }
    std::string fault = std::string("the file ends where ") + expecting + " is expected";
    if (headerRead_)
      fault += " (the header declares " + std::to_string(vertexCount_) + " vertices and " +
               std::to_string(faceCount_) + " faces)";
    fail(fault);
  }

  // Lines past the faces the header declares: the counts are wrong (too
  // small), and reading on would leave out part of the mesh.
  void checkNothingFollows() {
    checkedEnd_ = true;
    std::string_view line;
    while (lines_.next(line)) {
      if (const size_t hash = line.find('#'); hash != std::string_view::npos)
        line = line.substr(0, hash);
      const char* p = text::skipBlanks(line.data(), line.data() + line.size());
      if (p == line.data() + line.size()) continue;
      throwInputError(path_ + ":" + std::to_string(lines_.lineNumber()) +
                      ": trailing data at byte " + std::to_string(file_.offsetOf(p)) +
                      ": the header declares " + std::to_string(vertexCount_) + " vertices and " +
                      std::to_string(faceCount_) + " faces, and they end before this line");
    }
  }

  static bool readCount(const char*& p, const char* end, uint64_t& count) {
    int64_t n = 0;
    p = text::skipBlanks(p, end);
    if (!text::parseInt(p, end, n) || n < 0 || (p < end && !text::isSpace(*p))) return false;
    count = static_cast<uint64_t>(n);
    return true;
  }

  void readHeader() {
    std::string_view line = contentLine("the OFF header");
    const char* p = line.data();
    const char* end = line.data() + line.size();
    std::string_view magic = text::nextWord(p, end);
    // "OFF8 6 12": the counts written against the magic (trimesh's tests have one).
    const size_t digits = magic.find_first_of("0123456789");
    if (digits != std::string_view::npos && digits > 0) {
      p = magic.data() + digits;
      magic = magic.substr(0, digits);
    }
    if (!isOffMagic(magic)) fail("not an OFF file (no 'OFF' header)");
    p = text::skipBlanks(p, end);
    if (std::string_view(p, static_cast<size_t>(end - p)).starts_with("BINARY"))
      fail("binary OFF is not supported");
    // The counts may follow "OFF" on the same line or stand on the next one.
    if (p == end) {
      line = contentLine("the vertex and face counts");
      p = line.data();
      end = line.data() + line.size();
    }
    if (!readCount(p, end, vertexCount_) || !readCount(p, end, faceCount_))
      fail("expected the vertex and face counts");
    headerRead_ = true;
  }

  void readVertex(Point3& vertex) {
    const std::string_view line = contentLine("a vertex");
    const char* p = line.data();
    const char* end = p + line.size();
    for (double& c : vertex) {
      p = text::skipBlanks(p, end);
      if (!text::parseDouble(p, end, c))
        fail("vertex " + std::to_string(vertexIndex_) + ": expected 3 numbers");
    }
  }

  void readFace(std::vector<int64_t>& polygon) {
    const std::string_view line = contentLine("a face");
    const char* p = line.data();
    const char* end = p + line.size();
    uint64_t n = 0;
    if (!readCount(p, end, n))
      fail("face " + std::to_string(faceIndex_) + ": expected a vertex count");
    // Each index takes two characters or more, so a longer polygon cannot be on the line.
    if (n > line.size() / 2 + 1)
      fail("face " + std::to_string(faceIndex_) + ": expected " + std::to_string(n) +
           " vertex indices");
    polygon.resize(n);
    for (int64_t& index : polygon) {
      p = text::skipBlanks(p, end);
      if (!text::parseInt(p, end, index) || (p < end && !text::isSpace(*p)))
        fail("face " + std::to_string(faceIndex_) + ": expected " + std::to_string(n) +
             " vertex indices");
    }
  }

  std::string path_;
  MappedFile file_;
  text::LineReader lines_;
  uint64_t vertexCount_ = 0, faceCount_ = 0;
  bool headerRead_ = false;
  bool checkedEnd_ = false;
  uint64_t vertexIndex_ = 0, faceIndex_ = 0;  // of the next one
};

}  // namespace

std::unique_ptr<TriangleStream> openOffStream(const MeshSource& source,
                                              const ReadOptions& options) {
  return makeIndexedTriangleStream(source.path, std::make_unique<OffParser>(source), options);
}

TriangleMesh readOff(const std::string& path, std::vector<std::string>* warnings) {
  OffParser parser(MeshSource{path, std::nullopt});
  return collectIndexedMesh(parser, path, warnings);
}

}  // namespace svodag
