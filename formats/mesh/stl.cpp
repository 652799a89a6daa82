// STL, binary and ASCII. Triangles carry their own corners, so no vertex
// array is kept; triangles are counted from 1 in messages, as STL has no
// indices that would suggest counting from 0.
#include <algorithm>
#include <bit>
#include <cctype>
#include <cstring>
#include <limits>
#include <string_view>
#include <vector>

#include "core/little_endian.h"
#include "formats/mesh/mapped_file.h"
#include "formats/mesh/readers.h"
#include "formats/mesh/text_scan.h"

namespace svodag {

namespace {

constexpr uint64_t kHeaderBytes = 84;  // 80 free bytes and the triangle count
constexpr uint64_t kRecordBytes = 50;  // normal, three corners, attribute word

uint32_t loadLittleUint32(const char* p) { return uint32_t(loadLittle(p, 4)); }

float loadLittleFloat(const char* p) { return std::bit_cast<float>(loadLittleUint32(p)); }

bool equalsIgnoringCase(std::string_view word, std::string_view lower) {
  return word.size() == lower.size() &&
         std::equal(word.begin(), word.end(), lower.begin(), [](char a, char b) {
           return std::tolower(static_cast<unsigned char>(a)) == b;
         });
}

// Many binary files also begin with "solid", so the size decides first: a
// binary file is exactly its header and its records. Failing that, "solid"
// (or "facet") and no control bytes early on say ASCII - which keeps a truncated binary
// file with a "solid" header reported as truncated rather than as bad text
// (its triangle count and zero normals are full of NUL bytes).
bool isBinaryStl(const MappedFile& file) {
  if (file.size() >= kHeaderBytes &&
      kHeaderBytes + kRecordBytes * uint64_t{loadLittleUint32(file.begin() + 80)} == file.size())
    return true;
  const char* p = text::skipSpace(file.begin(), file.end());
  // Some writers leave out the "solid" line, and start at the first facet.
  if (file.end() - p < 5 || !(equalsIgnoringCase(std::string_view(p, 5), "solid") ||
                              equalsIgnoringCase(std::string_view(p, 5), "facet")))
    return true;
  const char* probeEnd = file.begin() + std::min<uint64_t>(file.size(), 512);
  return std::any_of(file.begin(), probeEnd, [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return (u < 0x20 && !text::isSpace(c)) || u == 0x7f;
  });
}

class StlReader {
 public:
  StlReader(const MeshSource& source, bool skipBad)
      : path_(source.path),
        file_(source),
        skipBad_(skipBad),
        lines_(path_, file_.begin(), file_.end()) {
    binary_ = isBinaryStl(file_);
    if (!binary_) return;
    if (file_.size() < kHeaderBytes)
      throwInputError(path_ + ": truncated at byte 0: the header needs " +
                      std::to_string(kHeaderBytes) + " bytes");
    triangleCount_ = loadLittleUint32(file_.begin() + 80);
    const uint64_t declaredEnd = kHeaderBytes + kRecordBytes * triangleCount_;
    if (declaredEnd == file_.size()) return;
    // Some exporters write 0 or a stale count: the size is the better witness
    // when it is a whole number of records.
    const uint64_t body = file_.size() - kHeaderBytes;
    if (body % kRecordBytes == 0) {
      warnings_.push_back(path_ + ": the header says " + std::to_string(triangleCount_) +
                          " triangles but the file's size holds " +
                          std::to_string(body / kRecordBytes) + "; reading " +
                          std::to_string(body / kRecordBytes));
      triangleCount_ = body / kRecordBytes;
    } else if (declaredEnd < file_.size()) {
      throwInputError(path_ + ": trailing data at byte " + std::to_string(declaredEnd) + ": " +
                      std::to_string(file_.size() - declaredEnd) + " bytes after the " +
                      std::to_string(triangleCount_) +
                      " triangles the header declares, not a whole number of " +
                      std::to_string(kRecordBytes) + "-byte records");
    }
    // Shorter than the count says: nextBinary() reports where it is truncated.
  }

  // The next good triangle; false at the end of the file.
  bool next(Triangle& t) {
    const bool more = binary_ ? nextBinary(t) : nextAscii(t);
    if (!more) file_.throwIfChanged();
    return more;
  }
  uint64_t skipped() const { return skipped_; }
  const std::vector<std::string>& warnings() const { return warnings_; }
  uint64_t triangleCountHint() const {
    return binary_ ? std::min(triangleCount_, file_.size() / kRecordBytes) : 0;
  }

 private:
  bool nextBinary(Triangle& t) {
    while (triangle_ < triangleCount_) {
      const uint64_t offset = kHeaderBytes + kRecordBytes * triangle_++;
      if (file_.size() - offset < kRecordBytes)
        throwInputError(path_ + ": truncated at byte " + std::to_string(offset) + ": triangle " +
                        std::to_string(triangle_) + " needs " + std::to_string(kRecordBytes) +
                        " bytes (the header declares " + std::to_string(triangleCount_) +
                        " triangles)");
      const char* corner =
          file_.begin() + offset + 12;  // past the normal, which the corners determine
      for (Point3& p : t.v)
        for (double& c : p) {
          c = loadLittleFloat(corner);
          corner += 4;
        }
      file_.consumedUpTo(corner);
      if (isFinite(t)) return true;
      if (!skipBad_)
        throwInputError(path_ + ": triangle " + std::to_string(triangle_) +
                        ": NaN or infinite coordinate");
      ++skipped_;
    }
    return false;
  }

