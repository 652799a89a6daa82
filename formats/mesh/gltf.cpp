// glTF 2.0 (.gltf with its buffers and images, .glb) through tinygltf
// (Debian's libtinygltf, docs/colour.md says why): the triangles of every
// mesh instance of the default scene, moved by their nodes' transforms, and
// their colours: baseColorFactor times COLOR_0 times baseColorTexture at
// TEXCOORD_n. Only the JSON is held in memory (its size bounded by the
// memory budget): the buffers are mapped from their files (a .glb's BIN
// chunk in place) and read through the mapping, so a model larger than
// memory streams. The JSON is parsed once, here, and its objects handed to
// tinygltf's own parsers (the header's implementation is in this file); the
// buffers and images, which tinygltf would copy into memory, are read here.
// Debian's header-only route (its README.Debian): the implementation in
// this file, stb_image from libstb for the images, nlohmann-json for the JSON.
// Before tinygltf, which declares it under hidden visibility.
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_NO_STB_IMAGE_WRITE
#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <span>
#include <tuple>

#include <draco/compression/decode.h>
#include <draco/mesh/mesh.h>

#include "core/error.h"
#include "formats/file_io.h"
#include "formats/file_mapping.h"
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

// A .glb's JSON and BIN chunks, each checked to lie inside the file and the GLB's own length
// (any u32 a header gives, without overflow). `bin` stays empty without a BIN chunk;
// `warning` says when the BIN chunk was found right after an unpadded JSON chunk.
struct GlbChunks {
  std::string_view json, bin;
  std::string warning;
};
GlbChunks splitGlb(std::string_view glb, const std::string& path) {
  auto word = [&](size_t at) {
    uint32_t w = 0;
    std::memcpy(&w, glb.data() + at, 4);
    return uint64_t{w};
  };
  if (glb.size() < 20 || glb.substr(0, 4) != "glTF")
    throwInputError(path + ": not a binary glTF (.glb): no glTF header");
  if (word(4) != 2)
    throwInputError(path + ": GLB version " + std::to_string(word(4)) + " (this reader reads 2)");
  const uint64_t length = word(8);
  if (length > glb.size() || length < 20)
    throwInputError(path + ": the GLB header's length " + std::to_string(length) +
                    " is not that of the file (" + std::to_string(glb.size()) + " bytes)");
  const uint64_t jsonLength = word(12);
  if (word(16) != 0x4E4F534A || jsonLength > length - 20)
    throwInputError(path + ": the GLB's first chunk is no JSON chunk within its " +
                    std::to_string(length) + " bytes");
  GlbChunks chunks{glb.substr(20, jsonLength), {}};
  const auto binChunkAt = [&](uint64_t at) {
    return at + 8 <= length && word(at + 4) == 0x004E4942;
  };
  uint64_t binAt = 20 + (jsonLength + 3) / 4 * 4;  // chunks start 4-byte aligned
  // Exporters that leave the JSON unpadded (trimesh's cube.glb and pins.glb) put the BIN chunk
  // right after it; "BIN\0" cannot match itself 1 to 3 bytes along, so either place is sure.
  if (!binChunkAt(binAt) && binAt != 20 + jsonLength && binChunkAt(20 + jsonLength)) {
    binAt = 20 + jsonLength;
    chunks.warning = path + ": the GLB's BIN chunk starts at byte " + std::to_string(binAt) +
                     ", not on a 4-byte boundary (its JSON chunk is not padded); read there";
  }
  if (binChunkAt(binAt)) {
    const uint64_t binLength = word(binAt);
    if (binLength > length - binAt - 8)
      throwInputError(path + ": the GLB's BIN chunk of " + std::to_string(binLength) +
                      " bytes runs past its " + std::to_string(length) + " bytes");
    chunks.bin = glb.substr(binAt + 8, binLength);
  }
  return chunks;
}

WrapMode wrapOf(int mode) {
  return mode == TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE     ? WrapMode::Clamp
         : mode == TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT ? WrapMode::Mirror
                                                         : WrapMode::Repeat;
}

// The model as tinygltf parses it, with its buffers' bytes, which are read here (mapped from
// their files, or decoded from data: URIs) rather than copied into tinygltf's Buffer::data.
struct Gltf {
  tinygltf::Model model;
  std::vector<std::span<const unsigned char>> buffers;
};

// The bytes of buffer view `index`, checked to lie inside its buffer (without overflow: offsets
// and lengths are any u64 the JSON gives).
std::span<const unsigned char> viewBytes(const Gltf& gltf, int index, const std::string& at) {
  if (index < 0 || size_t(index) >= gltf.model.bufferViews.size())
    throwInputError(at + ": no buffer view " + std::to_string(index));
  const tinygltf::BufferView& view = gltf.model.bufferViews[size_t(index)];
  if (view.buffer < 0 || size_t(view.buffer) >= gltf.buffers.size())
    throwInputError(at + ": buffer view " + std::to_string(index) + " has no buffer");
  const std::span<const unsigned char> buffer = gltf.buffers[size_t(view.buffer)];
  if (view.byteLength > buffer.size() || view.byteOffset > buffer.size() - view.byteLength)
    throwInputError(at + ": buffer view " + std::to_string(index) + " lies outside its buffer");
  return buffer.subspan(view.byteOffset, view.byteLength);
}

// An accessor's elements, checked against its buffer view. A sparse accessor is read through
// its indices (checked to increase, as the spec says) by binary search: nothing is decoded, so
// it costs no memory however many elements it has.
class AccessorView {
 public:
  AccessorView() = default;
  AccessorView(const Gltf& gltf, int index, const std::string& where);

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
    if (sparse_) return sparseGet(i, c);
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
      default:  // TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT
        return load(uint32_t{});
    }
  }

 private:
  static constexpr size_t kMaxSparseZeros = size_t{1} << 26;
  struct Sparse;

  double sparseGet(size_t i, int c) const;

  // Views `count_` elements of `type_` x `components_` at `byteOffset` in buffer view `viewIndex`,
  // checked to fit without overflow.
  void bind(const Gltf& gltf, int viewIndex, uint64_t byteOffset, const std::string& at) {
    const std::span<const unsigned char> bytes = viewBytes(gltf, viewIndex, at);
    const tinygltf::BufferView& view = gltf.model.bufferViews[size_t(viewIndex)];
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
  std::shared_ptr<const Sparse> sparse_;
};

struct AccessorView::Sparse {
  AccessorView base;  // no elements: zeros
  AccessorView indices, values;
};

