// openTriangleStream(): the reader by the file's extension.
#include "formats/mesh/triangle_stream.h"

#include <algorithm>
#include <cctype>
#include <cstdio>

#include "core/error.h"
#include "formats/file_io.h"
#include "formats/mesh/readers.h"

namespace svodag {

void throwInputError(const std::string& message) {
  // A parse that read zero pages where the file was cut short: the change is the fault.
  if (std::string changed = takeChangedFileOnThisThread(); !changed.empty())
    throw Error(ErrorKind::Io, changed);
  throw Error(ErrorKind::Input, message);
}

void throwColourOutside(const std::string& what, double value) {
  char text[32];
  std::snprintf(text, sizeof text, "%.9g", value);
  throwInputError(what + " is " + text + ", outside [0, 1]");
}

MeshFormat meshFormatOf(const std::string& path) {
  const auto dot = path.find_last_of("./");
  std::string ext = dot == std::string::npos || path[dot] == '/' ? "" : path.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return char(std::tolower(c)); });
  if (ext == "ply") return MeshFormat::Ply;
  if (ext == "obj") return MeshFormat::Obj;
  if (ext == "stl") return MeshFormat::Stl;
  if (ext == "off") return MeshFormat::Off;
  if (ext == "drc") return MeshFormat::Draco;
  if (ext == "gltf" || ext == "glb") return MeshFormat::Gltf;
  const std::string format = ext.empty() ? ", no file extension" : " '." + ext + "'";
  throw Error(ErrorKind::Usage, path + ": unknown mesh format" + format +
                                    " (supported: .ply, .obj, .stl, .off, .drc, .gltf, .glb)");
}

std::unique_ptr<TriangleStream> openTriangleStream(const std::string& path,
                                                   const ReadOptions& options) {
  return openMeshStream(MeshSource{path, std::nullopt}, options);
}

std::unique_ptr<TriangleStream> openTriangleStream(const InputFile& file,
                                                   const ReadOptions& options) {
  return openMeshStream(MeshSource{file.path(), std::nullopt, file.fd()}, options);
}

std::unique_ptr<TriangleStream> openMeshStream(const MeshSource& source,
                                               const ReadOptions& options) {
  switch (meshFormatOf(source.path)) {
    case MeshFormat::Ply:
      return openPlyStream(source, options);
    case MeshFormat::Obj:
      return openObjStream(source, options);
    case MeshFormat::Stl:
      return openStlStream(source, options);
    case MeshFormat::Off:
      return openOffStream(source, options);
    case MeshFormat::Draco:
      return openDracoStream(source, options);
    case MeshFormat::Gltf:
      return openGltfStream(source, options);
  }
  throw Error(ErrorKind::Internal, source.path + ": no reader for this mesh format");
}

}  // namespace svodag

namespace svodag {

std::vector<std::string> meshSideFiles(const TriangleStream& stream) {
  std::vector<std::string> files = stream.filesRead();
  // Texels a reader decoded itself came from a file it read (or the mesh).
  for (const TextureRef& t : stream.textures())
    if (!t.decoded) files.push_back(t.path);
  std::sort(files.begin(), files.end());
  files.erase(std::unique(files.begin(), files.end()), files.end());
  return files;
}

}  // namespace svodag