  [[noreturn]] void fail(uint64_t line, const std::string& fault) const {
    throwInputError(path_ + ":" + std::to_string(line) + ": " + fault);
  }

  bool nextAscii(Triangle& t) {
    std::string_view line;
    while (lines_.next(line)) {
      const char* end = line.data() + line.size();
      const char* p = line.data();
      const std::string_view keyword = text::nextWord(p, end);
      if (keyword.empty() || equalsIgnoringCase(keyword, "solid") ||
          equalsIgnoringCase(keyword, "endsolid") || equalsIgnoringCase(keyword, "outer") ||
          equalsIgnoringCase(keyword, "endloop"))
        continue;
      if (equalsIgnoringCase(keyword, "facet")) {
        if (inFacet_) fail(lines_.lineNumber(), "a facet inside a facet (no endfacet before it)");
        inFacet_ = true;
        corners_ = 0;
        facetLine_ = lines_.lineNumber();
        badLine_ = 0;
      } else if (equalsIgnoringCase(keyword, "vertex")) {
        if (!inFacet_) fail(lines_.lineNumber(), "a vertex outside a facet");
        Point3 corner;
        for (double& c : corner) {
          p = text::skipBlanks(p, end);
          if (!text::parseDouble(p, end, c)) fail(lines_.lineNumber(), "expected 3 numbers");
        }
        if (corners_ < 3) t.v[corners_] = corner;
        if (badLine_ == 0 && !isFinite(corner)) badLine_ = lines_.lineNumber();
        ++corners_;
      } else if (equalsIgnoringCase(keyword, "endfacet")) {
        if (!inFacet_) fail(lines_.lineNumber(), "endfacet without a facet");
        inFacet_ = false;
        ++triangle_;
        if (corners_ == 3 && badLine_ == 0) {
          file_.consumedUpTo(lines_.position());
          return true;
        }
        if (!skipBad_) {
          if (corners_ != 3)
            fail(facetLine_, "triangle " + std::to_string(triangle_) + ": " +
                                 std::to_string(corners_) + " vertices, a facet needs 3");
          fail(badLine_, "triangle " + std::to_string(triangle_) + ": NaN or infinite coordinate");
        }
        ++skipped_;
      } else {
        fail(lines_.lineNumber(),
             "unexpected " + text::quoteWord(keyword.data(), end) + " (not an ASCII STL keyword)");
      }
    }
    if (inFacet_) fail(lines_.lineNumber(), "the file ends inside a facet");
    return false;
  }

  std::string path_;
  MappedFile file_;
  bool skipBad_;
  bool binary_ = false;
  uint64_t triangleCount_ = 0;  // binary: as the header says
  uint64_t triangle_ = 0;       // triangles read so far
  uint64_t skipped_ = 0;
  std::vector<std::string> warnings_;
  // ASCII: the facet being read.
  text::LineReader lines_;
  bool inFacet_ = false;
  uint64_t corners_ = 0;  // vertex lines in it; more than 3 is an error
  uint64_t facetLine_ = 0;
  uint64_t badLine_ = 0;  // of its first NaN or infinite corner
};

class StlTriangleStream final : public TriangleStream {
 public:
  StlTriangleStream(const MeshSource& source, const ReadOptions& options)
      : TriangleStream(source.path), reader_(source, options.skipBad) {}

  size_t next(std::vector<Triangle>& out, size_t max) override {
    out.clear();
    Triangle t;
    while (out.size() < max && reader_.next(t)) out.push_back(t);
    return out.size();
  }

  uint64_t skippedTriangles() const override { return reader_.skipped(); }
  std::vector<std::string> warnings() const override { return reader_.warnings(); }

 private:
  StlReader reader_;
};

}  // namespace

std::unique_ptr<TriangleStream> openStlStream(const MeshSource& source,
                                              const ReadOptions& options) {
  return std::make_unique<StlTriangleStream>(source, options);
}

TriangleMesh readStl(const std::string& path, std::vector<std::string>* warnings) {
  StlReader reader(MeshSource{path, std::nullopt}, /*skipBad=*/false);
  TriangleMesh mesh;
  mesh.vertices.reserve(3 * reader.triangleCountHint());
  mesh.triangles.reserve(reader.triangleCountHint());
  Triangle t;
  while (reader.next(t)) {
    if (mesh.vertices.size() > std::numeric_limits<uint32_t>::max() - 3)
      throwInputError(path + ": more than 2^32 - 1 corners (an indexed mesh has 32-bit indices)");
    const auto first = static_cast<uint32_t>(mesh.vertices.size());
    mesh.vertices.insert(mesh.vertices.end(), {t.v[0], t.v[1], t.v[2]});
    mesh.triangles.push_back({first, first + 1, first + 2});
  }
  if (warnings)
    warnings->insert(warnings->end(), reader.warnings().begin(), reader.warnings().end());
  return mesh;
}

}  // namespace svodag
