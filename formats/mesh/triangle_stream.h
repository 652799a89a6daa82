#pragma once
// Triangles in batches, in double precision, without the whole face list in
// memory. Every mesh reader is a TriangleStream; the build reads a stream
// twice (once for the bounds, once to voxelize) by opening it again.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/vector.h"
#include "formats/mesh/surface_colour.h"

namespace svodag {

struct Triangle {
  Point3 v[3];
};

struct ReadOptions {
  // Drop triangles with a bad index or a NaN/infinite vertex instead of
  // failing; the count is in skippedTriangles().
  bool skipBad = false;
  // Vertices beyond this many bytes go to a memory-mapped temporary file.
  uint64_t vertexMemoryBudget = uint64_t{1} << 30;
  // Where such temporary files go (default: the system temporary directory).
  std::string temporaryDirectory;
  // Read the surface's colour where the format has one. Off, no colour is
  // read at all (an OBJ's MTL is not opened): what every caller that does
  // not use colour gets, so its inputs read as before colour.
  bool colour = false;
  // Where the side files a mesh names (MTL libraries, textures, glTF buffers
  // and images) must lie (side_files.h); empty: anywhere.
  std::string sideFilesUnder;
  // What the textures a reader decodes itself (glTF's images) may take with their pyramids, in
  // all: an image past it is refused from its header, before it is decoded.
  TextureBudget textureBudget;
};

class TriangleStream {
 public:
  virtual ~TriangleStream() = default;

  // Appends up to `max` triangles to `out` (which it clears first); returns
  // the number appended, 0 at the end of the stream. Throws svodag::Error
  // (Input) naming the file and the place on malformed input.
  virtual size_t next(std::vector<Triangle>& out, size_t max) = 0;

  // Triangles dropped so far under skipBad.
  virtual uint64_t skippedTriangles() const = 0;

  // What the reader accepted but doubts (a header that is not quite the
  // format, a count it corrected, polygons that are not planar), one message
  // each naming the file and the place; complete once next() returned 0.
  virtual std::vector<std::string> warnings() const { return {}; }

  // The colours of the triangles next() returned last, one each, in order;
  // null when the reader reads no colour (the format has none, or
  // ReadOptions::colour is off). A triangle may still be uncoloured.
  virtual const std::vector<SurfaceColour>* colours() const { return nullptr; }
  // The textures SurfaceColour::texture indexes; complete once next() returned 0.
  virtual std::vector<TextureRef> textures() const { return {}; }
  // The files besides the mesh that the reader read for its shape or colour
  // (MTL libraries, glTF buffers and images), as opened; complete once
  // next() returned 0. meshSideFiles adds the textures named.
  virtual std::vector<std::string> filesRead() const { return {}; }

  const std::string& path() const { return path_; }

 protected:
  explicit TriangleStream(std::string path) : path_(std::move(path)) {}

 private:
  std::string path_;
};

// Opens a mesh by its extension: .ply, .obj, .stl, .off, .drc.
std::unique_ptr<TriangleStream> openTriangleStream(const std::string& path,
                                                   const ReadOptions& options = {});
// The same through a file opened once (formats/file_io.h), named by its path.
class InputFile;
std::unique_ptr<TriangleStream> openTriangleStream(const InputFile& file,
                                                   const ReadOptions& options = {});

// Every file besides the mesh whose bytes the stream's triangles or colour come from:
// filesRead() and the textures() read by path, sorted, each once (what a
// build's manifest holds, pipeline/resume.h); complete once next() returned 0.
std::vector<std::string> meshSideFiles(const TriangleStream& stream);

}  // namespace svodag
