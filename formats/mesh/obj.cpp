// Wavefront OBJ: "v x y z" vertices and "f" polygons, whose corners may be
// written v, v/vt, v//vn or v/vt/vn with 1-based or negative (counted back
// from the latest vertex) indices. For colour (unless ReadOptions::colour is
// off): "vt" texture coordinates, "mtllib" material libraries (mtl.h) and
// "usemtl"; normals, groups and smoothing play no part and are skipped. A
// face may only use the vertices before it, so one pass suffices.
#include <sys/stat.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <string_view>

#include "formats/mesh/indexed_mesh.h"
#include "formats/mesh/mapped_file.h"
#include "formats/mesh/mtl.h"
#include "formats/mesh/readers.h"
#include "formats/mesh/side_files.h"
#include "formats/mesh/text_scan.h"

namespace svodag {

namespace {

class ObjParser final : public IndexedMeshParser {
 public:
  ObjParser(const MeshSource& source, bool colour, std::string sideFilesUnder)
      : IndexedMeshParser(Indexing::FromOneOrBack),
        colour_(colour),
        sideFilesUnder_(std::move(sideFilesUnder)),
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
      if (!colour_) continue;
      if (keyword == "vt")
        readTexCoord(p, end);
      else if (keyword == "mtllib")
        readLibraries(p, end);
      else if (keyword == "usemtl")
        useMaterial(p, end);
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
    // "v x y z r g b" (MeshLab, Open3D, trimesh): colours this reader does not take, said once
    // rather than dropped in silence ("v x y z w" has 4 numbers).
    if (colour_ && !vertexColoursWarned_) {
      int more = 0;
      for (double value = 0; more < 3; ++more) {
        p = text::skipBlanks(p, end);
        if (!text::parseDouble(p, end, value)) break;
      }
      if (more == 3) {
        vertexColoursWarned_ = true;
        warn(where() +
             ": vertex colours (v x y z r g b) are not read; the vertices are uncoloured");
      }
    }
  }

  void readFace(const char* p, const char* end, std::vector<int64_t>& polygon) {
    polygon.clear();
    const bool textured = colour_ && material_ && material_->texture >= 0;
    surface_.uv.clear();
    for (p = text::skipBlanks(p, end); p < end && *p != '#'; p = text::skipBlanks(p, end)) {
      const char* corner = p;
      int64_t index = 0;
      // The position index, before any '/'; the texture coordinate's after it.
      if (!text::parseInt(p, end, index) || (p < end && *p != '/' && !text::isSpace(*p)))
        fail("face " + std::to_string(faceIndex_) + ": " + text::quoteWord(corner, end) +
             " is not a vertex index");
      polygon.push_back(index);
      if (textured) surface_.uv.push_back(cornerTexCoord(p, end, corner));
      p = text::wordEnd(p, end);
    }
    surface_.coloured = colour_ && material_;
    surface_.colour = material_ ? material_->kd : LinearRgb{};
    surface_.texture = textured ? material_->texture : -1;  // into textures_.named till used
  }

  // The texture coordinate that the corner at `corner` names after its '/' (p is past the vertex
  // index).
  std::array<float, 2> cornerTexCoord(const char* p, const char* end, const char* corner) {
    int64_t written = 0;
    const std::string what =
        "face " + std::to_string(faceIndex_) + ": corner " + text::quoteWord(corner, end);
    if (p >= end || *p != '/' || !(++p, text::parseInt(p, end, written)))
      fail(what + " has no texture coordinate, and its material '" + materialName_ +
           "' has a texture (" + textures_.named[size_t(material_->texture)].ref.place + ")");
    const int64_t count = int64_t(texCoords_.size());
    const int64_t index = written > 0 ? written - 1 : written < 0 ? count + written : -1;
    if (index < 0 || index >= count)
      fail(what + ": texture coordinate index " + std::to_string(written) + " out of range (" +
           std::to_string(count) + " texture coordinates)");
    return texCoords_[size_t(index)];
  }

  void readTexCoord(const char* p, const char* end) {
    std::array<float, 2> uv{};
    for (float& c : uv) {
      double value = 0;
      p = text::skipBlanks(p, end);
      if (!text::parseDouble(p, end, value)) fail("vt: expected 2 numbers");
      c = float(value);  // checked as a float: 1e39 is finite, its float not
      if (!std::isfinite(value)) fail("vt: texture coordinate is NaN or infinite");
      if (!std::isfinite(c)) fail("vt: texture coordinate is NaN or infinite as a float");
    }
    texCoords_.push_back(uv);
  }

