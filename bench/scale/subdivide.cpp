// Makes big meshes for the scale benchmark from the real scans: Loop
// subdivision (CGAL) of a PLY or OFF scan, repeated until the mesh has at
// least N triangles (each step multiplies the count by 4), written as binary
// little-endian PLY with double coordinates.
//   subdivide IN.(ply|off) OUT.ply --min-triangles N
// The output is streamed from the subdivided mesh: the header, then vertices
// and faces through a buffer; no second copy of the mesh is built.
// Exit codes follow docs/cli.md: 2 usage, 3 input (unreadable or not a
// triangle mesh), 5 I/O on the output or memory ran out.
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/boost/graph/IO/polygon_mesh_io.h>
#include <CGAL/IO/polygon_soup_io.h>
#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Polygon_mesh_processing/repair_polygon_soup.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/subdivision_method_3.h>

#include <bit>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <new>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Mesh = CGAL::Surface_mesh<Point>;

static_assert(std::endian::native == std::endian::little,
              "the PLY writer copies native little-endian bytes");

constexpr int kUsage = 2;
constexpr int kInput = 3;
constexpr int kIo = 5;

struct Failure {
  int code;
  std::string message;
};

double seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// Surface_mesh first; a scan that is not a manifold polygon mesh goes through
// the soup path, which repairs (duplicate points, degenerate and duplicate
// faces), orients (duplicating non-manifold vertices) and builds the mesh.
Mesh readSoupOrMesh(const std::string& path) {
  Mesh mesh;
  if (CGAL::IO::read_polygon_mesh(path, mesh) && !mesh.is_empty()) return mesh;

  std::vector<Point> points;
  std::vector<std::vector<std::size_t>> polygons;
  if (!CGAL::IO::read_polygon_soup(path, points, polygons) || polygons.empty())
    throw Failure{kInput, path + ": cannot read a polygon mesh from it (PLY or OFF expected)"};
  namespace PMP = CGAL::Polygon_mesh_processing;
  PMP::repair_polygon_soup(points, polygons);
  PMP::orient_polygon_soup(points, polygons);
  if (!PMP::is_polygon_soup_a_polygon_mesh(polygons))
    throw Failure{
        kInput,
        path + ": not a valid polygon mesh, even after repairing and orienting the polygon soup"};
  mesh.clear();
  PMP::polygon_soup_to_polygon_mesh(points, polygons, mesh);
  std::fprintf(stderr, "%s: not a manifold polygon mesh as read; repaired as a polygon soup\n",
               path.c_str());
  return mesh;
}

// CGAL's readers throw on some malformed files: the input is the suspect.
Mesh readMesh(const std::string& path) {
  if (std::FILE* f = std::fopen(path.c_str(), "rb")) {
    std::fclose(f);
  } else {
    throw Failure{kInput, path + ": cannot open: " + std::strerror(errno)};
  }
  try {
    return readSoupOrMesh(path);
  } catch (const std::bad_alloc&) {
    throw;
  } catch (const std::exception& e) {
    throw Failure{kInput, path + ": " + e.what()};
  }
}

// Counts after one Loop step: every edge gets a vertex, every triangle four.
struct Counts {
  std::uint64_t vertices, halfedges, faces;
};

Counts afterStep(const Counts& c) {
  const std::uint64_t edges = c.halfedges / 2;
  return {c.vertices + edges, 2 * (2 * edges + 3 * c.faces), 4 * c.faces};
}

// A write buffer over a FILE*, flushed in large blocks.
class Writer {
 public:
  Writer(const std::string& path)
      : path_(path), file_(std::fopen(path.c_str(), "wb")), buffer_(std::size_t{8} << 20) {
    if (file_ == nullptr)
      throw Failure{kIo, path + ": cannot open for writing: " + std::strerror(errno)};
  }
  ~Writer() {
    if (file_ != nullptr) std::fclose(file_);
  }
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  void bytes(const void* data, std::size_t size) {
    if (used_ + size > buffer_.size()) flush();
    std::memcpy(buffer_.data() + used_, data, size);
    used_ += size;
  }
  template <class T>
  void value(T v) {
    bytes(&v, sizeof v);
  }
  void text(const std::string& s) { bytes(s.data(), s.size()); }

  void close() {
    flush();
    const int rc = std::fclose(file_);
    file_ = nullptr;
    if (rc != 0) fail();
  }

 private:
  void flush() {
    if (used_ > 0 && std::fwrite(buffer_.data(), 1, used_, file_) != used_) fail();
    used_ = 0;
  }
  [[noreturn]] void fail() {
    throw Failure{kIo, path_ + ": write failed: " + std::strerror(errno)};
  }

  std::string path_;
  std::FILE* file_;
  std::vector<char> buffer_;
  std::size_t used_ = 0;
};

