// PLY: ASCII and binary in either byte order, any property order and types,
// extra properties and elements skipped, polygons triangulated (polygon.h),
// or triangle strips (a `tristrips` element instead of `face`). The body is
// parsed straight from the mapped file, one element record at a time, and
// must end where the header's counts say.
#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string_view>
#include <vector>

#include "core/error.h"
#include "formats/mesh/indexed_mesh.h"
#include "formats/mesh/mapped_file.h"
#include "formats/mesh/readers.h"
#include "formats/mesh/text_scan.h"

namespace svodag {

namespace {

enum class PlyType { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

bool parsePlyType(std::string_view name, PlyType& type) {
  static const std::pair<std::string_view, PlyType> names[] = {
      {"char", PlyType::Int8},      {"int8", PlyType::Int8},       {"uchar", PlyType::UInt8},
      {"uint8", PlyType::UInt8},    {"short", PlyType::Int16},     {"int16", PlyType::Int16},
      {"ushort", PlyType::UInt16},  {"uint16", PlyType::UInt16},   {"int", PlyType::Int32},
      {"int32", PlyType::Int32},    {"uint", PlyType::UInt32},     {"uint32", PlyType::UInt32},
      {"float", PlyType::Float32},  {"float32", PlyType::Float32}, {"double", PlyType::Float64},
      {"float64", PlyType::Float64}};
  for (const auto& [n, t] : names)
    if (name == n) {
      type = t;
      return true;
    }
  return false;
}

uint64_t plyTypeSize(PlyType t) {
  switch (t) {
    case PlyType::Int8:
    case PlyType::UInt8:
      return 1;
    case PlyType::Int16:
    case PlyType::UInt16:
      return 2;
    case PlyType::Int32:
    case PlyType::UInt32:
    case PlyType::Float32:
      return 4;
    case PlyType::Float64:
      return 8;
  }
  return 0;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::Float32;  // of the value, or of a list's items
  bool isList = false;
  PlyType countType = PlyType::UInt8;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
  uint64_t fixedBytes = 0;  // bytes per binary record; 0 when it has a list
  uint64_t headerLine = 0;  // of its "element" line
};

enum class PlyEncoding { Ascii, BinaryLittle, BinaryBig };

template <typename T>
T loadScalar(const char* p, bool swap) {
  if constexpr (sizeof(T) == 1) {
    T v;
    std::memcpy(&v, p, 1);
    return v;
  } else {
    using Bits = std::conditional_t<sizeof(T) == 2, uint16_t,
                                    std::conditional_t<sizeof(T) == 4, uint32_t, uint64_t>>;
    Bits bits;
    std::memcpy(&bits, p, sizeof bits);
    if (swap) {
      if constexpr (sizeof(T) == 2) bits = __builtin_bswap16(bits);
      if constexpr (sizeof(T) == 4) bits = __builtin_bswap32(bits);
      if constexpr (sizeof(T) == 8) bits = __builtin_bswap64(bits);
    }
    return std::bit_cast<T>(bits);
  }
}

double loadAsDouble(PlyType t, const char* p, bool swap) {
  switch (t) {
    case PlyType::Int8:
      return loadScalar<int8_t>(p, swap);
    case PlyType::UInt8:
      return loadScalar<uint8_t>(p, swap);
    case PlyType::Int16:
      return loadScalar<int16_t>(p, swap);
    case PlyType::UInt16:
      return loadScalar<uint16_t>(p, swap);
    case PlyType::Int32:
      return loadScalar<int32_t>(p, swap);
    case PlyType::UInt32:
      return loadScalar<uint32_t>(p, swap);
    case PlyType::Float32:
      return loadScalar<float>(p, swap);
    case PlyType::Float64:
      return loadScalar<double>(p, swap);
  }
  return 0;
}

// A list length or index; float-typed ones must hold a whole number.
bool loadAsInteger(PlyType t, const char* p, bool swap, int64_t& value) {
  switch (t) {
    case PlyType::Int8:
      value = loadScalar<int8_t>(p, swap);
      return true;
    case PlyType::UInt8:
      value = loadScalar<uint8_t>(p, swap);
      return true;
    case PlyType::Int16:
      value = loadScalar<int16_t>(p, swap);
      return true;
    case PlyType::UInt16:
      value = loadScalar<uint16_t>(p, swap);
      return true;
    case PlyType::Int32:
      value = loadScalar<int32_t>(p, swap);
      return true;
    case PlyType::UInt32:
      value = loadScalar<uint32_t>(p, swap);
      return true;
    case PlyType::Float32:
    case PlyType::Float64:
      break;
  }
  const double d = loadAsDouble(t, p, swap);
  if (!(std::trunc(d) == d && std::fabs(d) < 9e15)) return false;
  value = static_cast<int64_t>(d);
  return true;
}

std::vector<std::string_view> splitWords(std::string_view line) {
  std::vector<std::string_view> words;
  const char* p = line.data();
  const char* end = p + line.size();
  for (std::string_view word = text::nextWord(p, end); !word.empty(); word = text::nextWord(p, end))
    words.push_back(word);
  return words;
}

bool parseCount(std::string_view word, uint64_t& count) {
  const auto [stop, ec] = std::from_chars(word.data(), word.data() + word.size(), count);
  return ec == std::errc() && stop == word.data() + word.size();
}

class PlyParser final : public IndexedMeshParser {
 public:
  PlyParser(const MeshSource& source, bool colour)
      : IndexedMeshParser(Indexing::FromZero),
        path_(source.path),
        file_(source),
        colourRead_(colour) {
    readHeader();
    findVerticesAndFaces();
    p_ = body_;
  }

