#pragma once
// Wavefront MTL, the materials an OBJ names with mtllib: of each material
// only what colours the surface, `Kd` (a linear colour) and `map_Kd` (a
// texture that Kd multiplies, with its -clamp option). Internal to formats/mesh.
#include <map>
#include <string>
#include <tuple>
#include <vector>

#include "formats/mesh/surface_colour.h"

namespace svodag {

struct MtlMaterial {
  LinearRgb kd{1.0f, 1.0f, 1.0f};
  int32_t texture = -1;  // into MtlTextures::named, or -1
  // Why its Kd is no colour ("m.mtl:2: Kd is 255, outside [0, 1]", "Kd needs 1
  // or 3 finite numbers") and why its map_Kd cannot be read ("m.mtl:3: texture
  // .../gone.png: No such file or directory", an option not supported): thrown
  // when a triangle of a face that uses the material is read, not before.
  std::string kdFault, textureFault;
};

// The textures the MTLs of one OBJ name: each image under each wrap mode
// once, however many maps name it (a texture is read whole, and an MTL of a
// million maps of one image must not read it a million times), however it
// is spelled (t.png, ./t.png, a symlink to it: the same file, its device and
// inode). Only those a face uses are listed, and so decoded: an unused
// material's texture costs nothing.
struct MtlTextures {
  struct Named {
    TextureRef ref;
    int32_t listed = -1;  // into `list` once a face uses it
  };
  std::vector<Named> named;      // every map_Kd's texture
  std::vector<TextureRef> list;  // those used, in the order of first use
  std::map<std::tuple<uint64_t, uint64_t, WrapMode, WrapMode>, int32_t> index;  // into `named`
  // The index of `texture` (the file of device `device`, inode `inode`) in
  // `named`, added if it is new.
  int32_t add(TextureRef texture, uint64_t device, uint64_t inode);
  // The index in `list` of named texture `n`, listed at its first use.
  int32_t use(int32_t n);
};

// Reads the MTL at `path` into
// `materials`, adding its textures to `textures`; a texture is resolved
// against the MTL's folder (under `sideFilesUnder` unless it is empty:
// side_files.h); a fault of a Kd or map_Kd line (a Kd outside [0, 1], a texture that is
// not a readable regular file) is the material's kdFault or textureFault. Throws
// Error(Input) naming the file and line for the rest (a Kd before any newmtl).
void readMtl(const std::string& path, std::map<std::string, MtlMaterial>& materials,
             MtlTextures& textures, const std::string& sideFilesUnder);

}  // namespace svodag