AccessorView::AccessorView(const Gltf& gltf, int index, const std::string& where) {
  const tinygltf::Model& model = gltf.model;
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
    bind(gltf, a.bufferView, a.byteOffset, at);
    return;
  }
  // Without a buffer view the base is zeros, of any count a few bytes declare: bounded.
  if (a.bufferView < 0 && count_ > kMaxSparseZeros / size_t(std::max(components_, 1)))
    throwInputError(at + ": a sparse accessor of " + std::to_string(count_) +
                    " elements without a buffer view (at most " + std::to_string(kMaxSparseZeros) +
                    " values of zeros)");
  auto sparse = std::make_shared<Sparse>();
  if (a.bufferView >= 0) {
    sparse->base = *this;
    sparse->base.bind(gltf, a.bufferView, a.byteOffset, at);
  }
  const auto& s = a.sparse;
  if (s.count < 0 || s.indices.byteOffset < 0 || s.values.byteOffset < 0)
    throwInputError(at + ": a negative sparse count or offset");
  const int indexType = s.indices.componentType;
  if (indexType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
      indexType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
      indexType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
    throwInputError(at + ": sparse indices must be unsigned bytes, shorts or ints");
  AccessorView& indices = sparse->indices;
  AccessorView& values = sparse->values;
  indices.components_ = 1, indices.type_ = indexType, indices.count_ = size_t(s.count);
  indices.bind(gltf, s.indices.bufferView, uint64_t(s.indices.byteOffset), at + " sparse indices");
  values.components_ = components_, values.type_ = type_, values.normalized_ = normalized_;
  values.count_ = size_t(s.count);
  values.bind(gltf, s.values.bufferView, uint64_t(s.values.byteOffset), at + " sparse values");
  for (size_t k = 0; k < size_t(s.count); ++k) {
    const uint64_t element = uint64_t(indices.get(k, 0));
    if (element >= count_)
      throwInputError(at + ": sparse index " + std::to_string(k) + " is " +
                      std::to_string(element) + ", past its " + std::to_string(count_) +
                      " elements");
    if (k > 0 && element <= uint64_t(indices.get(k - 1, 0)))
      throwInputError(at + ": sparse index " + std::to_string(k) + " is " +
                      std::to_string(element) + ", not above the one before it");
  }
  sparse_ = std::move(sparse);
}

double AccessorView::sparseGet(size_t i, int c) const {
  size_t low = 0, high = sparse_->indices.count();  // the first index >= i lies in [low, high]
  while (low < high) {
    const size_t middle = low + (high - low) / 2;
    if (uint64_t(sparse_->indices.get(middle, 0)) < i)
      low = middle + 1;
    else
      high = middle;
  }
  if (low < sparse_->indices.count() && uint64_t(sparse_->indices.get(low, 0)) == i)
    return sparse_->values.get(low, c);
  return sparse_->base.count() ? sparse_->base.get(i, c) : 0.0;
}

// One primitive of one mesh, read once however many nodes draw it: its triangles in order.
struct Part {
  std::string where;  // "model.glb: mesh 0 primitive 1"
  bool drawn = true;  // false: points or lines, which have no surface
  int mode = TINYGLTF_MODE_TRIANGLES;
  AccessorView positions, indices, colours, texCoords;
  std::vector<AccessorView> targets;  // each morph target's POSITION displacements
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

// A part drawn by one node: its world matrix and its morph weights.
struct Draw {
  const Part* part = nullptr;
  Matrix matrix;
  const std::vector<double>* weights = nullptr;  // the node's, or its mesh's default
};

Matrix identity() { return {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}; }

// The mesh instances of a scene, one at a time: a depth-first walk of its node graph that holds
// only the path it is on (at most kMaxDepth nodes), so that a node shared by a million parents
// costs no memory per instance. Checks what it walks: nodes and meshes that exist, no cycle, the
// depth, and the instances (nodes and primitives counted once per path) a walk may make.
class SceneWalk {
 public:
  static constexpr int kMaxDepth = 64;
  static constexpr uint64_t kMaxInstances = uint64_t{1} << 20;

  SceneWalk(const tinygltf::Model& model, std::vector<int> roots, std::string path)
      : model_(model),
        roots_(std::move(roots)),
        path_(std::move(path)),
        onPath_(model.nodes.size(), false),
        visited_(model.nodes.size(), false) {}

  // The next primitive to draw: its mesh and primitive index, world matrix and weights; false
  // once the walk is done.
  bool next(int& mesh, int& primitive, Matrix& matrix, const std::vector<double>*& weights) {
    while (true) {
      if (stack_.empty()) {
        if (root_ >= roots_.size()) return false;
        push(roots_[root_++], identity());
        continue;
      }
      Frame& f = stack_.back();
      const tinygltf::Node& node = model_.nodes[size_t(f.node)];
      if (node.mesh >= 0 && f.primitive < model_.meshes[size_t(node.mesh)].primitives.size()) {
        count(path_ + ": mesh " + std::to_string(node.mesh));
        mesh = node.mesh, primitive = int(f.primitive++);
        // A skinned mesh is drawn in its bind pose: the spec has its node's transform ignored.
        matrix = node.skin >= 0 ? identity() : f.matrix;
        weights = node.weights.empty() ? &model_.meshes[size_t(node.mesh)].weights : &node.weights;
        return true;
      }
      if (f.child < node.children.size()) {
        const int child = node.children[f.child++];
        push(child, f.matrix);
        continue;
      }
      onPath_[size_t(f.node)] = false;
      stack_.pop_back();
    }
  }

  bool visited(size_t node) const { return visited_[node]; }

 private:
  struct Frame {
    int node;
    Matrix matrix;
    size_t child = 0, primitive = 0;  // the next of each to walk
  };

  void push(int index, const Matrix& parent) {
    if (index < 0 || size_t(index) >= model_.nodes.size())
      throwInputError(path_ + ": node " + std::to_string(index) + " does not exist");
    if (onPath_[size_t(index)])
      throwInputError(path_ + ": node " + std::to_string(index) + " lies on a cycle");
    // A node of several parents (instancing, against the spec but written by exporters) is drawn
    // once per path: n levels of two parents are 2^n paths, so the paths are counted.
    count(path_ + ": node " + std::to_string(index));
    visited_[size_t(index)] = true;
    if (stack_.size() > size_t(kMaxDepth))
      throwInputError(path_ + ": node " + std::to_string(index) + ": nodes nested more than " +
                      std::to_string(kMaxDepth) + " deep");
    const tinygltf::Node& node = model_.nodes[size_t(index)];
    if (node.skin >= 0 && size_t(node.skin) >= model_.skins.size())
      throwInputError(path_ + ": node " + std::to_string(index) + ": no skin " +
                      std::to_string(node.skin));
    if (node.mesh >= 0 && size_t(node.mesh) >= model_.meshes.size())
      throwInputError(path_ + ": node " + std::to_string(index) + ": no mesh " +
                      std::to_string(node.mesh));
    onPath_[size_t(index)] = true;
    stack_.push_back({index, multiply(parent, localMatrix(node))});
  }

