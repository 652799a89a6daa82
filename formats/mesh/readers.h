#pragma once
// The mesh readers behind openTriangleStream() and readMesh(), one per
// format; internal to formats/mesh.
#include <memory>
#include <string>

#include "formats/mesh/mesh.h"
#include "formats/mesh/triangle_stream.h"

namespace svodag {

enum class MeshFormat { Ply, Obj, Stl, Off, Draco };

// By extension, case-insensitively; throws Error(Usage) naming the supported list.
MeshFormat meshFormatOf(const std::string& path);

std::unique_ptr<TriangleStream> openPlyStream(const std::string& path, const ReadOptions& options);
std::unique_ptr<TriangleStream> openObjStream(const std::string& path, const ReadOptions& options);
std::unique_ptr<TriangleStream> openStlStream(const std::string& path, const ReadOptions& options);
std::unique_ptr<TriangleStream> openOffStream(const std::string& path, const ReadOptions& options);
std::unique_ptr<TriangleStream> openDracoStream(const std::string& path, const ReadOptions& options);

// readPly and readOff are public (mesh.h); these complete readMesh().
TriangleMesh readObj(const std::string& path);
TriangleMesh readStl(const std::string& path);  // three vertices of its own per triangle
TriangleMesh readDraco(const std::string& path);

// Every message of malformed input: "scan.ply: face 12: ...".
[[noreturn]] void throwInputError(const std::string& message);

}  // namespace svodag