  void readLibraries(const char* p, const char* end) {
    const std::string folder = std::filesystem::path(path_).parent_path().string();
    for (std::string_view name = text::nextWord(p, end); !name.empty();
         name = text::nextWord(p, end)) {
      const std::string library =
          resolveSideFile(name, folder, sideFilesUnder_, where() + ": mtllib");
      // OBJ files often travel without their MTL: the shape is still read, uncoloured.
      if (::access(library.c_str(), R_OK) != 0) {
        warn(where() + ": material library " + library + ": " + std::strerror(errno) +
             "; its materials are uncoloured");
        continue;
      }
      // A folder, a FIFO or a device named as a library is no library either.
      struct stat info {};
      if (::stat(library.c_str(), &info) != 0 || !S_ISREG(info.st_mode)) {
        warn(where() + ": material library " + library +
             ": not a regular file; its materials are uncoloured");
        continue;
      }
      // Once per file however it is spelled (a.mtl, ./a.mtl, a symlink): each read is whole.
      if (libraryFiles_.insert({uint64_t(info.st_dev), uint64_t(info.st_ino)}).second) {
        librariesRead_.insert(library);
        readMtl(library, materials_, textures_, sideFilesUnder_);
      }
    }
    material_ = nullptr;  // a library read again may have moved its materials
    if (auto found = materials_.find(materialName_); found != materials_.end())
      material_ = &found->second;
  }

  void useMaterial(const char* p, const char* end) {
    materialName_ = std::string(text::nextWord(p, end));
    const auto found = materials_.find(materialName_);
    material_ = found == materials_.end() ? nullptr : &found->second;
  }

 public:
  bool readsColour() const override { return colour_; }
  void polygonSurface(PolygonSurface& s) const override { s = surface_; }
  // A face's material is checked, and its texture listed, only once a triangle of the face
  // is read: under skipBad a face of NaN vertices or too few corners does not use it.
  void surfaceUsed(PolygonSurface& s) override {
    if (!colour_) return;
    if (!material_) {
      if (!materialName_.empty() && unknownMaterials_++ == 0)
        warn(where() + ": usemtl '" + materialName_ +
             "': no such material in the libraries read before this face; its faces are "
             "uncoloured (the first such face)");
      return;
    }
    if (!material_->kdFault.empty()) throwInputError(material_->kdFault);
    if (!material_->textureFault.empty()) throwInputError(material_->textureFault);
    if (s.texture >= 0) s.texture = textures_.use(s.texture);
  }
  std::vector<TextureRef> textures() const override { return textures_.list; }
  std::vector<std::string> filesRead() const override {
    return {librariesRead_.begin(), librariesRead_.end()};
  }

 private:
  bool colour_;
  std::string sideFilesUnder_;  // ReadOptions::sideFilesUnder
  std::vector<std::array<float, 2>> texCoords_;
  std::map<std::string, MtlMaterial> materials_;
  MtlTextures textures_;
  std::set<std::string> librariesRead_;  // each once: an OBJ may name one a million times
  std::set<std::pair<uint64_t, uint64_t>> libraryFiles_;  // their devices and inodes
  std::string materialName_;
  const MtlMaterial* material_ = nullptr;  // of the latest usemtl
  uint64_t unknownMaterials_ = 0;
  PolygonSurface surface_;  // of the face read last

  std::string path_;
  MappedFile file_;
  text::LineReader lines_;
  uint64_t vertexIndex_ = 0, faceIndex_ = 0;  // of the next one
  bool lastWasFace_ = false;
  bool vertexColoursWarned_ = false;
};

}  // namespace

std::unique_ptr<TriangleStream> openObjStream(const MeshSource& source,
                                              const ReadOptions& options) {
  return makeIndexedTriangleStream(
      source.path, std::make_unique<ObjParser>(source, options.colour, options.sideFilesUnder),
      options);
}

TriangleMesh readObj(const std::string& path, std::vector<std::string>* warnings) {
  ObjParser parser(MeshSource{path, std::nullopt}, /*colour=*/false, "");
  return collectIndexedMesh(parser, path, warnings);
}

}  // namespace svodag
