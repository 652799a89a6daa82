// glTF 2.0 (.gltf with its buffers and images, .glb) through tinygltf
// (Debian's libtinygltf, docs/colour.md says why): the triangles of every
// mesh instance of the default scene, moved by their nodes' transforms, and
// their colours: baseColorFactor times COLOR_0 times baseColorTexture at
// TEXCOORD_n. The whole model is held in memory while it is read.
// Debian's header-only route (its README.Debian): the implementation in
// this file, stb_image from libstb for the images, nlohmann-json for the JSON.
// Before tinygltf, which declares it under hidden visibility.
#include <unistd.h>

#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_NO_STB_IMAGE_WRITE
#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <span>

#include <draco/compression/decode.h>
#include <draco/mesh/mesh.h>

#include "core/error.h"
#include "formats/file_io.h"
#include "formats/mesh/readers.h"
#include "formats/mesh/side_files.h"

namespace svodag {

namespace {

using Matrix = std::array<double, 16>;  // column-major, as glTF writes it

Matrix multiply(const Matrix& a, const Matrix& b) {
  Matrix m{};
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r)
      for (int k = 0; k < 4; ++k)
        m[size_t(c * 4 + r)] += a[size_t(k * 4 + r)] * b[size_t(c * 4 + k)];
  return m;
}

Matrix localMatrix(const tinygltf::Node& node) {
  Matrix m{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  if (node.matrix.size() == 16) {
    for (size_t i = 0; i < 16; ++i) m[i] = node.matrix[i];
    return m;
  }
  // T * R * S
  const std::vector<double>& t = node.translation;
  const std::vector<double>& q = node.rotation;  // x, y, z, w
  const std::vector<double>& s = node.scale;
  const double x = q.size() == 4 ? q[0] : 0, y = q.size() == 4 ? q[1] : 0,
               z = q.size() == 4 ? q[2] : 0, w = q.size() == 4 ? q[3] : 1;
  const double r[9] = {1 - 2 * (y * y + z * z), 2 * (x * y + z * w),     2 * (x * z - y * w),
                       2 * (x * y - z * w),     1 - 2 * (x * x + z * z), 2 * (y * z + x * w),
                       2 * (x * z + y * w),     2 * (y * z - x * w),     1 - 2 * (x * x + y * y)};
  for (int c = 0; c < 3; ++c)
    for (int row = 0; row < 3; ++row)
      m[size_t(c * 4 + row)] = r[c * 3 + row] * (s.size() == 3 ? s[size_t(c)] : 1);
  if (t.size() == 3)
    for (int row = 0; row < 3; ++row) m[size_t(12 + row)] = t[size_t(row)];
  return m;
}

Point3 transform(const Matrix& m, const Point3& p) {
  Point3 out;
  for (int r = 0; r < 3; ++r)
    out[size_t(r)] =
        m[size_t(r)] * p[0] + m[size_t(4 + r)] * p[1] + m[size_t(8 + r)] * p[2] + m[size_t(12 + r)];
  return out;
}

// tinygltf reads a JSON value (extras, extensions) by recursion: 200 000 nested arrays in a
// 400 KB file overflowed the stack. The nesting is checked on the text first.
constexpr int kMaxJsonDepth = 64;

// The byte at which `json` nests deeper than kMaxJsonDepth arrays and objects, or npos. The
// brackets in strings are text.
size_t tooDeepAt(std::string_view json) {
  int depth = 0;
  bool inString = false;
  for (size_t i = 0; i < json.size(); ++i) {
    const char c = json[i];
    if (inString) {
      if (c == '\\')
        ++i;
      else if (c == '"')
        inString = false;
    } else if (c == '"') {
      inString = true;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxJsonDepth) return i;
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return std::string_view::npos;
}

// The JSON chunk of a .glb, empty if it is no GLB (tinygltf says so).
std::string_view glbJson(std::string_view glb) {
  uint32_t type = 0, length = 0;
  if (glb.size() < 20 || glb.substr(0, 4) != "glTF") return {};
  std::memcpy(&length, glb.data() + 12, 4);
  std::memcpy(&type, glb.data() + 16, 4);
  if (type != 0x4E4F534A || length > glb.size() - 20) return {};
  return glb.substr(20, length);
}

// tinygltf 2.8 refuses an indices accessor without a buffer view, which is what a
// KHR_draco_mesh_compression primitive has (its corners are in the Draco data, which is what
// is read): such a primitive's "indices" is dropped from the JSON before tinygltf reads it.
std::string withoutDracoIndices(const std::string& text) {
  nlohmann::json json = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (json.is_discarded() || !json.is_object() || !json.contains("meshes") ||
      !json["meshes"].is_array())
    return text;  // tinygltf says what is wrong
  for (nlohmann::json& mesh : json["meshes"]) {
    if (!mesh.is_object() || !mesh.contains("primitives") || !mesh["primitives"].is_array())
      continue;
    for (nlohmann::json& primitive : mesh["primitives"])
      if (primitive.is_object() && primitive.contains("extensions") &&
          primitive["extensions"].is_object() &&
          primitive["extensions"].contains("KHR_draco_mesh_compression"))
        primitive.erase("indices");
  }
  return json.dump();
}

// A .glb with its JSON chunk replaced by edit(JSON); unchanged if it is no GLB (tinygltf says so).
std::string withGlbJson(const std::string& glb, std::string (*edit)(const std::string&)) {
  const std::string_view chunk = glbJson(glb);
  if (chunk.empty()) return glb;
  const size_t jsonLength = chunk.size();
  std::string json = edit(std::string(chunk));
  json.resize((json.size() + 3) / 4 * 4, ' ');  // chunks are 4-byte aligned, JSON padded by blanks
  std::string out = glb.substr(0, 12);
  const uint32_t length = uint32_t(json.size()), type = 0x4E4F534A;
  out.append(reinterpret_cast<const char*>(&length), 4);
  out.append(reinterpret_cast<const char*>(&type), 4);
  out += json;
  out += glb.substr(20 + jsonLength);
  const uint32_t total = uint32_t(out.size());
  std::memcpy(out.data() + 8, &total, 4);
  return out;
}

WrapMode wrapOf(int mode) {
  return mode == TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE     ? WrapMode::Clamp
         : mode == TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT ? WrapMode::Mirror
                                                         : WrapMode::Repeat;
}

// The bytes of buffer view `index`, checked to lie inside its buffer (without overflow: offsets
// and lengths are any u64 the JSON gives).
std::span<const unsigned char> viewBytes(const tinygltf::Model& model, int index,
                                         const std::string& at) {
  if (index < 0 || size_t(index) >= model.bufferViews.size())
    throwInputError(at + ": no buffer view " + std::to_string(index));
  const tinygltf::BufferView& view = model.bufferViews[size_t(index)];
  if (view.buffer < 0 || size_t(view.buffer) >= model.buffers.size())
    throwInputError(at + ": buffer view " + std::to_string(index) + " has no buffer");
  const std::vector<unsigned char>& buffer = model.buffers[size_t(view.buffer)].data;
  if (view.byteLength > buffer.size() || view.byteOffset > buffer.size() - view.byteLength)
    throwInputError(at + ": buffer view " + std::to_string(index) + " lies outside its buffer");
  return {buffer.data() + view.byteOffset, view.byteLength};
}

// An accessor's elements, checked against its buffer view.
class AccessorView {
 public:
  AccessorView() = default;
  AccessorView(const tinygltf::Model& model, int index, const std::string& where) {
    if (index < 0 || size_t(index) >= model.accessors.size())
      throwInputError(where + ": no accessor " + std::to_string(index));
    const tinygltf::Accessor& a = model.accessors[size_t(index)];
    const std::string at = where + ": accessor " + std::to_string(index);
    components_ = tinygltf::GetNumComponentsInType(uint32_t(a.type));
    type_ = a.componentType;
    normalized_ = a.normalized;
    count_ = a.count;
    if (components_ <= 0 || tinygltf::GetComponentSizeInBytes(uint32_t(type_)) <= 0)
      throwInputError(at + ": unknown type or component type");
    if (!a.sparse.isSparse) {
      bind(model, a.bufferView, a.byteOffset, at);
      return;
    }
    // Sparse: the base (zeros without a buffer view) with its replaced elements, held decoded.
    if (count_ > kMaxSparseValues / size_t(std::max(components_, 1)))
      throwInputError(at + ": a sparse accessor of " + std::to_string(count_) +
                      " elements (at most " + std::to_string(kMaxSparseValues) +
                      " values are decoded)");
    if (a.bufferView >= 0) bind(model, a.bufferView, a.byteOffset, at);
    auto decoded = std::make_shared<std::vector<double>>(count_ * size_t(components_), 0.0);
    for (size_t i = 0; a.bufferView >= 0 && i < count_; ++i)
      for (int c = 0; c < components_; ++c)
        (*decoded)[i * size_t(components_) + size_t(c)] = get(i, c);
    const auto& sparse = a.sparse;
    if (sparse.count < 0 || sparse.indices.byteOffset < 0 || sparse.values.byteOffset < 0)
      throwInputError(at + ": a negative sparse count or offset");
    const int indexType = sparse.indices.componentType;
    if (indexType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
        indexType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        indexType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
      throwInputError(at + ": sparse indices must be unsigned bytes, shorts or ints");
    AccessorView indices, values;
    indices.components_ = 1, indices.type_ = indexType, indices.count_ = size_t(sparse.count);
    indices.bind(model, sparse.indices.bufferView, uint64_t(sparse.indices.byteOffset),
                 at + " sparse indices");
    values.components_ = components_, values.type_ = type_, values.normalized_ = normalized_;
    values.count_ = size_t(sparse.count);
    values.bind(model, sparse.values.bufferView, uint64_t(sparse.values.byteOffset),
                at + " sparse values");
    for (size_t k = 0; k < size_t(sparse.count); ++k) {
      const uint64_t element = uint64_t(indices.get(k, 0));
      if (element >= count_)
        throwInputError(at + ": sparse index " + std::to_string(k) + " is " +
                        std::to_string(element) + ", past its " + std::to_string(count_) +
                        " elements");
      for (int c = 0; c < components_; ++c)
        (*decoded)[element * size_t(components_) + size_t(c)] = values.get(k, c);
    }
    data_ = reinterpret_cast<const unsigned char*>(decoded->data());
    stride_ = sizeof(double) * size_t(components_);
    type_ = kDecodedDouble, normalized_ = false;
    decoded_ = std::move(decoded);
  }

  // Values decoded elsewhere (a Draco primitive's), `components` floats or one u32 each.
  AccessorView(const float* values, size_t count, int components)
      : data_(reinterpret_cast<const unsigned char*>(values)),
        stride_(sizeof(float) * size_t(components)),
        count_(count),
        components_(components),
        type_(TINYGLTF_COMPONENT_TYPE_FLOAT) {}
  AccessorView(const uint32_t* values, size_t count)
      : data_(reinterpret_cast<const unsigned char*>(values)),
        stride_(4),
        count_(count),
        components_(1),
        type_(TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {}

  size_t count() const { return count_; }
  int components() const { return components_; }
  int componentType() const { return type_; }
  double get(size_t i, int c) const {
    const unsigned char* p = data_ + i * stride_;
    auto load = [&](auto v) {
      std::memcpy(&v, p + sizeof v * size_t(c), sizeof v);
      return v;
    };
    switch (type_) {
      case TINYGLTF_COMPONENT_TYPE_FLOAT:
        return load(float{});
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
        return normalized_ ? load(uint8_t{}) / 255.0 : load(uint8_t{});
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
        return normalized_ ? load(uint16_t{}) / 65535.0 : load(uint16_t{});
      case TINYGLTF_COMPONENT_TYPE_BYTE:
        return normalized_ ? std::max(load(int8_t{}) / 127.0, -1.0) : load(int8_t{});
      case TINYGLTF_COMPONENT_TYPE_SHORT:
        return normalized_ ? std::max(load(int16_t{}) / 32767.0, -1.0) : load(int16_t{});
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
        return load(uint32_t{});
      default:  // kDecodedDouble
        return load(double{});
    }
  }

 private:
  static constexpr int kDecodedDouble = 0;  // no glTF component type: doubles decoded here
  static constexpr size_t kMaxSparseValues = size_t{1} << 26;

  // Views `count_` elements of `type_` x `components_` at `byteOffset` in buffer view `viewIndex`,
  // checked to fit without overflow.
  void bind(const tinygltf::Model& model, int viewIndex, uint64_t byteOffset,
            const std::string& at) {
    const std::span<const unsigned char> bytes = viewBytes(model, viewIndex, at);
    const tinygltf::BufferView& view = model.bufferViews[size_t(viewIndex)];
    const int componentBytes = tinygltf::GetComponentSizeInBytes(uint32_t(type_));
    if (components_ <= 0 || componentBytes <= 0)
      throwInputError(at + ": unknown type or component type");
    const size_t element = size_t(components_) * size_t(componentBytes);
    stride_ = view.byteStride ? view.byteStride : element;
    // The last element's end, byteOffset + stride * (count - 1) + element, within the view.
    const uint64_t room = byteOffset > bytes.size() ? 0 : bytes.size() - byteOffset;
    const bool fits =
        count_ == 0 || (element <= room && (count_ - 1) <= (room - element) / stride_);
    if (byteOffset > bytes.size() || !fits || stride_ < element)
      throwInputError(at + ": " + std::to_string(count_) + " elements do not fit in buffer view " +
                      std::to_string(viewIndex) + " of " + std::to_string(view.byteLength) +
                      " bytes");
    data_ = bytes.data() + byteOffset;
  }

  const unsigned char* data_ = nullptr;
  size_t stride_ = 0, count_ = 0;
  int components_ = 0, type_ = 0;
  bool normalized_ = false;
  std::shared_ptr<const std::vector<double>> decoded_;  // a sparse accessor's elements
};

// One primitive of one node: its triangles in order.
struct Draw {
  std::string where;  // "model.glb: mesh 0 primitive 1"
  Matrix matrix;
  int mode = TINYGLTF_MODE_TRIANGLES;
  AccessorView positions, indices, colours, texCoords;
  bool indexed = false, hasColours = false, coloured = false;
  LinearRgb factor{1, 1, 1};
  int32_t texture = -1;
  std::array<double, 6> uvTransform{1, 0, 0, 0, 1, 0};  // u' = m0 u + m1 v + m2, v' = m3 u + ...
  // A Draco primitive's attributes and corners, decoded, which the views above view.
  std::shared_ptr<std::map<std::string, std::vector<float>>> decodedAttributes;
  std::shared_ptr<std::vector<uint32_t>> decodedCorners;
  uint64_t triangleCount() const {
    const uint64_t n = indexed ? indices.count() : positions.count();
    return mode == TINYGLTF_MODE_TRIANGLES ? n / 3 : n >= 3 ? n - 2 : 0;
  }
};

class GltfTriangleStream final : public TriangleStream {
 public:
  GltfTriangleStream(const MeshSource& source, const ReadOptions& options)
      : TriangleStream(source.path),
        colour_(options.colour),
        skipBad_(options.skipBad),
        files_{options.sideFilesUnder, {}} {
    load(source);
  }

  size_t next(std::vector<Triangle>& out, size_t max) override {
    out.clear();
    colours_.clear();
    while (out.size() < max && draw_ < draws_.size()) {
      const Draw& d = draws_[draw_];
      if (triangle_ >= d.triangleCount()) {
        ++draw_, triangle_ = 0;
        continue;
      }
      emit(d, triangle_++, out);
    }
    return out.size();
  }

  uint64_t skippedTriangles() const override { return skipped_; }
  std::vector<std::string> warnings() const override { return warnings_; }
  const std::vector<SurfaceColour>* colours() const override {
    return anyColour_ ? &colours_ : nullptr;
  }
  std::vector<TextureRef> textures() const override { return textures_; }
  std::vector<std::string> filesRead() const override { return files_.read; }

 private:
  void load(const MeshSource& source) {
    tinygltf::TinyGLTF loader;
    std::string err, warn;
    const bool binary =
        source.path.size() >= 4 && (source.path.compare(source.path.size() - 4, 4, ".glb") == 0 ||
                                    source.path.compare(source.path.size() - 4, 4, ".GLB") == 0);
    // The library's own file functions, but no shell expansion of the names a file gives (wordexp).
    loader.SetFsCallbacks({&fileExists, &keepPath, &readWholeFile, &refuseWrite, &files_});
    // --no-colour decodes no image.
    loader.SetImageLoader(colour_ ? &loadImage : &skipImage, nullptr);
    std::string bytes;
    std::string folder;  // what the file's URIs are relative to
    if (source.bytes) {
      bytes = *source.bytes;
    } else {
      readFileInChunks(source.path, [&](const char* data, size_t n) { bytes.append(data, n); });
      folder = std::filesystem::path(source.path).parent_path().string();
    }
    const std::string_view json = binary ? glbJson(bytes) : std::string_view(bytes);
    if (const size_t at = tooDeepAt(json); at != std::string_view::npos)
      throwInputError(path() + ": JSON" + (binary ? " chunk" : "") + " byte " + std::to_string(at) +
                      ": nested deeper than " + std::to_string(kMaxJsonDepth) +
                      " arrays and objects");
    checkSideFiles(json, folder);
    if (bytes.find("KHR_draco_mesh_compression") != std::string::npos)
      bytes = binary ? withGlbJson(bytes, withoutDracoIndices) : withoutDracoIndices(bytes);
    const bool ok =
        binary ? loader.LoadBinaryFromMemory(&model_, &err, &warn,
                                             reinterpret_cast<const unsigned char*>(bytes.data()),
                                             unsigned(bytes.size()), folder)
               : loader.LoadASCIIFromString(&model_, &err, &warn, bytes.data(),
                                            unsigned(bytes.size()), folder);
    if (!ok) throwInputError(path() + ": " + (err.empty() ? "not a glTF file" : trim(err)));
    checkRequiredExtensions();
    if (!warn.empty()) warnings_.push_back(path() + ": " + trim(warn));
    loadWarning_ = trim(warn);
    std::replace(loadWarning_.begin(), loadWarning_.end(), '\n', ';');  // one line in a message
    const int scene = model_.defaultScene >= 0 ? model_.defaultScene : 0;
    visited_.assign(model_.nodes.size(), false);
    onPath_.assign(model_.nodes.size(), false);
    if (model_.scenes.empty()) {
      // No scene: every root node (each child is drawn under its parent only).
      std::vector<bool> isChild(model_.nodes.size(), false);
      for (const tinygltf::Node& node : model_.nodes)
        for (int child : node.children)
          if (child >= 0 && size_t(child) < isChild.size()) isChild[size_t(child)] = true;
      for (size_t n = 0; n < model_.nodes.size(); ++n)
        if (!isChild[n]) visit(int(n), identity(), 0);
      // Nodes that are all someone's child lie on a cycle: an error.
      for (size_t n = 0; n < model_.nodes.size(); ++n)
        if (!visited_[n]) visit(int(n), identity(), 0);
    } else {
      if (size_t(scene) >= model_.scenes.size())
        throwInputError(path() + ": scene " + std::to_string(scene) + " does not exist");
      for (int n : model_.scenes[size_t(scene)].nodes) visit(n, identity(), 0);
    }
  }

  // An extension a file requires changes what its bytes mean (compressed buffers, instances,
  // textures in other containers): one this reader does not apply would give a silently wrong
  // mesh, so it is refused. Material extensions leave the geometry and the base colour alone.
  void checkRequiredExtensions() const {
    static const std::set<std::string> applied = {"KHR_draco_mesh_compression",
                                                  "KHR_mesh_quantization", "KHR_texture_transform"};
    for (const std::string& name : model_.extensionsRequired) {
      if (applied.count(name) || name.rfind("KHR_materials_", 0) == 0) continue;
      // Without colour no image is decoded: a texture container does not matter.
      const bool texture = name.rfind("KHR_texture_", 0) == 0 || name.rfind("EXT_texture_", 0) == 0;
      if (!colour_ && texture) continue;
      throwInputError(path() + ": extensionsRequired: " + name +
                      " is not supported (this reader applies KHR_draco_mesh_compression, "
                      "KHR_mesh_quantization, KHR_texture_transform and the KHR_materials_ "
                      "extensions)");
    }
  }

  static bool skipImage(tinygltf::Image*, const int, std::string*, std::string*, int, int,
                        const unsigned char*, int, void*) {
    return true;
  }
  // An image's size is read before it is decoded: a few bytes can declare a huge picture.
  static bool loadImage(tinygltf::Image* image, const int index, std::string* err,
                        std::string* warn, int width, int height, const unsigned char* bytes,
                        int size, void* user) {
    int w = 0, h = 0, channels = 0;
    if (stbi_info_from_memory(bytes, size, &w, &h, &channels) && !isTextureSize(w, h)) {
      *err = "image " + std::to_string(index) + ": an image of " + std::to_string(w) + " x " +
             std::to_string(h) + " texels is larger than a texture may be (" +
             std::to_string(kMaxTextureSide) + " a side, " + std::to_string(kMaxTextureTexels) +
             " in all)";
      return false;
    }
    return tinygltf::LoadImageData(image, index, err, warn, width, height, bytes, size, user);
  }
  // Under --side-files-under, each buffer's and image's URI (as tinygltf
  // decodes it) is resolved by the one check of side files, naming its index.
  void checkSideFiles(std::string_view json, const std::string& folder) const {
    if (files_.under.empty()) return;
    const auto document = nlohmann::json::parse(json, nullptr, false);
    if (!document.is_object()) return;  // tinygltf says what is wrong with it
    for (const char* kind : {"buffers", "images"}) {
      const auto found = document.find(kind);
      if (found == document.end() || !found->is_array()) continue;
      for (size_t i = 0; i < found->size(); ++i) {
        const auto& item = (*found)[i];
        if (!item.is_object() || !item.contains("uri") || !item["uri"].is_string()) continue;
        const std::string uri = item["uri"];
        if (tinygltf::IsDataURI(uri)) continue;
        resolveSideFile(tinygltf::dlib::urldecode(uri), folder, files_.under,
                        path() + ": " + std::string(kind).substr(0, std::strlen(kind) - 1) + " " +
                            std::to_string(i));
      }
    }
  }
  // Buffers and images by URI: regular files only (tinygltf's own would wait
  // on a FIFO forever). Under --side-files-under only those beneath it, so
  // that tinygltf's look in the current folder finds nothing outside.
  static bool fileExists(const std::string& path, void* files) {
    const std::string& under = static_cast<const Files*>(files)->under;
    return under.empty() ? ::access(path.c_str(), F_OK) == 0 : isSideFileUnder(path, under);
  }
  static bool readWholeFile(std::vector<unsigned char>* out, std::string* err,
                            const std::string& path, void* files) {
    Files& f = *static_cast<Files*>(files);
    try {
      out->clear();
      // Checked as it is opened: a symlink or FIFO swapped in since fileExists is refused.
      const int fd = openSideFile(path, f.under, path);
      f.read.push_back(path);
      try {
        readDescriptorInChunks(
            fd, path, [&](const char* data, size_t n) { out->insert(out->end(), data, data + n); });
      } catch (...) {
        ::close(fd);
        throw;
      }
      ::close(fd);
      return true;
    } catch (const Error& e) {
      *err = e.what();
      return false;
    }
  }
  static std::string keepPath(const std::string& path, void*) { return path; }
  static bool refuseWrite(std::string* err, const std::string&, const std::vector<unsigned char>&,
                          void*) {
    *err = "a reader writes no file";
    return false;
  }
  static Matrix identity() { return {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}; }
  static std::string trim(std::string s) {
    while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
    return s;
  }

  void visit(int index, const Matrix& parent, int depth) {
    if (index < 0 || size_t(index) >= model_.nodes.size())
      throwInputError(path() + ": node " + std::to_string(index) + " does not exist");
    if (onPath_[size_t(index)])
      throwInputError(path() + ": node " + std::to_string(index) + " lies on a cycle");
    // A node of several parents (instancing, against the spec but written by exporters) is drawn
    // once per path: n levels of two parents are 2^n paths, so the paths are counted.
    if (++instances_ > kMaxInstances)
      throwInputError(path() + ": node " + std::to_string(index) + ": more than " +
                      std::to_string(kMaxInstances) +
                      " node and primitive instances (nodes shared by several parents multiply)");
    visited_[size_t(index)] = true;
    if (depth > 64)
      throwInputError(path() + ": node " + std::to_string(index) +
                      ": nodes nested more than 64 deep");
    const tinygltf::Node& node = model_.nodes[size_t(index)];
    const Matrix m = multiply(parent, localMatrix(node));
    if (node.mesh >= 0) {
      if (size_t(node.mesh) >= model_.meshes.size())
        throwInputError(path() + ": node " + std::to_string(index) + ": no mesh " +
                        std::to_string(node.mesh));
      const tinygltf::Mesh& mesh = model_.meshes[size_t(node.mesh)];
      for (size_t p = 0; p < mesh.primitives.size(); ++p)
        addDraw(mesh.primitives[p], m, node.mesh, int(p));
    }
    onPath_[size_t(index)] = true;
    for (int child : node.children) visit(child, m, depth + 1);
    onPath_[size_t(index)] = false;
  }

  void addDraw(const tinygltf::Primitive& primitive, const Matrix& m, int mesh, int index) {
    if (++instances_ > kMaxInstances)
      throwInputError(path() + ": mesh " + std::to_string(mesh) + ": more than " +
                      std::to_string(kMaxInstances) +
                      " node and primitive instances (nodes shared by several parents multiply)");
    Draw d;
    d.where = path() + ": mesh " + std::to_string(mesh) + " primitive " + std::to_string(index);
    d.matrix = m;
    d.mode = primitive.mode < 0 ? TINYGLTF_MODE_TRIANGLES : primitive.mode;
    if (d.mode != TINYGLTF_MODE_TRIANGLES && d.mode != TINYGLTF_MODE_TRIANGLE_STRIP &&
        d.mode != TINYGLTF_MODE_TRIANGLE_FAN) {
      warnings_.push_back(d.where + ": points or lines (mode " + std::to_string(d.mode) +
                          ") have no surface; skipped");
      return;
    }
    const auto attribute = [&](const char* name) {
      const auto found = primitive.attributes.find(name);
      return found == primitive.attributes.end() ? -1 : found->second;
    };
    if (const auto draco = primitive.extensions.find("KHR_draco_mesh_compression");
        draco != primitive.extensions.end()) {
      // Decoded once, however many nodes draw it.
      auto& decoded = dracoOf_[{mesh, index}];
      if (!decoded.first) {
        decodeDraco(draco->second, d);
        decoded = {d.decodedAttributes, d.decodedCorners};
      }
      useDraco(decoded.first, decoded.second, d);
      if (colour_) addColour(primitive, attribute, d);
      draws_.push_back(std::move(d));
      return;
    }
    if (attribute("POSITION") < 0) throwInputError(d.where + ": no POSITION attribute");
    d.positions = AccessorView(model_, attribute("POSITION"), d.where + " POSITION");
    if (d.positions.components() != 3) throwInputError(d.where + ": POSITION is not a VEC3");
    if (primitive.indices >= 0) {
      d.indices = AccessorView(model_, primitive.indices, d.where + " indices");
      // Anything else (floats, signed values) converts to no index, or to one C++ leaves undefined.
      const int type = d.indices.componentType();
      if (d.indices.components() != 1 || (type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
                                          type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
                                          type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT))
        throwInputError(d.where + " indices: accessor " + std::to_string(primitive.indices) +
                        ": indices must be SCALAR unsigned bytes, shorts or ints");
      d.indexed = true;
    }
    if (colour_) addColour(primitive, attribute, d);
    draws_.push_back(std::move(d));
  }

  // The view of attribute `name`: decoded from Draco, or the primitive's accessor; false without
  // it.
  template <typename Attribute>
  bool viewOf(const Attribute& attribute, const Draw& d, const std::string& name,
              AccessorView& view) const {
    if (d.decodedAttributes) {
      const auto found = d.decodedAttributes->find(name);
      if (found == d.decodedAttributes->end()) return false;
      const int components = name == "POSITION" ? 3 : name.starts_with("TEXCOORD") ? 2 : 4;
      view =
          AccessorView(found->second.data(), found->second.size() / size_t(components), components);
      return true;
    }
    if (attribute(name.c_str()) < 0) return false;
    view = AccessorView(model_, attribute(name.c_str()), d.where + " " + name);
    return true;
  }

  // KHR_draco_mesh_compression: the primitive's bufferView decoded, its attributes by their Draco
  // ids.
  void decodeDraco(const tinygltf::Value& extension, Draw& d) {
    const std::string at = d.where + ": KHR_draco_mesh_compression";
    const tinygltf::Value& viewIndex = extension.Get("bufferView");
    const tinygltf::Value& ids = extension.Get("attributes");
    if (!viewIndex.IsInt() || !ids.IsObject())
      throwInputError(at + ": no bufferView or attributes");
    const std::span<const unsigned char> bytes = viewBytes(model_, viewIndex.GetNumberAsInt(), at);
    draco::DecoderBuffer buffer;
    buffer.Init(reinterpret_cast<const char*>(bytes.data()), bytes.size());
    draco::Decoder decoder;
    auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
    if (!decoded.ok()) throwInputError(at + ": " + decoded.status().error_msg_string());
    const std::unique_ptr<draco::Mesh> mesh = std::move(decoded).value();
    d.decodedAttributes = std::make_shared<std::map<std::string, std::vector<float>>>();
    for (const std::string& name : ids.Keys()) {
      const tinygltf::Value& id = ids.Get(name);
      const draco::PointAttribute* a =
          id.IsInt() ? mesh->GetAttributeByUniqueId(uint32_t(id.GetNumberAsInt())) : nullptr;
      if (!a) throwInputError(at + ": attribute " + name + " names no Draco attribute");
      const int components = name == "POSITION" ? 3 : name.starts_with("TEXCOORD") ? 2 : 4;
      std::vector<float>& values = (*d.decodedAttributes)[name];
      values.assign(size_t(mesh->num_points()) * size_t(components), 1.0f);  // a missing alpha is 1
      const int8_t read = int8_t(std::min<int>(components, a->num_components()));
      for (uint32_t p = 0; p < mesh->num_points(); ++p)
        if (!a->ConvertValue<float>(a->mapped_index(draco::PointIndex(p)), read,
                                    &values[size_t(p) * size_t(components)]))
          throwInputError(at + ": attribute " + name + " of point " + std::to_string(p) +
                          " cannot be read");
    }
    if (!d.decodedAttributes->count("POSITION")) throwInputError(at + ": no POSITION attribute");
    d.decodedCorners = std::make_shared<std::vector<uint32_t>>();
    for (uint32_t f = 0; f < mesh->num_faces(); ++f)
      for (int k = 0; k < 3; ++k)
        d.decodedCorners->push_back(mesh->face(draco::FaceIndex(f))[k].value());
  }

  void useDraco(std::shared_ptr<std::map<std::string, std::vector<float>>> attributes,
                std::shared_ptr<std::vector<uint32_t>> corners, Draw& d) const {
    d.decodedAttributes = std::move(attributes);
    d.decodedCorners = std::move(corners);
    const std::vector<float>& positions = d.decodedAttributes->at("POSITION");
    d.positions = AccessorView(positions.data(), positions.size() / 3, 3);
    d.indices = AccessorView(d.decodedCorners->data(), d.decodedCorners->size());
    d.indexed = true;
    d.mode = TINYGLTF_MODE_TRIANGLES;
  }

  template <typename Attribute>
  void addColour(const tinygltf::Primitive& primitive, const Attribute& attribute, Draw& d) {
    if (viewOf(attribute, d, "COLOR_0", d.colours)) {
      if (d.colours.components() < 3)
        throwInputError(d.where + ": COLOR_0 is neither a VEC3 nor a VEC4");
      if (d.colours.count() != d.positions.count())
        throwInputError(d.where + ": COLOR_0 has " + std::to_string(d.colours.count()) +
                        " colours for " + std::to_string(d.positions.count()) + " vertices");
      d.hasColours = d.coloured = true;
    }
    if (primitive.material >= 0) {
      if (size_t(primitive.material) >= model_.materials.size())
        throwInputError(d.where + ": no material " + std::to_string(primitive.material));
      const tinygltf::PbrMetallicRoughness& pbr =
          model_.materials[size_t(primitive.material)].pbrMetallicRoughness;
      for (size_t k = 0; k < 3 && k < pbr.baseColorFactor.size(); ++k)
        d.factor[k] = float(std::clamp(pbr.baseColorFactor[k], 0.0, 1.0));
      d.coloured = true;
      if (pbr.baseColorTexture.index >= 0) {
        int texCoord = pbr.baseColorTexture.texCoord;
        if (const auto found = pbr.baseColorTexture.extensions.find("KHR_texture_transform");
            found != pbr.baseColorTexture.extensions.end())
          readTextureTransform(found->second, d, texCoord);
        const std::string set = "TEXCOORD_" + std::to_string(texCoord);
        if (!viewOf(attribute, d, set, d.texCoords))
          throwInputError(d.where + ": its material has a texture but no " + set);
        if (d.texCoords.components() != 2 || d.texCoords.count() != d.positions.count())
          throwInputError(d.where + ": " + set + " is not one VEC2 per vertex");
        d.texture = textureOf(pbr.baseColorTexture.index, d.where);
      }
    }
    anyColour_ |= d.coloured;
  }

  // KHR_texture_transform: uv' = T * R * S * uv, and its texCoord. R turns counter-clockwise in
  // glTF's v-down space: the matrix Khronos' TextureTransformTest and Blender's and Babylon's
  // readers agree on, not the README's listing (glTF issue 1563).
  void readTextureTransform(const tinygltf::Value& ext, Draw& d, int& texCoord) const {
    const std::string at = d.where + ": KHR_texture_transform";
    auto number = [&](const tinygltf::Value& v, double otherwise) {
      if (!v.IsNumber() && !v.IsInt()) return otherwise;
      const double x = v.GetNumberAsDouble();
      if (!std::isfinite(x)) throwInputError(at + ": a value is NaN or infinite");
      return x;
    };
    const tinygltf::Value &offset = ext.Get("offset"), &scale = ext.Get("scale");
    const double ox = offset.IsArray() ? number(offset.Get(0), 0) : 0,
                 oy = offset.IsArray() ? number(offset.Get(1), 0) : 0,
                 sx = scale.IsArray() ? number(scale.Get(0), 1) : 1,
                 sy = scale.IsArray() ? number(scale.Get(1), 1) : 1,
                 r = number(ext.Get("rotation"), 0);
    d.uvTransform = {std::cos(r) * sx,  std::sin(r) * sy, ox,
                     -std::sin(r) * sx, std::cos(r) * sy, oy};
    if (ext.Get("texCoord").IsInt()) texCoord = ext.Get("texCoord").GetNumberAsInt();
  }

  int32_t textureOf(int index, const std::string& where) {
    if (const auto found = textureIndex_.find(index); found != textureIndex_.end())
      return found->second;
    if (size_t(index) >= model_.textures.size())
      throwInputError(where + ": no texture " + std::to_string(index));
    const tinygltf::Texture& t = model_.textures[size_t(index)];
    const std::string at =
        path() + ": texture " + std::to_string(index) + " (image " + std::to_string(t.source) + ")";
    if (t.source < 0 || size_t(t.source) >= model_.images.size())
      throwInputError(at + ": no such image");
    const tinygltf::Image& image = model_.images[size_t(t.source)];
    if (image.width <= 0 || image.height <= 0 || image.component < 3 ||
        (image.bits != 8 && image.bits != 16) ||
        image.image.size() != size_t(image.width) * size_t(image.height) * size_t(image.component) *
                                  size_t(image.bits / 8))
      // tinygltf only warns of an image it could not read: its words say why (a missing file).
      throwInputError(
          at +
          (image.uri.empty() || image.uri.starts_with("data:") ? std::string() : " " + image.uri) +
          ": the image could not be read or decoded" +
          (loadWarning_.empty() ? "" : " (" + loadWarning_ + ")"));
    TextureRef ref;
    ref.path = image.uri.empty() ? path() : image.uri;
    ref.place = at;
    if (t.sampler >= 0 && size_t(t.sampler) < model_.samplers.size())
      ref.wrapU = wrapOf(model_.samplers[size_t(t.sampler)].wrapS),
      ref.wrapV = wrapOf(model_.samplers[size_t(t.sampler)].wrapT);
    auto rgb = std::make_shared<std::vector<float>>(size_t(image.width) * size_t(image.height) * 3);
    const size_t texels = size_t(image.width) * size_t(image.height);
    for (size_t i = 0; i < texels; ++i)
      for (size_t k = 0; k < 3; ++k) {
        const size_t at8 = i * size_t(image.component) + k;
        const float code =
            image.bits == 8
                ? image.image[at8] / 255.0f
                : float(uint16_t(image.image[2 * at8] | image.image[2 * at8 + 1] << 8)) / 65535.0f;
        (*rgb)[i * 3 + k] = srgbToLinear(code);  // glTF's baseColorTexture is sRGB
      }
    ref.decoded = rgb;
    ref.width = image.width, ref.height = image.height;
    textures_.push_back(std::move(ref));
    return textureIndex_[index] = int32_t(textures_.size() - 1);
  }

  void emit(const Draw& d, uint64_t t, std::vector<Triangle>& out) {
    uint64_t corner[3];
    if (d.mode == TINYGLTF_MODE_TRIANGLES)
      corner[0] = 3 * t, corner[1] = 3 * t + 1, corner[2] = 3 * t + 2;
    else if (d.mode == TINYGLTF_MODE_TRIANGLE_FAN)
      corner[0] = 0, corner[1] = t + 1, corner[2] = t + 2;
    else if (t % 2 == 0)
      corner[0] = t, corner[1] = t + 1, corner[2] = t + 2;
    else
      corner[0] = t + 1, corner[1] = t, corner[2] = t + 2;
    uint64_t vertex[3];
    Triangle tri;
    for (int k = 0; k < 3; ++k) {
      vertex[k] = d.indexed ? uint64_t(d.indices.get(corner[k], 0)) : corner[k];
      if (vertex[k] >= d.positions.count()) {
        if (skipBad_) return void(++skipped_);
        throwInputError(d.where + ": triangle " + std::to_string(t) + ": vertex index " +
                        std::to_string(vertex[k]) + " out of range (" +
                        std::to_string(d.positions.count()) + " vertices)");
      }
      tri.v[k] = transform(d.matrix, {d.positions.get(vertex[k], 0), d.positions.get(vertex[k], 1),
                                      d.positions.get(vertex[k], 2)});
    }
    if (!isFinite(tri)) {
      if (skipBad_) return void(++skipped_);
      throwInputError(d.where + ": triangle " + std::to_string(t) + ": NaN or infinite coordinate");
    }
    out.push_back(tri);
    if (!anyColour_) return;
    SurfaceColour s;
    s.coloured = d.coloured;
    s.texture = d.texture;
    for (int k = 0; k < 3; ++k) {
      for (int c = 0; c < 3; ++c) {
        const double value = d.hasColours ? d.colours.get(vertex[k], c) : 1.0;
        if (!std::isfinite(value))  // std::clamp would pass a NaN on as the colour
          throwInputError(d.where + ": vertex " + std::to_string(vertex[k]) +
                          ": COLOR_0 is NaN or infinite");
        s.corner[size_t(k)][size_t(c)] = d.factor[size_t(c)] * float(std::clamp(value, 0.0, 1.0));
      }
      if (d.texture >= 0) {
        const double tu = d.texCoords.get(vertex[k], 0), tv = d.texCoords.get(vertex[k], 1);
        const std::array<double, 6>& m = d.uvTransform;
        const float u = float(m[0] * tu + m[1] * tv + m[2]),
                    v = float(1 - (m[3] * tu + m[4] * tv + m[5]));  // glTF's v runs down the image
        if (!std::isfinite(u) || !std::isfinite(v))
          throwInputError(d.where + ": vertex " + std::to_string(vertex[k]) +
                          ": texture coordinate is NaN or infinite");
        s.uv[size_t(k)] = {u, v};
      }
    }
    colours_.push_back(s);
  }

  tinygltf::Model model_;
  static constexpr uint64_t kMaxInstances = uint64_t{1} << 20;
  uint64_t instances_ = 0;     // nodes visited and primitives drawn, each once per path
  std::vector<bool> visited_;  // per node: reached at least once
  std::string loadWarning_;    // tinygltf's
  std::vector<bool> onPath_;   // per node: on the path being walked
  bool colour_, skipBad_;
  // What tinygltf's file callbacks read and write: where side files must lie
  // (ReadOptions::sideFilesUnder), and the buffers and images read.
  struct Files {
    std::string under;
    std::vector<std::string> read;
  } files_;
  bool anyColour_ = false;
  std::vector<Draw> draws_;
  size_t draw_ = 0;
  uint64_t triangle_ = 0;
  uint64_t skipped_ = 0;
  std::vector<std::string> warnings_;
  std::vector<SurfaceColour> colours_;
  std::vector<TextureRef> textures_;
  std::map<int, int32_t> textureIndex_;
  std::map<std::pair<int, int>,
           std::pair<std::shared_ptr<std::map<std::string, std::vector<float>>>,
                     std::shared_ptr<std::vector<uint32_t>>>>
      dracoOf_;  // by mesh and primitive
};

}  // namespace

std::unique_ptr<TriangleStream> openGltfStream(const MeshSource& source,
                                               const ReadOptions& options) {
  return std::make_unique<GltfTriangleStream>(source, options);
}

}  // namespace svodag
