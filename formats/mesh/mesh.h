#pragma once
// Triangle meshes in, in double precision, held whole in memory as an indexed
// mesh; polygons are triangulated (polygon.h). For meshes larger than memory use
// openTriangleStream() (triangle_stream.h), which shares these parsers.
// Errors name the file and the place: "scan.ply: face 12: vertex index 99999
// out of range (37706 vertices)".
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace svodag {

struct TriangleMesh {
  std::vector<std::array<double, 3>> vertices;
  std::vector<std::array<uint32_t, 3>> triangles;
};

// By extension: .ply, .obj, .stl, .off, .drc. STL triangles get three
// vertices each (STL shares none). With `warnings`, what the reader doubts
// is appended there (TriangleStream::warnings()).
TriangleMesh readMesh(const std::string& path, std::vector<std::string>* warnings = nullptr);
TriangleMesh readPly(const std::string& path, std::vector<std::string>* warnings = nullptr);
TriangleMesh readOff(const std::string& path, std::vector<std::string>* warnings = nullptr);

// Binary little-endian PLY with float vertices and int indices.
void writeBinaryPly(const TriangleMesh& mesh, const std::string& path);

struct Bounds {
  std::array<double, 3> min{}, max{};
};
// Bounds of the vertices that triangles use; throws on a mesh without triangles.
Bounds meshBounds(const TriangleMesh& mesh, const std::string& name);

}  // namespace svodag
