#include "formats/mesh/mesh.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include "core/error.h"
#include "formats/file_io.h"

namespace svodag {

namespace {

[[noreturn]] void inputError(const std::string& where, const std::string& fault) {
  throw Error(ErrorKind::Input, where + ": " + fault);
}

std::string lowerExtension(const std::string& path) {
  const auto dot = path.find_last_of('.');
  std::string ext = dot == std::string::npos ? "" : path.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

std::ifstream openInput(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(ErrorKind::Io, path + ": cannot open for reading: " + std::strerror(errno));
  return in;
}

void checkVertex(const std::array<double, 3>& v, const std::string& path, uint64_t index) {
  for (double c : v)
    if (!std::isfinite(c)) inputError(path, "vertex " + std::to_string(index) + " has a NaN or infinite coordinate");
}

// Fan-triangulates one polygon after checking its indices.
void addPolygon(TriangleMesh& mesh, const std::vector<int64_t>& polygon, const std::string& path, uint64_t face) {
  if (polygon.size() < 3) inputError(path, "face " + std::to_string(face) + ": " + std::to_string(polygon.size()) + " vertices, a face needs 3");
  for (int64_t i : polygon)
    if (i < 0 || static_cast<uint64_t>(i) >= mesh.vertices.size())
      inputError(path, "face " + std::to_string(face) + ": vertex index " + std::to_string(i) + " out of range (" +
                           std::to_string(mesh.vertices.size()) + " vertices)");
  for (size_t k = 1; k + 1 < polygon.size(); ++k)
    mesh.triangles.push_back({uint32_t(polygon[0]), uint32_t(polygon[k]), uint32_t(polygon[k + 1])});
}

// --- PLY ---------------------------------------------------------------------

enum class PlyType { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

bool parsePlyType(const std::string& name, PlyType& type) {
  static const std::pair<const char*, PlyType> names[] = {
      {"char", PlyType::Int8},     {"int8", PlyType::Int8},      {"uchar", PlyType::UInt8},   {"uint8", PlyType::UInt8},
      {"short", PlyType::Int16},   {"int16", PlyType::Int16},    {"ushort", PlyType::UInt16}, {"uint16", PlyType::UInt16},
      {"int", PlyType::Int32},     {"int32", PlyType::Int32},    {"uint", PlyType::UInt32},   {"uint32", PlyType::UInt32},
      {"float", PlyType::Float32}, {"float32", PlyType::Float32}, {"double", PlyType::Float64}, {"float64", PlyType::Float64}};
  for (const auto& [n, t] : names)
    if (name == n) {
      type = t;
      return true;
    }
  return false;
}

size_t plyTypeSize(PlyType t) {
  switch (t) {
    case PlyType::Int8: case PlyType::UInt8: return 1;
    case PlyType::Int16: case PlyType::UInt16: return 2;
    case PlyType::Int32: case PlyType::UInt32: case PlyType::Float32: return 4;
    case PlyType::Float64: return 8;
  }
  return 0;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::Float32;
  bool isList = false;
  PlyType countType = PlyType::UInt8;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyEncoding { Ascii, BinaryLittle, BinaryBig };

// Reads one scalar of a PLY body, ASCII or binary, and says where it failed.
class PlyBodyReader {
 public:
  PlyBodyReader(std::ifstream& in, PlyEncoding encoding, std::string path) : in_(in), encoding_(encoding), path_(std::move(path)) {}

  double read(PlyType type, const std::string& place) {
    if (encoding_ == PlyEncoding::Ascii) {
      std::string token;
      if (!(in_ >> token)) inputError(path_, place + ": the file ends early");
      char* end = nullptr;
      const double v = std::strtod(token.c_str(), &end);
      if (end == token.c_str() || *end != '\0') inputError(path_, place + ": '" + token + "' is not a number");
      return v;
    }
    unsigned char raw[8];
    const size_t size = plyTypeSize(type);
    const auto offset = static_cast<uint64_t>(in_.tellg());
    if (!in_.read(reinterpret_cast<char*>(raw), static_cast<std::streamsize>(size)))
      inputError(path_, place + ": the file is truncated at byte " + std::to_string(offset));
    if (encoding_ == PlyEncoding::BinaryBig) std::reverse(raw, raw + size);
    switch (type) {
      case PlyType::Int8: { int8_t v; std::memcpy(&v, raw, 1); return v; }
      case PlyType::UInt8: return raw[0];
      case PlyType::Int16: { int16_t v; std::memcpy(&v, raw, 2); return v; }
      case PlyType::UInt16: { uint16_t v; std::memcpy(&v, raw, 2); return v; }
      case PlyType::Int32: { int32_t v; std::memcpy(&v, raw, 4); return v; }
      case PlyType::UInt32: { uint32_t v; std::memcpy(&v, raw, 4); return v; }
      case PlyType::Float32: { float v; std::memcpy(&v, raw, 4); return v; }
      case PlyType::Float64: { double v; std::memcpy(&v, raw, 8); return v; }
    }
    return 0;
  }

 private:
  std::ifstream& in_;
  PlyEncoding encoding_;
  std::string path_;
};

}  // namespace

TriangleMesh readPly(const std::string& path) {
  std::ifstream in = openInput(path);
  std::string line;
  int lineNumber = 0;
  auto where = [&] { return path + ":" + std::to_string(lineNumber); };
  if (!std::getline(in, line) || (line != "ply" && line != "ply\r")) inputError(path + ":1", "not a PLY file (no 'ply' line)");
  lineNumber = 1;
  PlyEncoding encoding = PlyEncoding::Ascii;
  bool sawFormat = false;
  std::vector<PlyElement> elements;
  for (;;) {
    if (!std::getline(in, line)) inputError(where(), "the header has no end_header line");
    ++lineNumber;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    if (keyword == "end_header") break;
    if (keyword == "comment" || keyword == "obj_info" || keyword.empty()) continue;
    if (keyword == "format") {
      std::string format, version;
      words >> format >> version;
      if (format == "ascii") encoding = PlyEncoding::Ascii;
      else if (format == "binary_little_endian") encoding = PlyEncoding::BinaryLittle;
      else if (format == "binary_big_endian") encoding = PlyEncoding::BinaryBig;
      else inputError(where(), "unknown format '" + format + "'");
      sawFormat = true;
    } else if (keyword == "element") {
      PlyElement e;
      if (!(words >> e.name >> e.count)) inputError(where(), "expected 'element NAME COUNT'");
      elements.push_back(e);
    } else if (keyword == "property") {
      if (elements.empty()) inputError(where(), "property before any element");
      PlyProperty p;
      std::string type;
      words >> type;
      if (type == "list") {
        std::string countType, itemType;
        words >> countType >> itemType >> p.name;
        p.isList = true;
        if (!parsePlyType(countType, p.countType) || !parsePlyType(itemType, p.type))
          inputError(where(), "unknown list types '" + countType + " " + itemType + "'");
      } else {
        words >> p.name;
        if (!parsePlyType(type, p.type)) inputError(where(), "unknown property type '" + type + "'");
      }
      elements.back().properties.push_back(p);
    } else {
      inputError(where(), "unknown header keyword '" + keyword + "'");
    }
  }
  if (!sawFormat) inputError(path, "the header has no format line");

  TriangleMesh mesh;
  PlyBodyReader body(in, encoding, path);
  bool sawVertices = false;
  for (const PlyElement& e : elements) {
    if (e.name == "vertex") {
      int axisOf[3] = {-1, -1, -1};
      for (size_t k = 0; k < e.properties.size(); ++k)
        for (int a = 0; a < 3; ++a)
          if (!e.properties[k].isList && e.properties[k].name == std::string(1, char('x' + a))) axisOf[a] = int(k);
      if (axisOf[0] < 0 || axisOf[1] < 0 || axisOf[2] < 0) inputError(path, "vertex element lacks x, y or z");
      if (e.count > UINT32_MAX) inputError(path, "more than 2^32 vertices");
      mesh.vertices.resize(e.count);
      for (uint64_t i = 0; i < e.count; ++i) {
        const std::string place = "vertex " + std::to_string(i);
        for (size_t k = 0; k < e.properties.size(); ++k) {
          const PlyProperty& p = e.properties[k];
          const uint64_t n = p.isList ? static_cast<uint64_t>(body.read(p.countType, place)) : 1;
          for (uint64_t j = 0; j < n; ++j) {
            const double v = body.read(p.type, place);
            for (int a = 0; a < 3; ++a)
              if (int(k) == axisOf[a]) mesh.vertices[i][a] = v;
          }
        }
        checkVertex(mesh.vertices[i], path, i);
      }
      sawVertices = true;
    } else if (e.name == "face") {
      if (!sawVertices) inputError(path, "face element before the vertex element");
      std::vector<int64_t> polygon;
      for (uint64_t f = 0; f < e.count; ++f) {
        const std::string place = "face " + std::to_string(f);
        for (const PlyProperty& p : e.properties) {
          const double n = p.isList ? body.read(p.countType, place) : 1;
          if (n < 0 || n > 1e6) inputError(path, place + ": list length " + std::to_string(n) + " is not plausible");
          const bool indices = p.isList && (p.name == "vertex_indices" || p.name == "vertex_index");
          if (indices) polygon.clear();
          for (int64_t j = 0; j < int64_t(n); ++j) {
            const double v = body.read(p.type, place);
            if (indices) polygon.push_back(static_cast<int64_t>(v));
          }
          if (indices) addPolygon(mesh, polygon, path, f);
        }
      }
    } else {
      for (uint64_t i = 0; i < e.count; ++i)
        for (const PlyProperty& p : e.properties) {
          const std::string place = e.name + " " + std::to_string(i);
          const double n = p.isList ? body.read(p.countType, place) : 1;
          for (int64_t j = 0; j < int64_t(n); ++j) body.read(p.type, place);
        }
    }
  }
  return mesh;
}

// --- OFF ---------------------------------------------------------------------

// strtod, unlike operator>>, reads "nan" and "inf", which checkVertex then names.
static bool readNumbers(std::istringstream& words, std::array<double, 3>& v) {
  for (double& c : v) {
    std::string token;
    if (!(words >> token)) return false;
    char* end = nullptr;
    c = std::strtod(token.c_str(), &end);
    if (end == token.c_str() || *end != '\0') return false;
  }
  return true;
}

TriangleMesh readOff(const std::string& path) {
  std::ifstream in = openInput(path);
  int lineNumber = 0;
  std::string line;
  // The next line that is not blank or a comment, split into words.
  auto nextLine = [&](const char* expecting) {
    while (std::getline(in, line)) {
      ++lineNumber;
      const auto hash = line.find('#');
      if (hash != std::string::npos) line.resize(hash);
      if (line.find_first_not_of(" \t\r") != std::string::npos) return std::istringstream(line);
    }
    inputError(path + ":" + std::to_string(lineNumber), std::string("the file ends where ") + expecting + " is expected");
  };
  auto where = [&] { return path + ":" + std::to_string(lineNumber); };
  auto header = nextLine("the OFF header");
  std::string magic;
  header >> magic;
  if (magic != "OFF") inputError(where(), "not an OFF file (no 'OFF' header)");
  uint64_t vertexCount = 0, faceCount = 0, edgeCount = 0;
  // The counts may follow "OFF" on the same line or stand on the next one.
  if (!(header >> vertexCount)) {
    header = nextLine("the vertex and face counts");
    header >> vertexCount;
  }
  if (!header || !(header >> faceCount)) inputError(where(), "expected the vertex and face counts");
  header >> edgeCount;
  if (vertexCount > UINT32_MAX) inputError(where(), "more than 2^32 vertices");
  TriangleMesh mesh;
  mesh.vertices.resize(vertexCount);
  for (uint64_t i = 0; i < vertexCount; ++i) {
    auto words = nextLine("a vertex");
    auto& v = mesh.vertices[i];
    if (!readNumbers(words, v)) inputError(where(), "vertex " + std::to_string(i) + ": expected 3 numbers");
    checkVertex(v, where(), i);
  }
  std::vector<int64_t> polygon;
  for (uint64_t f = 0; f < faceCount; ++f) {
    auto words = nextLine("a face");
    int64_t n = 0;
    if (!(words >> n) || n < 0) inputError(where(), "face " + std::to_string(f) + ": expected a vertex count");
    polygon.resize(static_cast<size_t>(std::min<int64_t>(n, 1 << 20)));
    for (auto& index : polygon)
      if (!(words >> index)) inputError(where(), "face " + std::to_string(f) + ": expected " + std::to_string(n) + " vertex indices");
    addPolygon(mesh, polygon, where(), f);
  }
  return mesh;
}

TriangleMesh readMesh(const std::string& path) {
  const std::string ext = lowerExtension(path);
  if (ext == "ply") return readPly(path);
  if (ext == "off") return readOff(path);
  throw Error(ErrorKind::Usage, path + ": unknown mesh format '." + ext + "' (this build reads .ply and .off)");
}

void writeBinaryPly(const TriangleMesh& mesh, const std::string& path) {
  AtomicFileWriter out(path);
  const std::string header = "ply\nformat binary_little_endian 1.0\nelement vertex " + std::to_string(mesh.vertices.size()) +
                             "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
                             std::to_string(mesh.triangles.size()) + "\nproperty list uchar int vertex_indices\nend_header\n";
  out.write(header.data(), header.size());
  for (const auto& v : mesh.vertices) {
    const float f[3] = {float(v[0]), float(v[1]), float(v[2])};
    out.write(f, sizeof f);
  }
  for (const auto& t : mesh.triangles) {
    const uint8_t n = 3;
    const int32_t idx[3] = {int32_t(t[0]), int32_t(t[1]), int32_t(t[2])};
    out.write(&n, 1);
    out.write(idx, sizeof idx);
  }
  out.commit();
}

Bounds meshBounds(const TriangleMesh& mesh, const std::string& name) {
  if (mesh.triangles.empty()) throw Error(ErrorKind::Input, name + ": the mesh has no triangles");
  Bounds b;
  b.min = b.max = mesh.vertices[mesh.triangles[0][0]];
  for (const auto& t : mesh.triangles)
    for (uint32_t i : t)
      for (int a = 0; a < 3; ++a) {
        b.min[a] = std::min(b.min[a], mesh.vertices[i][a]);
        b.max[a] = std::max(b.max[a], mesh.vertices[i][a]);
      }
  return b;
}

}  // namespace svodag