  void count(const std::string& at) {
    if (++instances_ > kMaxInstances)
      throwInputError(at + ": more than " + std::to_string(kMaxInstances) +
                      " node and primitive instances (nodes shared by several parents multiply)");
  }

  const tinygltf::Model& model_;
  std::vector<int> roots_;
  std::string path_;
  size_t root_ = 0;
  std::vector<Frame> stack_;
  std::vector<bool> onPath_, visited_;
  uint64_t instances_ = 0;
};

class GltfTriangleStream final : public TriangleStream {
 public:
  GltfTriangleStream(const MeshSource& source, const ReadOptions& options)
      : TriangleStream(source.path),
        colour_(options.colour),
        skipBad_(options.skipBad),
        under_(options.sideFilesUnder),
        budget_(std::max<uint64_t>(options.vertexMemoryBudget, kMinJsonBudget)),
        textureBudget_(options.textureBudget) {
    load(source);
  }

  size_t next(std::vector<Triangle>& out, size_t max) override {
    out.clear();
    colours_.clear();
    while (out.size() < max) {
      if (!draw_.part || triangle_ >= draw_.part->triangleCount()) {
        if (!nextDraw()) break;
        continue;
      }
      emit(draw_, triangle_++, out);
      if (++sinceRelease_ >= kReleaseEvery) releasePages();
    }
    if (out.empty()) throwIfChanged();  // the end: what was read is what the files hold
    return out.size();
  }

  uint64_t skippedTriangles() const override { return skipped_; }
  std::vector<std::string> warnings() const override { return warnings_; }
  const std::vector<SurfaceColour>* colours() const override {
    return anyColour_ ? &colours_ : nullptr;
  }
  std::vector<TextureRef> textures() const override { return textures_; }
  std::vector<std::string> filesRead() const override { return filesRead_; }

 private:
  // The JSON is parsed into memory: its text, its values and the model's objects may each take
  // at most the reader's share of --memory (ReadOptions::vertexMemoryBudget), and at least this.
  static constexpr uint64_t kMinJsonBudget = uint64_t{1} << 20;
  // What one parsed JSON value costs, about: itself, its object's or array's share, its key.
  static constexpr uint64_t kBytesPerJsonValue = 128;
  // Triangles between two looks at the mappings: their pages are handed back when the buffers
  // together are larger than the budget, and the files are checked for a change.
  static constexpr uint64_t kReleaseEvery = uint64_t{1} << 18;
  // Distinct .bin files a glTF may name: each stays mapped, with a descriptor, while it is read
  // (a thousand ran out of descriptors under the usual `ulimit -n` of 1024, and more of
  // FileMapping's 16 384 slots: an I/O error). Half the usual descriptors leaves the rest.
  static constexpr size_t kMaxBufferFiles = 512;

  void load(const MeshSource& source) {
    const bool binary =
        source.path.size() >= 4 && (source.path.compare(source.path.size() - 4, 4, ".glb") == 0 ||
                                    source.path.compare(source.path.size() - 4, 4, ".GLB") == 0);
    file_ = std::make_unique<MappedFile>(source);
    mapped_ = !source.bytes;
    if (!source.bytes) folder_ = std::filesystem::path(source.path).parent_path().string();
    const std::string_view bytes(file_->begin(), file_->size());
    const GlbChunks chunks = binary ? splitGlb(bytes, path()) : GlbChunks{bytes, {}, {}};
    if (!chunks.warning.empty()) warnings_.push_back(chunks.warning);
    const std::string_view json = chunks.json;
    if (json.size() > budget_)
      throwInputError(path() + ": its JSON" + (binary ? " chunk" : "") + " is " +
                      std::to_string(json.size()) + " bytes, more than the " +
                      std::to_string(budget_) +
                      " a glTF's JSON may have under this memory budget (a quarter of --memory; "
                      "buffers belong in .bin files or the GLB's BIN chunk, which are mapped)");
    if (const size_t at = tooDeepAt(json); at != std::string_view::npos)
      throwInputError(path() + ": JSON" + (binary ? " chunk" : "") + " byte " + std::to_string(at) +
                      ": nested deeper than " + std::to_string(kMaxJsonDepth) +
                      " arrays and objects");
    {
      nlohmann::json document;
      // A value takes tens of bytes however short its text ("{}" is 3): the values are counted
      // as they are parsed, and the parse stops at the budget's worth.
      const uint64_t maxValues = budget_ / kBytesPerJsonValue;
      uint64_t values = 0;
      bool tooMany = false;
      const auto count = [&](int, nlohmann::json::parse_event_t event, nlohmann::json&) {
        if (event != nlohmann::json::parse_event_t::object_end &&
            event != nlohmann::json::parse_event_t::array_end && ++values > maxValues)
          tooMany = true;
        if (tooMany) throw std::length_error("too many values");
        return true;
      };
      try {
        document = nlohmann::json::parse(json.begin(), json.end(), count);
      } catch (const std::exception& e) {
        if (tooMany)
          throwInputError(path() + ": its JSON holds more than " + std::to_string(maxValues) +
                          " values, which in memory (about " + std::to_string(kBytesPerJsonValue) +
                          " bytes each) would be more than the " + std::to_string(budget_) +
                          " bytes of this memory budget (a quarter of --memory)");
        throwInputError(path() + ": " + e.what());
      }
      file_->throwIfChanged();
      if (!binary) file_.reset();  // a .gltf's mapping is its JSON: parsed
      parse(document, binary, chunks.bin);
    }  // the JSON's values are freed: the model holds what is read
    checkRequiredExtensions();
    const tinygltf::Model& model = gltf_.model;
    const int scene = model.defaultScene >= 0 ? model.defaultScene : 0;
    std::vector<int> roots;
    if (model.scenes.empty()) {
      // No scene: every root node (each child is drawn under its parent only).
      std::vector<bool> isChild(model.nodes.size(), false);
      for (const tinygltf::Node& node : model.nodes)
        for (int child : node.children)
          if (child >= 0 && size_t(child) < isChild.size()) isChild[size_t(child)] = true;
      for (size_t n = 0; n < model.nodes.size(); ++n)
        if (!isChild[n]) roots.push_back(int(n));
    } else {
      if (size_t(scene) >= model.scenes.size())
        throwInputError(path() + ": scene " + std::to_string(scene) + " does not exist");
      roots = model.scenes[size_t(scene)].nodes;
    }
    // A first walk reads every part drawn and checks every instance: errors come before the
    // first triangle, as they did when the instances were listed.
    SceneWalk check(model, roots, path());
    int mesh = 0, primitive = 0;
    Matrix matrix;
    const std::vector<double>* weights = nullptr;
    while (check.next(mesh, primitive, matrix, weights))
      checkDraw(partOf(mesh, primitive), weights);
    if (model.scenes.empty())
      // Nodes that are all someone's child lie on a cycle: an error.
      for (size_t n = 0; n < model.nodes.size(); ++n)
        if (!check.visited(n)) {
          SceneWalk cycle(model, {int(n)}, path());
          while (cycle.next(mesh, primitive, matrix, weights)) {
          }
          throwInputError(path() + ": node " + std::to_string(n) + " lies on a cycle");
        }
    walk_ = std::make_unique<SceneWalk>(model, std::move(roots), path());
    for (const FileMapping& m : sideMappings_) mappedBytes_ += m.size();
    if (binary && mapped_) mappedBytes_ += file_->size();
  }

