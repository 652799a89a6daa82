// libFuzzer target for the mesh readers (formats/mesh/): PLY, OBJ, STL, OFF, Draco, glTF.
//
// Each input is read as each of the formats (glTF as .gltf and .glb), from memory through the
// same entry point openTriangleStream() uses (openMeshStream with a
// MeshSource that carries the bytes; the libFuzzer buffer is exact-size, so
// ASan sees a read one byte past the end), once strictly and once under
// ReadOptions::skipBad, and every stream is drained. The contract under test:
//   - the stream yields triangles or throws svodag::Error of kind Input whose
//     message starts with the name it was given ("fuzz-input.ply:3: ...");
//   - no triangle it yields has a NaN or infinite coordinate, in either mode;
//   - next() returns what it appended, never more than asked for;
//   - without skipBad nothing is skipped, and when the strict read succeeds
//     the skipBad read yields the same triangles (read in other batch sizes).
// Anything else - a crash, an ASan or UBSan report, a leak, another exception
// type (std::bad_alloc from a count nobody checked), a hang - is a bug.
//
// Built by tests/fuzz/CMakeLists.txt with clang++ -fsanitize=fuzzer,address,undefined
// (libdraco and libstb as Debian builds them); run by tests/fuzz/run_fuzz.sh.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "core/error.h"
#include "formats/mesh/readers.h"
#include "formats/mesh/triangle_stream.h"

namespace {

using namespace svodag;

[[noreturn]] void bug(const std::string& name, const char* what, const std::string& detail) {
  std::fprintf(stderr, "fuzz_mesh_readers: %s: %s: %s\n", name.c_str(), what, detail.c_str());
  std::abort();
}

struct Outcome {
  bool failed = false;
  uint64_t triangles = 0;
  uint64_t skipped = 0;
  uint64_t hash = 14695981039346656037ull;  // FNV-1a over the coordinates' bits
};

Outcome drain(const std::string& name, std::string_view bytes, bool skipBad, size_t batch,
              bool colour = false) {
  Outcome outcome;
  ReadOptions options;
  options.skipBad = skipBad;
  options.colour = colour;
  try {
    const auto stream = openMeshStream(MeshSource{name, bytes}, options);
    std::vector<Triangle> out;
    for (;;) {
      const size_t n = stream->next(out, batch);
      if (n != out.size())
        bug(name, "next() returned a count other than what it appended", std::to_string(n));
      if (n > batch) bug(name, "next() appended more triangles than asked for", std::to_string(n));
      if (n == 0) break;
      if (const auto* colours = stream->colours(); colours && colours->size() != n)
        bug(name, "colours() does not hold one colour per triangle",
            std::to_string(colours->size()));
      for (const Triangle& t : out) {
        if (!isFinite(t))
          bug(name, "a triangle with a NaN or infinite coordinate got through",
              skipBad ? "skipBad" : "strict");
        for (const Point3& p : t.v)
          for (double c : p) {
            uint64_t bits;
            std::memcpy(&bits, &c, sizeof bits);
            outcome.hash = (outcome.hash ^ bits) * 1099511628211ull;
          }
      }
      outcome.triangles += n;
    }
    outcome.skipped = stream->skippedTriangles();
    if (!skipBad && outcome.skipped != 0)
      bug(name, "triangles skipped without skipBad", std::to_string(outcome.skipped));
  } catch (const Error& e) {
    const std::string message = e.what();
    if (e.kind() != ErrorKind::Input) bug(name, "an error of a kind other than Input", message);
    if (message.rfind(name + ":", 0) != 0)
      bug(name, "an error message that does not start with the file name", message);
    outcome.failed = true;
  }
  return outcome;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  for (const char* name : {"fuzz-input.ply", "fuzz-input.obj", "fuzz-input.stl", "fuzz-input.off",
                           "fuzz-input.drc", "fuzz-input.gltf", "fuzz-input.glb"}) {
    const Outcome strict = drain(name, bytes, /*skipBad=*/false, 64);
    const Outcome lenient = drain(name, bytes, /*skipBad=*/true, 5);
    // Colour may add errors (a NaN colour), never change the triangles of a file that reads.
    const Outcome coloured = drain(name, bytes, /*skipBad=*/false, 64, /*colour=*/true);
    if (!coloured.failed && (strict.failed || coloured.hash != strict.hash))
      bug(name, "reading colour changed the triangles",
          std::to_string(coloured.triangles) + " triangles with colour");
    if (!strict.failed && (lenient.failed || lenient.skipped != 0 ||
                           lenient.triangles != strict.triangles || lenient.hash != strict.hash))
      bug(name, "skipBad changed the result of a file that reads without errors",
          std::to_string(strict.triangles) + " triangles strictly, " +
              (lenient.failed ? "an error"
                              : std::to_string(lenient.triangles) + " triangles (" +
                                    std::to_string(lenient.skipped) + " skipped)") +
              " under skipBad");
  }
  return 0;
}