  uint64_t vertexCountHint() const override {
    if (vertexElement_ < 0) return 0;
    // A corrupt count must not size the store: every vertex takes 3 bytes or more.
    return std::min(elements_[size_t(vertexElement_)].count,
                    static_cast<uint64_t>(file_.end() - body_) / 3);
  }

  std::string place() const override {
    if (current_ >= elements_.size()) return path_;
    return path_ + ": " + elements_[current_].name + " " + std::to_string(record_ - 1) +
           midLineNote();
  }

  Item next(Point3& vertex, std::vector<int64_t>& polygon) override {
    file_.consumedUpTo(p_);
    for (;;) {
      if (current_ >= elements_.size()) {
        if (!checkedEnd_) checkNothingFollows();
        file_.throwIfChanged();  // grown or rewritten while read: what was read is not the file
        return Item::End;
      }
      const PlyElement& element = elements_[current_];
      if (record_ < element.count) {
        if (int(current_) == vertexElement_) {
          readVertex(element, vertex);
          ++record_;
          return Item::Vertex;
        }
        if (int(current_) == faceElement_) {
          readFace(element, polygon);
          ++record_;
          return faceIsStrip_ ? Item::Strip : Item::Polygon;
        }
        skipElement(element);
      }
      ++current_;
      record_ = 0;
    }
  }

 private:
  [[noreturn]] void headerError(uint64_t line, const std::string& fault) const {
    throwInputError(path_ + ":" + std::to_string(line) + ": " + fault);
  }

  // Bytes past the records the header declares: a count is too small, and
  // what it leaves out would be lost. Blanks at the end of a file are not data.
  void checkNothingFollows() {
    checkedEnd_ = true;
    const char* rest = text::skipSpace(p_, file_.end());
    if (rest == file_.end()) return;
    const std::string last = elements_.empty()
                                 ? "no elements"
                                 : "the last element, '" + elements_.back().name + "', has " +
                                       std::to_string(elements_.back().count) + " records";
    throwInputError(path_ + ": trailing data at byte " + std::to_string(file_.offsetOf(rest)) +
                    ": " + std::to_string(file_.end() - rest) +
                    " bytes after the records the header declares (" + last +
                    "): is a count too small?");
  }