  // The JSON's objects through tinygltf's own parsers, in the order its LoadFromString takes
  // them; the buffers and images here, whose bytes it would copy. Cameras, animations, skins
  // and lights draw no triangle: not read.
  void parse(const nlohmann::json& v, bool binary, std::string_view bin) {
    tinygltf::Model& model = gltf_.model;
    if (!v.is_object()) throwInputError(path() + ": Root element is not a JSON object");
    const auto asset = v.find("asset");
    if (asset == v.end() || !asset->is_object())
      throwInputError(path() + ": \"asset\" object not found in .gltf or not an object type");
    // glTF 1.0 keeps its objects in dictionaries: read as 2.0 it drew nothing ("no triangles").
    const auto version = asset->find("version");
    if (version == asset->end() || !version->is_string() ||
        version->get<std::string>().substr(0, 2) != "2.")
      throwInputError(path() + ": glTF version " +
                      (version == asset->end() ? std::string("missing")
                       : version->is_string()  ? version->get<std::string>()
                                               : version->dump()) +
                      " (asset.version; this reader reads glTF 2: convert the file, e.g. with "
                      "glTF-Pipeline or Blender)");
    checkJsonKinds(v);
    std::string err;
    auto each = [&](const char* member, const auto& parseOne) {
      const auto found = v.find(member);
      if (found == v.end()) return;
      for (size_t i = 0; i < found->size(); ++i) {
        const nlohmann::json& o = (*found)[i];
        if (!o.is_object())
          throwInputError(path() + ": " + member + " " + std::to_string(i) +
                          " is not a JSON object");
        if (!parseOne(o, i)) throwInputError(path() + ": " + trim(err));
      }
    };
    auto chargeArray = [&](const char* member, uint64_t bytes) {
      if (const auto found = v.find(member); found != v.end() && found->is_array())
        charge(member, found->size(), bytes);
    };
    // Each of `member` parsed by tinygltf's `parseOne(&item, o)` onto the end of `list`.
    auto eachInto = [&](const char* member, auto& list, const auto& parseOne) {
      using Item = typename std::remove_reference_t<decltype(list)>::value_type;
      chargeArray(member, sizeof(Item));
      each(member, [&](const nlohmann::json& o, size_t) {
        Item item;
        if (!parseOne(&item, o)) return false;
        list.push_back(std::move(item));
        return true;
      });
    };
    if (const auto found = v.find("extensionsRequired"); found != v.end() && found->is_array())
      for (const nlohmann::json& name : *found)
        model.extensionsRequired.push_back(name.is_string() ? name.get<std::string>() : "");
    chargeArray("buffers", sizeof(tinygltf::Buffer) + sizeof(std::span<const unsigned char>));
    each("buffers",
         [&](const nlohmann::json& o, size_t i) { return readBuffer(o, i, binary, bin); });
    eachInto("bufferViews", model.bufferViews, [&](auto* x, const nlohmann::json& o) {
      return tinygltf::ParseBufferView(x, &err, o, false);
    });
    eachInto("accessors", model.accessors, [&](auto* x, const nlohmann::json& o) {
      return tinygltf::ParseAccessor(x, &err, o, false);
    });
    eachInto("meshes", model.meshes, [&](auto* x, const nlohmann::json& o) {
      return tinygltf::ParseMesh(x, &model, &err, o, false);
    });
    eachInto("nodes", model.nodes, [&](auto* x, const nlohmann::json& o) {
      return tinygltf::ParseNode(x, &err, o, false);
    });
    chargeArray("scenes", sizeof(tinygltf::Scene));
    each("scenes", [&](const nlohmann::json& o, size_t) {
      tinygltf::Scene scene;
      tinygltf::ParseIntegerArrayProperty(&scene.nodes, &err, o, "nodes", false);
      model.scenes.push_back(std::move(scene));
      return true;
    });
    if (const auto found = v.find("scene"); found != v.end() && found->is_number_integer())
      model.defaultScene = found->get<int>();
    // A skin's joints only pose the mesh: drawn in its bind pose, a skin is counted, not read.
    if (const auto found = v.find("skins"); found != v.end() && found->is_array())
      model.skins.resize(found->size());
    if (!colour_) return;  // without colour no material, texture or image is read
    eachInto("materials", model.materials, [&](auto* x, const nlohmann::json& o) {
      return tinygltf::ParseMaterial(x, &err, o, false);
    });
    chargeArray("images", sizeof(tinygltf::Image));
    each("images", [&](const nlohmann::json& o, size_t i) {
      // Where its bytes are; decoded when a texture drawn uses it (textureOf).
      tinygltf::Image image;
      const auto uri = o.find("uri"), view = o.find("bufferView");
      if ((uri != o.end()) == (view != o.end()))
        throwInputError(path() + ": image " + std::to_string(i) +
                        ": has not one of a uri and a bufferView");
      if (uri != o.end() && !uri->is_string())
        throwInputError(path() + ": image " + std::to_string(i) + ": its uri is no string");
      if (view != o.end() && !view->is_number_integer())
        throwInputError(path() + ": image " + std::to_string(i) + ": its bufferView is no index");
      if (uri != o.end()) image.uri = uri->get<std::string>();
      // Confined side files are checked all at once, as buffers are, used or not.
      if (!image.uri.empty() && !tinygltf::IsDataURI(image.uri))
        resolveSideFile(tinygltf::dlib::urldecode(image.uri), folder_, under_,
                        path() + ": image " + std::to_string(i));
      if (view != o.end()) image.bufferView = view->get<int>();
      model.images.push_back(std::move(image));
      return true;
    });
    eachInto("textures", model.textures, [&](auto* x, const nlohmann::json& o) {
      return tinygltf::ParseTexture(x, &err, o, false, folder_);
    });
    eachInto("samplers", model.samplers, [&](auto* x, const nlohmann::json& o) {
      return tinygltf::ParseSampler(x, &err, o, false);
    });
  }

