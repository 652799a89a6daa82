#pragma once
// Wavefront MTL, the materials an OBJ names with mtllib: of each material
// only what colours the surface, `Kd` (a linear colour) and `map_Kd` (a
// texture that Kd multiplies, with its -clamp option). Internal to formats/mesh.
#include <map>
#include <string>
#include <vector>

#include "formats/mesh/surface_colour.h"

namespace svodag {

struct MtlMaterial {
  LinearRgb kd{1.0f, 1.0f, 1.0f};
  int32_t texture = -1;  // into the textures appended by readMtl
};

// Reads the MTL at `path` into
// `materials`, appending its textures to `textures`; a texture is resolved
// against the MTL's folder and must be a readable file. Throws Error(Input)
// naming the file and line.
void readMtl(const std::string& path, std::map<std::string, MtlMaterial>& materials,
             std::vector<TextureRef>& textures);

}  // namespace svodag