  void readHeader() {
    const char* start = text::textStart(path_, file_.begin(), file_.end());
    text::LineReader lines(path_, start, file_.end());
    std::string_view line;
    if (!lines.next(line) || line != "ply") headerError(1, "not a PLY file (no 'ply' line)");
    // The header's line end decides what ends "end_header": after a lone CR,
    // a '\n' is the first byte of a binary body.
    const char* firstEnd = line.data() + line.size();
    const bool loneCr = firstEnd < file_.end() && *firstEnd == '\r' &&
                        (firstEnd + 1 == file_.end() || firstEnd[1] != '\n');
    bool sawFormat = false;
    for (;;) {
      if (!lines.next(line)) headerError(lines.lineNumber(), "the header has no end_header line");
      const uint64_t at = lines.lineNumber();
      const std::vector<std::string_view> words = splitWords(line);
      if (words.empty()) continue;
      const std::string_view keyword = words[0];
      if (keyword == "end_header") {
        const char* t = line.data() + line.size();
        body_ = t == file_.end()                                               ? t
                : *t == '\r' && !loneCr && t + 1 < file_.end() && t[1] == '\n' ? t + 2
                                                                               : t + 1;
        break;
      }
      if (keyword == "comment" || keyword == "obj_info") continue;
      if (keyword == "format") {
        const std::string_view format = words.size() > 1 ? words[1] : "";
        if (format == "ascii")
          encoding_ = PlyEncoding::Ascii;
        else if (format == "binary_little_endian")
          encoding_ = PlyEncoding::BinaryLittle;
        else if (format == "binary_big_endian")
          encoding_ = PlyEncoding::BinaryBig;
        else
          headerError(at, "unknown format '" + std::string(format) + "'");
        sawFormat = true;
      } else if (keyword == "element") {
        PlyElement e;
        if (words.size() != 3 || !parseCount(words[2], e.count))
          headerError(at, "expected 'element NAME COUNT'");
        e.name = words[1];
        e.headerLine = at;
        elements_.push_back(std::move(e));
      } else if (keyword == "property") {
        if (elements_.empty()) headerError(at, "property before any element");
        PlyProperty p;
        if (words.size() == 5 && words[1] == "list") {
          p.isList = true;
          p.name = words[4];
          if (!parsePlyType(words[2], p.countType) || !parsePlyType(words[3], p.type))
            headerError(at, "unknown list types '" + std::string(words[2]) + " " +
                                std::string(words[3]) + "'");
        } else if (words.size() == 3 && words[1] != "list") {
          p.name = words[2];
          if (!parsePlyType(words[1], p.type))
            headerError(at, "unknown property type '" + std::string(words[1]) + "'");
        } else {
          headerError(at,
                      "expected 'property TYPE NAME' or 'property list COUNT_TYPE ITEM_TYPE NAME'");
        }
        elements_.back().properties.push_back(std::move(p));
      } else if (!keyword.empty()) {
        // Free text where a comment belongs (Blender 2.47 writes "Created by ..."): it declares
        // nothing.
        warn(path_ + ":" + std::to_string(at) + ": " +
             text::quoteWord(keyword.data(), line.data() + line.size()) +
             " is not a PLY header keyword; the line is taken as a comment");
      }
    }
    if (!sawFormat) throwInputError(path_ + ": the header has no format line");
    swap_ = encoding_ != PlyEncoding::Ascii && (encoding_ == PlyEncoding::BinaryLittle) !=
                                                   (std::endian::native == std::endian::little);
    for (PlyElement& e : elements_) {
      // Its records would take no bytes: nothing bounds the count by the file
      // size, and reading (or skipping) them one by one would never end.
      if (e.count > 0 && e.properties.empty())
        headerError(e.headerLine, "element '" + e.name + "' has " + std::to_string(e.count) +
                                      " records but no properties to read them by");
      e.fixedBytes = 0;
      for (const PlyProperty& p : e.properties) {
        if (p.isList) {
          e.fixedBytes = 0;
          break;
        }
        e.fixedBytes += plyTypeSize(p.type);
      }
    }
  }