  // The members the geometry and the base colour are read from, each of the JSON kind the spec
  // gives it: tinygltf's parsers take one of another kind (primitives as an object, a texture
  // index of -1, pbrMetallicRoughness as an array) as absent, and drew or coloured nothing.
  void checkJsonKinds(const nlohmann::json& v) const {
    using Json = nlohmann::json;
    enum class Kind { Array, Object, Index, Number };
    const auto kindName = [](Kind k) {
      return k == Kind::Array    ? "a JSON array"
             : k == Kind::Object ? "a JSON object"
             : k == Kind::Index  ? "an index (a whole number from 0)"
                                 : "a number";
    };
    const auto is = [](const Json& j, Kind k) {
      return k == Kind::Array    ? j.is_array()
             : k == Kind::Object ? j.is_object()
             : k == Kind::Index
                 ? j.is_number_unsigned() || (j.is_number_float() && j.get<double>() >= 0 &&
                                              j.get<double>() == std::floor(j.get<double>()))
                 : j.is_number();
    };
    // `o`'s member `key` is absent or of `kind`; returns it, or nullptr.
    const auto member = [&](const Json& o, const char* key, Kind kind,
                            const std::string& at) -> const Json* {
      const auto found = o.find(key);
      if (found == o.end()) return nullptr;
      if (!is(*found, kind))
        throwInputError(path() + ": " + at + (at.empty() ? "" : ": ") + key + " is not " +
                        kindName(kind));
      return &*found;
    };
    // Each object of the array `key` (whose objects are each a `name`), named "AT NAME I".
    const auto items = [&](const Json& o, const char* key, const char* name, const std::string& at,
                           const auto& each) {
      if (const Json* list = member(o, key, Kind::Array, at))
        for (size_t i = 0; i < list->size(); ++i) {
          const std::string item = (at.empty() ? "" : at + " ") + name + " " + std::to_string(i);
          if (!(*list)[i].is_object())
            throwInputError(path() + ": " + item + " is not a JSON object");
          each((*list)[i], item);
        }
    };
    const auto indices = [&](const Json& o, const char* key, const std::string& at) {
      if (const Json* list = member(o, key, Kind::Array, at))
        for (size_t i = 0; i < list->size(); ++i)
          if (!is((*list)[i], Kind::Index))
            throwInputError(path() + ": " + at + ": " + key + " " + std::to_string(i) + " is not " +
                            kindName(Kind::Index));
    };
    for (const char* top :
         {"buffers", "bufferViews", "accessors", "meshes", "nodes", "scenes", "skins"})
      member(v, top, Kind::Array, "");
    member(v, "scene", Kind::Index, "");
    items(v, "meshes", "mesh", "", [&](const Json& mesh, const std::string& at) {
      items(mesh, "primitives", "primitive", at,
            [&](const Json& primitive, const std::string& pat) {
              if (const Json* attributes = member(primitive, "attributes", Kind::Object, pat))
                for (const auto& [name, index] : attributes->items())
                  if (!is(index, Kind::Index))
                    throwInputError(path() + ": " + pat + ": attribute " + name + " is not " +
                                    kindName(Kind::Index));
              for (const char* key : {"indices", "mode", "material"})
                member(primitive, key, Kind::Index, pat);
              member(primitive, "targets", Kind::Array, pat);
            });
    });
    items(v, "nodes", "node", "", [&](const Json& node, const std::string& at) {
      for (const char* key : {"mesh", "skin"}) member(node, key, Kind::Index, at);
      indices(node, "children", at);
      for (const char* key : {"matrix", "translation", "rotation", "scale", "weights"})
        member(node, key, Kind::Array, at);
    });
    items(v, "scenes", "scene", "",
          [&](const Json& scene, const std::string& at) { indices(scene, "nodes", at); });
    items(v, "accessors", "accessor", "", [&](const Json& accessor, const std::string& at) {
      for (const char* key : {"bufferView", "byteOffset"}) member(accessor, key, Kind::Index, at);
    });
    items(v, "bufferViews", "buffer view", "", [&](const Json& view, const std::string& at) {
      for (const char* key : {"buffer", "byteOffset", "byteLength", "byteStride"})
        member(view, key, Kind::Index, at);
    });
    if (!colour_) return;
    for (const char* top : {"materials", "textures", "images", "samplers"})
      member(v, top, Kind::Array, "");
    items(v, "materials", "material", "", [&](const Json& material, const std::string& at) {
      const Json* pbr = member(material, "pbrMetallicRoughness", Kind::Object, at);
      if (!pbr) return;
      const std::string pat = at + ": pbrMetallicRoughness";
      member(*pbr, "baseColorFactor", Kind::Array, pat);
      const Json* texture = member(*pbr, "baseColorTexture", Kind::Object, pat);
      if (!texture) return;
      const std::string tat = pat + ": baseColorTexture";
      for (const char* key : {"index", "texCoord"}) member(*texture, key, Kind::Index, tat);
      if (const Json* extensions = member(*texture, "extensions", Kind::Object, tat))
        member(*extensions, "KHR_texture_transform", Kind::Object, tat + ": extensions");
    });
    items(v, "textures", "texture", "", [&](const Json& texture, const std::string& at) {
      for (const char* key : {"source", "sampler"}) member(texture, key, Kind::Index, at);
    });
  }

  // `count` objects of `member` of `bytes` each join the model (a material of tinygltf's takes
  // 2 KB, its JSON "{}" 3 bytes): refused when the model would outgrow the budget.
  void charge(const char* member, uint64_t count, uint64_t bytes) {
    modelBytes_ += count * bytes;
    if (modelBytes_ > budget_)
      throwInputError(path() + ": its " + std::to_string(count) + " " + member + " take " +
                      std::to_string(count * bytes) +
                      " bytes in memory, which with the rest of "
                      "the model is more than the " +
                      std::to_string(budget_) +
                      " bytes of this memory budget (a quarter of --memory)");
  }

