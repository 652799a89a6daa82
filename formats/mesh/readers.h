#pragma once
// The mesh readers behind openTriangleStream() and readMesh(), one per
// format; internal to formats/mesh.
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "formats/mesh/mapped_file.h"
#include "formats/mesh/mesh.h"
#include "formats/mesh/triangle_stream.h"

namespace svodag {

enum class MeshFormat { Ply, Obj, Stl, Off, Draco, Gltf };

// By extension, case-insensitively; throws Error(Usage) naming the supported list.
MeshFormat meshFormatOf(const std::string& path);

// openTriangleStream() for a file or for bytes in memory; the format is that
// of source.path's extension.
std::unique_ptr<TriangleStream> openMeshStream(const MeshSource& source,
                                               const ReadOptions& options);

std::unique_ptr<TriangleStream> openPlyStream(const MeshSource& source, const ReadOptions& options);
std::unique_ptr<TriangleStream> openObjStream(const MeshSource& source, const ReadOptions& options);
std::unique_ptr<TriangleStream> openStlStream(const MeshSource& source, const ReadOptions& options);
std::unique_ptr<TriangleStream> openOffStream(const MeshSource& source, const ReadOptions& options);
std::unique_ptr<TriangleStream> openDracoStream(const MeshSource& source,
                                                const ReadOptions& options);
std::unique_ptr<TriangleStream> openGltfStream(const MeshSource& source,
                                               const ReadOptions& options);

// readPly and readOff are public (mesh.h); these complete readMesh().
TriangleMesh readObj(const std::string& path, std::vector<std::string>* warnings);
TriangleMesh readStl(const std::string& path,
                     std::vector<std::string>* warnings);  // three vertices of its own per triangle
TriangleMesh readDraco(const std::string& path);

// Every message of malformed input: "scan.ply: face 12: ...".
[[noreturn]] void throwInputError(const std::string& message);
// A float colour channel past isColourFraction (surface_colour.h): "WHAT is 128, outside [0, 1]".
[[noreturn]] void throwColourOutside(const std::string& what, double value);

// No coordinate is NaN or infinite.
inline bool isFinite(const Point3& p) {
  return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
}
inline bool isFinite(const Triangle& t) {
  return isFinite(t.v[0]) && isFinite(t.v[1]) && isFinite(t.v[2]);
}

}  // namespace svodag