  // The one element called `name`, or -1. A second one is an error: only
  // one would be read, and the other's records silently lost.
  int uniqueElement(std::string_view name) const {
    int found = -1;
    for (size_t i = 0; i < elements_.size(); ++i) {
      if (elements_[i].name != name) continue;
      if (found >= 0)
        headerError(elements_[i].headerLine,
                    "a second '" + std::string(name) + "' element (the first is on line " +
                        std::to_string(elements_[size_t(found)].headerLine) + ")");
      found = int(i);
    }
    return found;
  }

  void findVerticesAndFaces() {
    vertexElement_ = uniqueElement("vertex");
    faceElement_ = uniqueElement("face");
    // Triangle strips where a file has no faces (older exporters, the Stanford scans' tools).
    if (const int strips = uniqueElement("tristrips"); strips >= 0) {
      if (faceElement_ >= 0)
        headerError(elements_[size_t(strips)].headerLine,
                    "a 'tristrips' element besides the 'face' element on line " +
                        std::to_string(elements_[size_t(faceElement_)].headerLine) +
                        ": only one of them can be read");
      faceElement_ = strips;
      faceIsStrip_ = true;
    }
    if (faceElement_ >= 0 && vertexElement_ < 0)
      throwInputError(path_ + ": a face element but no vertex element");
    if (faceElement_ >= 0 && faceElement_ < vertexElement_)
      throwInputError(
          path_ +
          ": the face element comes before the vertex element; this reader streams the faces, "
          "so they must follow the vertices they index");
    if (vertexElement_ >= 0) {
      const PlyElement& v = elements_[size_t(vertexElement_)];
      uint64_t offset = 0;
      for (size_t k = 0; k < v.properties.size(); ++k) {
        const PlyProperty& p = v.properties[k];
        for (int a = 0; a < 3; ++a)
          if (!p.isList && p.name.size() == 1 && p.name[0] == char('x' + a)) {
            if (axisProperty_[a] >= 0) duplicateProperty(v, p.name);
            axisProperty_[a] = int(k);
            axisOffset_[a] = offset;
          }
        offset += plyTypeSize(p.type);
      }
      if (axisProperty_[0] < 0 || axisProperty_[1] < 0 || axisProperty_[2] < 0)
        throwInputError(path_ + ": the vertex element lacks an x, y or z property");
      findColour(v, vertexColour_);
    }
    if (faceElement_ >= 0) {
      const PlyElement& f = elements_[size_t(faceElement_)];
      for (size_t k = 0; k < f.properties.size(); ++k)
        if (f.properties[k].isList &&
            (f.properties[k].name == "vertex_indices" || f.properties[k].name == "vertex_index")) {
          if (indexProperty_ >= 0) duplicateProperty(f, "vertex_indices' or 'vertex_index");
          indexProperty_ = int(k);
        }
      if (indexProperty_ < 0)
        throwInputError(path_ + ": the face element has no vertex_indices list");
      findColour(f, faceColour_);
    }
  }

  // red, green, blue (or diffuse_red ...) of an element; an alpha is read
  // by no one (docs/colour.md). All three or none.
  struct ColourProperties {
    int property[3] = {-1, -1, -1};
    uint64_t offset[3] = {0, 0, 0};  // within a fixed-size binary record
    double raw[3] = {0, 0, 0};       // of the record read last, as written
    bool present() const { return property[0] >= 0; }
  };