  // Buffer `i`: a GLB's BIN chunk (no uri), a data: URI decoded, or a file mapped.
  bool readBuffer(const nlohmann::json& o, size_t i, bool binary, std::string_view bin) {
    const std::string at = path() + ": buffer " + std::to_string(i);
    const auto length = o.find("byteLength");
    if (length == o.end() || !length->is_number_unsigned())
      throwInputError(at + ": no byteLength (a count of bytes)");
    const uint64_t byteLength = length->get<uint64_t>();
    const auto uri = o.find("uri");
    if (uri != o.end() && !uri->is_string()) throwInputError(at + ": its uri is no string");
    gltf_.model.buffers.emplace_back();  // its bytes are gltf_.buffers[i]
    if (uri == o.end()) {
      if (!binary || bin.data() == nullptr)
        throwInputError(at + ": no uri" + (binary ? ", and the GLB has no BIN chunk" : ""));
      if (byteLength > bin.size())
        throwInputError(at + ": its byteLength " + std::to_string(byteLength) +
                        " is more than the GLB's BIN chunk of " + std::to_string(bin.size()) +
                        " bytes");
      gltf_.buffers.emplace_back(reinterpret_cast<const unsigned char*>(bin.data()), byteLength);
      return true;
    }
    const std::string& name = uri->get_ref<const std::string&>();
    if (tinygltf::IsDataURI(name)) {
      std::string mime;
      std::vector<unsigned char>& bytes = decodedBuffers_.emplace_back();
      if (!tinygltf::DecodeDataURI(&bytes, mime, name, byteLength, true))
        throwInputError(at + ": its data: URI is not base64 of its byteLength " +
                        std::to_string(byteLength) + " bytes");
      gltf_.buffers.emplace_back(bytes.data(), bytes.size());
      return true;
    }
    const std::string file = resolveSideFile(tinygltf::dlib::urldecode(name), folder_, under_, at);
    // Each file mapped once, however many buffers name it: a mapping is a descriptor and one of
    // FileMapping's slots, which thousands of buffers of one .bin would use up.
    auto mapped = mappingOf_.find(file);
    if (mapped == mappingOf_.end()) {
      if (sideMappings_.size() == kMaxBufferFiles)
        throwInputError(at + ": side file " + file + ": more than " +
                        std::to_string(kMaxBufferFiles) +
                        " distinct buffer files (each is a mapping and a descriptor held while "
                        "the glTF is read)");
      const int fd = openSideFile(file, under_, at);
      struct stat info {};
      ::fstat(fd, &info);
      try {
        sideMappings_.push_back(info.st_size > 0 ? FileMapping(fd, uint64_t(info.st_size), file)
                                                 : FileMapping());
      } catch (...) {
        ::close(fd);
        throw;
      }
      ::close(fd);  // the mapping keeps a descriptor of its own
      filesRead_.push_back(file);
      mapped = mappingOf_.emplace(file, sideMappings_.size() - 1).first;
    }
    const FileMapping& mapping = sideMappings_[mapped->second];
    if (mapping.size() != byteLength)
      throwInputError(at + ": side file " + file + ": " + std::to_string(mapping.size()) +
                      " bytes, not its byteLength " + std::to_string(byteLength));
    gltf_.buffers.emplace_back(mapping.data(), byteLength);
    return true;
  }