void writePly(const Mesh& mesh, const std::string& path) {
  Writer out(path);
  out.text(
      "ply\nformat binary_little_endian 1.0\ncomment Loop subdivision by svodag "
      "bench/scale/subdivide\n");
  out.text("element vertex " + std::to_string(mesh.number_of_vertices()) + "\n");
  out.text("property double x\nproperty double y\nproperty double z\n");
  out.text("element face " + std::to_string(mesh.number_of_faces()) + "\n");
  out.text("property list uchar int vertex_indices\nend_header\n");
  // No garbage (checked by the caller): vertex indices are 0..n-1 in order.
  for (const Mesh::Vertex_index v : mesh.vertices()) {
    const Point& p = mesh.point(v);
    out.value(p.x());
    out.value(p.y());
    out.value(p.z());
  }
  for (const Mesh::Face_index f : mesh.faces()) {
    out.value(std::uint8_t{3});
    for (const Mesh::Vertex_index v : CGAL::vertices_around_face(mesh.halfedge(f), mesh))
      out.value(static_cast<std::int32_t>(static_cast<std::uint32_t>(v)));
  }
  out.close();
}

int run(int argc, char** argv) {
  std::string in, out;
  long long minTriangles = -1;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--min-triangles" && i + 1 < argc) {
      const std::string value = argv[++i];
      std::size_t end = 0;
      try {
        minTriangles = std::stoll(value, &end);
      } catch (const std::exception&) {
        end = 0;
      }
      if (end != value.size() || minTriangles < 0)
        throw Failure{kUsage, "--min-triangles: expected a count, got '" + value + "'"};
    } else if (!arg.empty() && arg[0] == '-') {
      throw Failure{kUsage, "unknown option " + arg};
    } else if (in.empty()) {
      in = arg;
    } else if (out.empty()) {
      out = arg;
    } else {
      throw Failure{kUsage, "unexpected argument " + arg};
    }
  }
  if (in.empty() || out.empty() || minTriangles < 0)
    throw Failure{kUsage, "usage: subdivide IN.(ply|off) OUT.ply --min-triangles N"};

  const auto start = std::chrono::steady_clock::now();
  Mesh mesh = readMesh(in);
  if (!CGAL::is_valid_polygon_mesh(mesh)) throw Failure{kInput, in + ": not a valid polygon mesh"};
  if (!CGAL::is_triangle_mesh(mesh))
    throw Failure{kInput, in + ": not a triangle mesh (a face has more than 3 sides)"};
  if (mesh.has_garbage()) mesh.collect_garbage();
  const double readSeconds = seconds(start);
  std::printf("%s: %zu vertices, %zu faces, read in %.2f s\n", in.c_str(),
              std::size_t{mesh.number_of_vertices()}, std::size_t{mesh.number_of_faces()},
              readSeconds);

  // Plan the steps first, so that a count past what the output can index
  // (PLY int indices; Surface_mesh's 32-bit halfedge indices) fails now.
  Counts counts{mesh.number_of_vertices(), mesh.number_of_halfedges(), mesh.number_of_faces()};
  int steps = 0;
  while (counts.faces < static_cast<std::uint64_t>(minTriangles)) {
    counts = afterStep(counts);
    ++steps;
    if (counts.vertices > std::numeric_limits<std::int32_t>::max() ||
        counts.halfedges >= std::numeric_limits<std::uint32_t>::max())
      throw Failure{
          kUsage, "--min-triangles " + std::to_string(minTriangles) + ": " + std::to_string(steps) +
                      " steps would make " + std::to_string(counts.faces) +
                      " triangles, past the 32-bit indices of the mesh and the PLY output"};
  }

  const auto subdivideStart = std::chrono::steady_clock::now();
  for (int step = 1; step <= steps; ++step) {
    const auto stepStart = std::chrono::steady_clock::now();
    CGAL::Subdivision_method_3::Loop_subdivision(mesh, CGAL::parameters::number_of_iterations(1));
    std::printf("step %d: %zu vertices, %zu faces, %.2f s\n", step,
                std::size_t{mesh.number_of_vertices()}, std::size_t{mesh.number_of_faces()},
                seconds(stepStart));
    std::fflush(stdout);
  }
  const double subdivideSeconds = seconds(subdivideStart);
  if (mesh.has_garbage()) mesh.collect_garbage();

  const auto writeStart = std::chrono::steady_clock::now();
  writePly(mesh, out);
  const double writeSeconds = seconds(writeStart);
  std::printf(
      "%s: %zu vertices, %zu faces, %d steps; read %.2f s, subdivide %.2f s, write %.2f s, total "
      "%.2f s\n",
      out.c_str(), std::size_t{mesh.number_of_vertices()}, std::size_t{mesh.number_of_faces()},
      steps, readSeconds, subdivideSeconds, writeSeconds, seconds(start));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const Failure& f) {
    std::fprintf(stderr, "subdivide: %s\n", f.message.c_str());
    return f.code;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "subdivide: out of memory\n");
    return kIo;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "subdivide: internal error: %s\n", e.what());
    return 1;
  }
}