  // Colour properties that cannot be read as one (some of the three, a list,
  // an odd type) leave the element uncoloured, with a warning: the shape
  // still reads as it did before colour.
  void findColour(const PlyElement& e, ColourProperties& colour) {
    static const char* const names[3][2] = {
        {"red", "diffuse_red"}, {"green", "diffuse_green"}, {"blue", "diffuse_blue"}};
    uint64_t offset = 0;
    std::string fault;
    for (size_t k = 0; k < e.properties.size(); ++k) {
      const PlyProperty& p = e.properties[k];
      for (int c = 0; c < 3; ++c)
        if (p.name == names[c][0] || p.name == names[c][1]) {
          if (p.isList)
            fault = "colour property '" + p.name + "' is a list";
          else if (p.type != PlyType::UInt8 && p.type != PlyType::UInt16 &&
                   p.type != PlyType::Float32 && p.type != PlyType::Float64)
            fault = "colour property '" + p.name + "' is neither uchar, ushort, float nor double";
          if (colour.property[c] >= 0) duplicateProperty(e, p.name);
          colour.property[c] = int(k);
          colour.offset[c] = offset;
        }
      offset += p.isList ? 0 : plyTypeSize(p.type);
    }
    const int found =
        (colour.property[0] >= 0) + (colour.property[1] >= 0) + (colour.property[2] >= 0);
    if (found != 0 && found != 3) fault = "some of red, green and blue but not all three";
    if (fault.empty()) return;
    warn(path_ + ":" + std::to_string(e.headerLine) + ": element '" + e.name + "': " + fault +
         "; read without colour");
    colour = ColourProperties{};
  }

  // The colour of the record read last, decoded to linear light: integers
  // are sRGB codes over their range, floats sRGB in [0, 1].
  bool linearColour(const PlyElement& e, const ColourProperties& colour, LinearRgb& out) const {
    if (!colour.present()) return false;
    for (int c = 0; c < 3; ++c) {
      const PlyType t = e.properties[size_t(colour.property[c])].type;
      const double scale = t == PlyType::UInt8 ? 255.0 : t == PlyType::UInt16 ? 65535.0 : 1.0;
      out[size_t(c)] = srgbToLinear(float(colour.raw[c] / scale));
    }
    return true;
  }

  void checkColour(const PlyElement& e, const ColourProperties& colour) const {
    for (int c = 0; c < 3; ++c)
      if (colour.present() && !std::isfinite(colour.raw[c]))
        throwInputError(path_ + ": " + e.name + " " + std::to_string(record_) + ": colour '" +
                        e.properties[size_t(colour.property[c])].name + "' is NaN or infinite");
    // A float past [0, 1] is no fraction (0..255 written as floats): it would be clamped, white.
    // Only where colour is read: --no-colour reads the shape.
    for (int c = 0; c < 3 && colourRead_; ++c) {
      const PlyProperty& p = e.properties[size_t(std::max(colour.property[c], 0))];
      if (colour.present() && (p.type == PlyType::Float32 || p.type == PlyType::Float64) &&
          !isColourFraction(colour.raw[c])) {
        char value[32];
        std::snprintf(value, sizeof value, "%.9g", colour.raw[c]);
        throwInputError(path_ + ": " + e.name + " " + std::to_string(record_) + ": colour '" +
                        p.name + "' is " + value +
                        ", outside [0, 1] (a float colour is a fraction; 8- or 16-bit codes are "
                        "uchar or ushort)");
      }
    }
  }

  // Loads colour values of the property `k` just read at `at`.
  void noteColour(ColourProperties& colour, size_t k, double value) {
    for (int c = 0; c < 3; ++c)
      if (int(k) == colour.property[c]) colour.raw[c] = value;
  }

 public:
  bool readsColour() const override { return vertexColour_.present() || faceColour_.present(); }
  bool vertexColour(LinearRgb& colour) const override {
    return vertexElement_ >= 0 &&
           linearColour(elements_[size_t(vertexElement_)], vertexColour_, colour);
  }
  void polygonSurface(PolygonSurface& s) const override {
    s.texture = -1;
    s.uv.clear();
    s.coloured =
        faceElement_ >= 0 && linearColour(elements_[size_t(faceElement_)], faceColour_, s.colour);
  }

 private:
  // Which of two would be meant cannot be told.
  [[noreturn]] void duplicateProperty(const PlyElement& e, const std::string& name) const {
    headerError(e.headerLine, "element '" + e.name + "' has more than one property '" + name + "'");
  }