  // An extension a file requires changes what its bytes mean (compressed buffers, instances,
  // textures in other containers): one this reader does not apply would give a silently wrong
  // mesh, so it is refused. Material extensions leave the geometry and the base colour alone,
  // and lights draw nothing.
  void checkRequiredExtensions() const {
    static const std::set<std::string> applied = {"KHR_draco_mesh_compression",
                                                  "KHR_mesh_quantization", "KHR_texture_transform",
                                                  "KHR_lights_punctual"};
    for (const std::string& name : gltf_.model.extensionsRequired) {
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

  static std::string trim(std::string s) {
    while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
    std::replace(s.begin(), s.end(), '\n', ';');  // one line in a message
    return s;
  }

  // The next part to draw from the walk; false at the end.
  bool nextDraw() {
    int mesh = 0, primitive = 0;
    while (walk_->next(mesh, primitive, draw_.matrix, draw_.weights)) {
      draw_.part = &parts_.at({mesh, primitive});
      triangle_ = 0;
      if (draw_.part->drawn) return true;
    }
    draw_.part = nullptr;
    return false;
  }

  // Checks the morph weights a node gives its part's targets.
  void checkDraw(const Part& part, const std::vector<double>* weights) const {
    if (!part.drawn || weights->empty() || part.targets.empty()) return;
    if (weights->size() != part.targets.size())
      throwInputError(part.where + ": " + std::to_string(weights->size()) + " morph weights for " +
                      std::to_string(part.targets.size()) + " morph targets");
  }

  // The mapped buffers' pages go back when they are more than the budget: the walk reads them
  // again from the page cache if it needs them. And a file changed meanwhile is an error.
  void releasePages() {
    sinceRelease_ = 0;
    if (mappedBytes_ > budget_) {
      for (const FileMapping& m : sideMappings_)
        ::madvise(const_cast<uint8_t*>(m.data()), m.size(), MADV_DONTNEED);
      if (file_ && mapped_ && file_->size() > 0)
        ::madvise(const_cast<char*>(file_->begin()), file_->size(), MADV_DONTNEED);
    }
    throwIfChanged();
  }
  void throwIfChanged() const {
    for (const FileMapping& m : sideMappings_) m.throwIfChanged();
    if (file_) file_->throwIfChanged();
  }

  // Mesh `mesh`'s primitive `index`, read the first time a node draws it.
  const Part& partOf(int mesh, int index) {
    const auto found = parts_.find({mesh, index});
    if (found != parts_.end()) return found->second;
    Part& d = parts_[{mesh, index}];
    const tinygltf::Primitive& primitive =
        gltf_.model.meshes[size_t(mesh)].primitives[size_t(index)];
    d.where = path() + ": mesh " + std::to_string(mesh) + " primitive " + std::to_string(index);
    d.mode = primitive.mode < 0 ? TINYGLTF_MODE_TRIANGLES : primitive.mode;
    if (d.mode != TINYGLTF_MODE_TRIANGLES && d.mode != TINYGLTF_MODE_TRIANGLE_STRIP &&
        d.mode != TINYGLTF_MODE_TRIANGLE_FAN) {
      warnings_.push_back(d.where + ": points or lines (mode " + std::to_string(d.mode) +
                          ") have no surface; skipped");
      d.drawn = false;
      return d;
    }
    const auto attribute = [&](const char* name) {
      const auto found = primitive.attributes.find(name);
      return found == primitive.attributes.end() ? -1 : found->second;
    };
    if (const auto draco = primitive.extensions.find("KHR_draco_mesh_compression");
        draco != primitive.extensions.end()) {
      if (!primitive.targets.empty())
        throwInputError(d.where +
                        ": morph targets of a KHR_draco_mesh_compression primitive are "
                        "not supported");
      decodeDraco(draco->second, d);
      useDraco(d);
      if (colour_) addColour(primitive, attribute, d);
      return d;
    }
    if (attribute("POSITION") < 0) throwInputError(d.where + ": no POSITION attribute");
    d.positions = AccessorView(gltf_, attribute("POSITION"), d.where + " POSITION");
    if (d.positions.components() != 3) throwInputError(d.where + ": POSITION is not a VEC3");
    if (primitive.indices >= 0) {
      d.indices = AccessorView(gltf_, primitive.indices, d.where + " indices");
      // Anything else (floats, signed values) converts to no index, or to one C++ leaves undefined.
      const int type = d.indices.componentType();
      if (d.indices.components() != 1 || (type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
                                          type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
                                          type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT))
        throwInputError(d.where + " indices: accessor " + std::to_string(primitive.indices) +
                        ": indices must be SCALAR unsigned bytes, shorts or ints");
      d.indexed = true;
    }
    // Morph targets: POSITION plus each target's displacement times its weight.
    for (size_t t = 0; t < primitive.targets.size(); ++t) {
      AccessorView& target = d.targets.emplace_back();
      const auto found = primitive.targets[t].find("POSITION");
      if (found == primitive.targets[t].end()) continue;  // it moves no position
      const std::string at = d.where + " morph target " + std::to_string(t) + " POSITION";
      target = AccessorView(gltf_, found->second, at);
      if (target.components() != 3 || target.count() != d.positions.count())
        throwInputError(at + ": not one VEC3 per vertex");
    }
    if (colour_) addColour(primitive, attribute, d);
    return d;
  }
  // The view of attribute `name`: decoded from Draco, or the primitive's accessor; false without
  // it.
  template <typename Attribute>
  bool viewOf(const Attribute& attribute, const Part& d, const std::string& name,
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
    view = AccessorView(gltf_, attribute(name.c_str()), d.where + " " + name);
    return true;
  }

  // KHR_draco_mesh_compression: the primitive's bufferView decoded, its attributes by their Draco
  // ids.
  void decodeDraco(const tinygltf::Value& extension, Part& d) {
    const std::string at = d.where + ": KHR_draco_mesh_compression";
    const tinygltf::Value& viewIndex = extension.Get("bufferView");
    const tinygltf::Value& ids = extension.Get("attributes");
    if (!viewIndex.IsInt() || !ids.IsObject())
      throwInputError(at + ": no bufferView or attributes");
    const std::span<const unsigned char> bytes = viewBytes(gltf_, viewIndex.GetNumberAsInt(), at);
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

  void useDraco(Part& d) const {
    const std::vector<float>& positions = d.decodedAttributes->at("POSITION");
    d.positions = AccessorView(positions.data(), positions.size() / 3, 3);
    d.indices = AccessorView(d.decodedCorners->data(), d.decodedCorners->size());
    d.indexed = true;
    d.mode = TINYGLTF_MODE_TRIANGLES;
  }

  template <typename Attribute>
  void addColour(const tinygltf::Primitive& primitive, const Attribute& attribute, Part& d) {
    if (viewOf(attribute, d, "COLOR_0", d.colours)) {
      if (d.colours.components() < 3)
        throwInputError(d.where + ": COLOR_0 is neither a VEC3 nor a VEC4");
      if (d.colours.count() != d.positions.count())
        throwInputError(d.where + ": COLOR_0 has " + std::to_string(d.colours.count()) +
                        " colours for " + std::to_string(d.positions.count()) + " vertices");
      d.hasColours = d.coloured = true;
    }
    if (primitive.material >= 0) {
      if (size_t(primitive.material) >= gltf_.model.materials.size())
        throwInputError(d.where + ": no material " + std::to_string(primitive.material));
      const tinygltf::PbrMetallicRoughness& pbr =
          gltf_.model.materials[size_t(primitive.material)].pbrMetallicRoughness;
      // The spec bounds the factor to [0, 1]: past it the file is invalid, not to be clamped.
      for (size_t k = 0; k < 3 && k < pbr.baseColorFactor.size(); ++k) {
        const double value = pbr.baseColorFactor[k];
        if (!isColourFraction(value))
          throwColourOutside(d.where + ": material " + std::to_string(primitive.material) +
                                 ": baseColorFactor[" + std::to_string(k) + "]",
                             value);
        d.factor[k] = float(std::clamp(value, 0.0, 1.0));
      }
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
  void readTextureTransform(const tinygltf::Value& ext, Part& d, int& texCoord) const {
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
    if (size_t(index) >= gltf_.model.textures.size())
      throwInputError(where + ": no texture " + std::to_string(index));
    const tinygltf::Texture& t = gltf_.model.textures[size_t(index)];
    const std::string at =
        path() + ": texture " + std::to_string(index) + " (image " + std::to_string(t.source) + ")";
    if (t.source < 0 || size_t(t.source) >= gltf_.model.images.size())
      throwInputError(at + ": no such image");
    WrapMode wrapU = WrapMode::Repeat, wrapV = WrapMode::Repeat;
    if (t.sampler >= 0 && size_t(t.sampler) < gltf_.model.samplers.size())
      wrapU = wrapOf(gltf_.model.samplers[size_t(t.sampler)].wrapS),
      wrapV = wrapOf(gltf_.model.samplers[size_t(t.sampler)].wrapT);
    // One texture per image and wrap mode, as an MTL's: the textures of one image (a thousand
    // materials' each) were each decoded and held, a thousand times its texels.
    const auto same = textureOfImage_.find({t.source, wrapU, wrapV});
    if (same != textureOfImage_.end()) return textureIndex_[index] = same->second;
    TextureRef ref;
    ref.place = at;
    ref.wrapU = wrapU, ref.wrapV = wrapV;
    // Another wrap of an image decoded already: its texels, shared (the least key of the image).
    if (const auto decoded = textureOfImage_.lower_bound({t.source, WrapMode{}, WrapMode{}});
        decoded != textureOfImage_.end() && std::get<0>(decoded->first) == t.source) {
      const TextureRef& first = textures_[size_t(decoded->second)];
      ref.path = first.path, ref.decoded = first.decoded;
      ref.width = first.width, ref.height = first.height;
      return addTexture(std::move(ref), index, t.source);
    }
    const tinygltf::Image image = decodeImage(t.source, at);
    ref.path = image.uri.empty() ? path() : image.uri;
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
    return addTexture(std::move(ref), index, t.source);
  }

  int32_t addTexture(TextureRef ref, int index, int source) {
    const int32_t slot = int32_t(textures_.size());
    textureOfImage_[{source, ref.wrapU, ref.wrapV}] = slot;
    textures_.push_back(std::move(ref));
    return textureIndex_[index] = slot;
  }

  void emit(const Draw& draw, uint64_t t, std::vector<Triangle>& out) {
    const Part& d = *draw.part;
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
      Point3 p{d.positions.get(vertex[k], 0), d.positions.get(vertex[k], 1),
               d.positions.get(vertex[k], 2)};
      for (size_t m = 0; m < d.targets.size() && m < draw.weights->size(); ++m)
        if (d.targets[m].count() > 0 && (*draw.weights)[m] != 0)
          for (int c = 0; c < 3; ++c)
            p[size_t(c)] += (*draw.weights)[m] * d.targets[m].get(vertex[k], c);
      tri.v[k] = transform(draw.matrix, p);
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
        // The spec's range; past it (0..255 written as floats) the clamp was silently wrong.
        if (!isColourFraction(value))
          throwColourOutside(d.where + ": vertex " + std::to_string(vertex[k]) + ": COLOR_0",
                             value);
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

  // Image `index` decoded (stb_image through tinygltf's LoadImageData, as tinygltf would): from
  // its buffer view, its data: URI, or its file, mapped. Its size is read before it is decoded:
  // a few bytes can declare a huge picture.
  tinygltf::Image decodeImage(int index, const std::string& at) {
    tinygltf::Image image = gltf_.model.images[size_t(index)];
    std::span<const unsigned char> bytes;
    std::vector<unsigned char> decoded;
    FileMapping mapping;
    if (image.bufferView >= 0) {
      bytes = viewBytes(gltf_, image.bufferView, at);
    } else if (tinygltf::IsDataURI(image.uri)) {
      std::string mime;
      if (!tinygltf::DecodeDataURI(&decoded, mime, image.uri, 0, false))
        throwInputError(at + ": its data: URI is not base64");
      bytes = decoded;
      image.uri.clear();  // the texture is the glTF's own
    } else {
      const std::string file =
          resolveSideFile(tinygltf::dlib::urldecode(image.uri), folder_, under_, at);
      int fd = -1;
      try {
        fd = openSideFile(file, under_, at);
      } catch (const Error& e) {  // missing, or no regular file
        throwInputError(at + " " + image.uri + ": the image could not be read or decoded (" +
                        e.what() + ")");
      }
      struct stat info {};
      ::fstat(fd, &info);
      try {
        if (info.st_size > 0) mapping = FileMapping(fd, uint64_t(info.st_size), file);
      } catch (...) {
        ::close(fd);
        throw;
      }
      ::close(fd);
      filesRead_.push_back(file);
      bytes = {mapping.data(), mapping.size()};
    }
    if (bytes.size() > size_t(std::numeric_limits<int>::max()))
      throwInputError(at + ": an image of " + std::to_string(bytes.size()) +
                      " bytes (stb_image reads at most 2 GiB)");
    const int size = int(bytes.size());
    int w = 0, h = 0, channels = 0;
    if (stbi_info_from_memory(bytes.data(), size, &w, &h, &channels)) {
      if (!isTextureSize(w, h))
        throwInputError(at + ": an image of " + std::to_string(w) + " x " + std::to_string(h) +
                        " texels is larger than a texture may be (" +
                        std::to_string(kMaxTextureSide) + " a side, " +
                        std::to_string(kMaxTextureTexels) + " in all)");
      // The textures' share of --memory, as an MTL's images are held to it: a PNG of 800 KB
      // declaring 16384 x 16384 texels was decoded whole (4.2 GB) under --memory 64M.
      if (textureBytes(w, h) > textureBudget_.bytes - std::min(decodedBytes_, textureBudget_.bytes))
        throwTexturePastBudget(at, textureSizeWords(w, h), decodedBytes_, textureBudget_);
    }
    std::string err, warn;
    const bool ok = size > 0 && tinygltf::LoadImageData(&image, index, &err, &warn, 0, 0,
                                                        bytes.data(), size, nullptr);
    mapping.throwIfChanged();
    if (ok) decodedBytes_ += textureBytes(image.width, image.height);
    if (!ok || image.width <= 0 || image.height <= 0 || image.component < 3 ||
        (image.bits != 8 && image.bits != 16) ||
        image.image.size() != size_t(image.width) * size_t(image.height) * size_t(image.component) *
                                  size_t(image.bits / 8))
      throwInputError(at + (image.uri.empty() ? std::string() : " " + image.uri) +
                      ": the image could not be read or decoded" +
                      (err.empty() ? "" : " (" + trim(err) + ")"));
    return image;
  }

  bool colour_, skipBad_;
  std::string under_;   // ReadOptions::sideFilesUnder: where side files must lie
  uint64_t budget_;     // bytes: the most JSON parsed, and of buffers kept mapped resident
  std::string folder_;  // what the file's URIs are relative to
  std::unique_ptr<MappedFile> file_;       // the .glb (its BIN chunk), or the .gltf while parsed
  bool mapped_ = false;                    // file_ is a mapping, not bytes in memory (the fuzzer's)
  std::vector<FileMapping> sideMappings_;  // the .bin buffers' files
  std::map<std::string, size_t> mappingOf_;                 // by path: its index in sideMappings_
  std::vector<std::vector<unsigned char>> decodedBuffers_;  // the data: URIs
  uint64_t mappedBytes_ = 0;
  uint64_t modelBytes_ = 0;  // what the model's objects take, about
  uint64_t sinceRelease_ = 0;
  Gltf gltf_;
  std::vector<std::string> filesRead_;         // the buffers and images read, as opened
  std::map<std::pair<int, int>, Part> parts_;  // by mesh and primitive
  std::unique_ptr<SceneWalk> walk_;
  Draw draw_;
  uint64_t triangle_ = 0;
  bool anyColour_ = false;
  uint64_t skipped_ = 0;
  std::vector<std::string> warnings_;
  std::vector<SurfaceColour> colours_;
  std::vector<TextureRef> textures_;
  std::map<int, int32_t> textureIndex_;  // glTF texture -> textures_
  std::map<std::tuple<int, WrapMode, WrapMode>, int32_t> textureOfImage_;  // image, wraps -> slot
  TextureBudget textureBudget_;  // ReadOptions::textureBudget
  uint64_t decodedBytes_ = 0;    // textureBytes() of the images decoded
};

}  // namespace

std::unique_ptr<TriangleStream> openGltfStream(const MeshSource& source,
                                               const ReadOptions& options) {
  return std::make_unique<GltfTriangleStream>(source, options);
}

}  // namespace svodag