  // --- binary ----------------------------------------------------------------

  // For a message about a file that ends early: how much the header promised.
  static std::string declared(const PlyElement& e) {
    return " (the header declares " + std::to_string(e.count) + " " + e.name + " records)";
  }

  [[noreturn]] void truncated(const PlyElement& e, const char* recordStart, uint64_t needs) const {
    throwInputError(path_ + ": truncated at byte " + std::to_string(file_.offsetOf(recordStart)) +
                    ": " + e.name + " " + std::to_string(record_) + " needs " +
                    std::to_string(needs) + " bytes" + declared(e));
  }

  // Makes sure `bytes` more of the record that began at `recordStart` are there.
  void need(const PlyElement& e, const char* recordStart, uint64_t bytes) const {
    if (static_cast<uint64_t>(file_.end() - p_) < bytes)
      truncated(e, recordStart, static_cast<uint64_t>(p_ - recordStart) + bytes);
  }

  int64_t binaryInteger(const PlyElement& e, PlyType type) {
    int64_t value = 0;
    if (!loadAsInteger(type, p_, swap_, value))
      throwInputError(path_ + ": " + e.name + " " + std::to_string(record_) +
                      ": a list length or index " + std::to_string(loadAsDouble(type, p_, swap_)) +
                      " that is not a whole number");
    p_ += plyTypeSize(type);
    return value;
  }

  // A list's length, checked against what is left of the file.
  uint64_t binaryListLength(const PlyElement& e, const PlyProperty& p, const char* recordStart) {
    need(e, recordStart, plyTypeSize(p.countType));
    const int64_t n = binaryInteger(e, p.countType);
    if (n < 0)
      throwInputError(path_ + ": " + e.name + " " + std::to_string(record_) + ": list length " +
                      std::to_string(n));
    const uint64_t itemBytes = plyTypeSize(p.type);
    if (static_cast<uint64_t>(n) > static_cast<uint64_t>(file_.end() - p_) / itemBytes)
      truncated(e, recordStart,
                static_cast<uint64_t>(p_ - recordStart) + static_cast<uint64_t>(n) * itemBytes);
    return static_cast<uint64_t>(n);
  }

  void readVertex(const PlyElement& e, Point3& vertex) {
    if (encoding_ == PlyEncoding::Ascii) {
      recordStart_ = p_;
      return readAsciiVertex(e, vertex);
    }
    const char* record = p_;
    if (e.fixedBytes > 0) {
      need(e, record, e.fixedBytes);
      for (int a = 0; a < 3; ++a)
        vertex[a] = loadAsDouble(e.properties[size_t(axisProperty_[a])].type,
                                 record + axisOffset_[a], swap_);
      if (vertexColour_.present()) {
        for (int c = 0; c < 3; ++c)
          vertexColour_.raw[c] = loadAsDouble(e.properties[size_t(vertexColour_.property[c])].type,
                                              record + vertexColour_.offset[c], swap_);
        checkColour(e, vertexColour_);
      }
      p_ += e.fixedBytes;
      return;
    }
    for (size_t k = 0; k < e.properties.size(); ++k) {
      const PlyProperty& p = e.properties[k];
      if (p.isList) {
        p_ += binaryListLength(e, p, record) * plyTypeSize(p.type);
        continue;
      }
      need(e, record, plyTypeSize(p.type));
      for (int a = 0; a < 3; ++a)
        if (int(k) == axisProperty_[a]) vertex[a] = loadAsDouble(p.type, p_, swap_);
      noteColour(vertexColour_, k, loadAsDouble(p.type, p_, swap_));
      p_ += plyTypeSize(p.type);
    }
    checkColour(e, vertexColour_);
  }

  void readFace(const PlyElement& e, std::vector<int64_t>& polygon) {
    if (encoding_ == PlyEncoding::Ascii) {
      recordStart_ = p_;
      return readAsciiFace(e, polygon);
    }
    const char* record = p_;
    for (size_t k = 0; k < e.properties.size(); ++k) {
      const PlyProperty& p = e.properties[k];
      if (!p.isList) {
        need(e, record, plyTypeSize(p.type));
        noteColour(faceColour_, k, loadAsDouble(p.type, p_, swap_));
        p_ += plyTypeSize(p.type);
      } else if (int(k) != indexProperty_) {
        p_ += binaryListLength(e, p, record) * plyTypeSize(p.type);
      } else {
        polygon.resize(binaryListLength(e, p, record));
        if (p.type == PlyType::Int32 || p.type == PlyType::UInt32) {
          // The usual index type, read without the per-value dispatch.
          const bool isSigned = p.type == PlyType::Int32;
          for (int64_t& index : polygon) {
            const uint32_t bits = loadScalar<uint32_t>(p_, swap_);
            index = isSigned ? int64_t{static_cast<int32_t>(bits)} : int64_t{bits};
            p_ += 4;
          }
        } else {
          for (int64_t& index : polygon) index = binaryInteger(e, p.type);
        }
      }
    }
    checkColour(e, faceColour_);
  }

  void skipElement(const PlyElement& e) {
    if (encoding_ == PlyEncoding::Ascii) {
      for (; record_ < e.count; ++record_) {
        recordStart_ = p_;
        for (const PlyProperty& p : e.properties) {
          const uint64_t n = p.isList ? asciiListLength(e) : 1;
          for (uint64_t j = 0; j < n; ++j) asciiSkipWord(e);
        }
      }
      return;
    }
    if (e.fixedBytes > 0) {
      const uint64_t left = static_cast<uint64_t>(file_.end() - p_);
      if (e.count > left / e.fixedBytes) {
        record_ = left / e.fixedBytes;
        truncated(e, p_ + record_ * e.fixedBytes, e.fixedBytes);
      }
      p_ += e.count * e.fixedBytes;
      record_ = e.count;
      return;
    }
    for (; record_ < e.count; ++record_) {
      const char* record = p_;
      for (const PlyProperty& p : e.properties) {
        if (p.isList) {
          p_ += binaryListLength(e, p, record) * plyTypeSize(p.type);
        } else {
          need(e, record, plyTypeSize(p.type));
          p_ += plyTypeSize(p.type);
        }
      }
    }
  }

  // --- ASCII -----------------------------------------------------------------

  // Writers put an ASCII record on a line; one that begins mid-line follows
  // a line with more values than the header's properties, which explains
  // whatever is wrong with it.
  std::string midLineNote() const {
    if (encoding_ != PlyEncoding::Ascii || !recordStart_ || recordStart_ == body_) return "";
    const char* first = text::skipSpace(recordStart_, file_.end());
    if (std::any_of(recordStart_, first, [](char c) { return c == '\n' || c == '\r'; })) return "";
    return " (it begins mid-line: the line before holds more values than the header declares)";
  }

  [[noreturn]] void asciiError(const PlyElement& e, const std::string& fault) const {
    throwInputError(path_ + ": " + e.name + " " + std::to_string(record_) + midLineNote() + ": " +
                    fault);
  }

  const char* asciiWord(const PlyElement& e) {
    p_ = text::skipSpace(p_, file_.end());
    if (p_ == file_.end()) asciiError(e, "the file ends early" + declared(e));
    return p_;
  }

  void asciiSkipWord(const PlyElement& e) { p_ = text::wordEnd(asciiWord(e), file_.end()); }

  double asciiNumber(const PlyElement& e) {
    const char* word = asciiWord(e);
    double value = 0;
    if (!text::parseDouble(p_, file_.end(), value))
      asciiError(e, text::quoteWord(word, file_.end()) + " is not a number");
    return value;
  }

  int64_t asciiInteger(const PlyElement& e) {
    const char* word = asciiWord(e);
    int64_t value = 0;
    if (text::parseInt(p_, file_.end(), value) && (p_ == file_.end() || text::isSpace(*p_)))
      return value;
    p_ = word;
    double d = 0;
    // Some writers print float-typed indices as "3.0".
    if (text::parseDouble(p_, file_.end(), d) && std::trunc(d) == d && std::fabs(d) < 9e15)
      return static_cast<int64_t>(d);
    p_ = word;
    asciiError(e, text::quoteWord(word, file_.end()) + " is not a whole number");
  }

  uint64_t asciiListLength(const PlyElement& e) {
    const int64_t n = asciiInteger(e);
    // Each item takes two characters or more, so a longer list cannot be complete.
    if (n < 0 || static_cast<uint64_t>(n) > static_cast<uint64_t>(file_.end() - p_) / 2 + 1)
      asciiError(e, "list length " + std::to_string(n) + " is not plausible");
    return static_cast<uint64_t>(n);
  }

  void readAsciiVertex(const PlyElement& e, Point3& vertex) {
    for (size_t k = 0; k < e.properties.size(); ++k) {
      const PlyProperty& p = e.properties[k];
      if (p.isList) {
        for (uint64_t n = asciiListLength(e); n > 0; --n) asciiSkipWord(e);
        continue;
      }
      int axis = -1;
      for (int a = 0; a < 3; ++a)
        if (int(k) == axisProperty_[a]) axis = a;
      const bool isColour =
          std::count(vertexColour_.property, vertexColour_.property + 3, int(k)) > 0;
      if (axis >= 0)
        vertex[axis] = asciiNumber(e);
      else if (isColour)
        noteColour(vertexColour_, k, asciiNumber(e));
      else
        asciiSkipWord(e);
    }
    checkColour(e, vertexColour_);
  }

  void readAsciiFace(const PlyElement& e, std::vector<int64_t>& polygon) {
    for (size_t k = 0; k < e.properties.size(); ++k) {
      const PlyProperty& p = e.properties[k];
      if (!p.isList) {
        if (std::count(faceColour_.property, faceColour_.property + 3, int(k)) > 0)
          noteColour(faceColour_, k, asciiNumber(e));
        else
          asciiSkipWord(e);
      } else if (int(k) != indexProperty_) {
        for (uint64_t n = asciiListLength(e); n > 0; --n) asciiSkipWord(e);
      } else {
        polygon.resize(asciiListLength(e));
        for (int64_t& index : polygon) index = asciiInteger(e);
      }
    }
    checkColour(e, faceColour_);
  }

  std::string path_;
  MappedFile file_;
  bool colourRead_ = false;  // ReadOptions::colour: only then is a colour's range checked
  PlyEncoding encoding_ = PlyEncoding::Ascii;
  bool swap_ = false;
  std::vector<PlyElement> elements_;
  const char* body_ = nullptr;
  int vertexElement_ = -1;
  int faceElement_ = -1;  // the faces, or the strips
  bool faceIsStrip_ = false;
  bool checkedEnd_ = false;
  int axisProperty_[3] = {-1, -1, -1};
  uint64_t axisOffset_[3] = {0, 0, 0};  // within a fixed-size binary record
  int indexProperty_ = -1;
  ColourProperties vertexColour_, faceColour_;
  const char* p_ = nullptr;
  const char* recordStart_ = nullptr;  // of the ASCII vertex or face being read
  size_t current_ = 0;                 // element being read
  uint64_t record_ = 0;                // record of it being read
};

}  // namespace

std::unique_ptr<TriangleStream> openPlyStream(const MeshSource& source,
                                              const ReadOptions& options) {
  return makeIndexedTriangleStream(source.path, std::make_unique<PlyParser>(source, options.colour),
                                   options);
}

TriangleMesh readPly(const std::string& path, std::vector<std::string>* warnings) {
  PlyParser parser(MeshSource{path, std::nullopt}, /*colour=*/false);
  return collectIndexedMesh(parser, path, warnings);
}

}  // namespace svodag
