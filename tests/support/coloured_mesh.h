#pragma once
// The in-core colour path on a mesh file, for tests and bench/colour: the
// mesh read with colour, voxelized at a depth (conservative, surface), and
// every octree cell's colour per level (what writeSvdag's colourLevels take).
#include <string>
#include <vector>

#include "core/error.h"
#include "core/octree_index.h"
#include "core/reduce.h"
#include "formats/colour_attribute.h"
#include "formats/mesh/triangle_stream.h"
#include "pipeline/octree_colours.h"
#include "pipeline/texture.h"
#include "pipeline/voxelize.h"

namespace svodag::testing {

struct ColouredMesh {
  std::vector<Triangle> triangles;
  std::vector<SurfaceColour> colours;
  std::vector<Texture> textures;
  Bounds bounds{{1e300, 1e300, 1e300}, {-1e300, -1e300, -1e300}};
};

// `textureReader`: the module's path ("": beside the running executable).
inline ColouredMesh readColouredMesh(const std::string& path,
                                     const std::string& textureReader = "") {
  ReadOptions options;
  options.colour = true;
  auto stream = openTriangleStream(path, options);
  ColouredMesh m;
  std::vector<Triangle> part;
  while (stream->next(part, 4096) > 0) {
    if (!stream->colours()) throw Error(ErrorKind::Usage, path + ": the mesh has no colour");
    m.triangles.insert(m.triangles.end(), part.begin(), part.end());
    m.colours.insert(m.colours.end(), stream->colours()->begin(), stream->colours()->end());
  }
  for (const Triangle& t : m.triangles)
    for (const Point3& p : t.v)
      for (int a = 0; a < 3; ++a)
        m.bounds.min[a] = std::min(m.bounds.min[a], p[a]),
        m.bounds.max[a] = std::max(m.bounds.max[a], p[a]);
  m.textures = textureReader.empty() ? readTextures(stream->textures())
                                     : readTextures(stream->textures(), textureReader);
  return m;
}

struct OctreeColouring {
  VoxelSet set;
  Dag dag;
  std::vector<Srgb8> preorder;             // octreeColours
  std::vector<std::vector<Srgb8>> levels;  // per level, Morton order
};

inline OctreeColouring colourOctree(const ColouredMesh& m, int depth, const std::string& name) {
  Voxelizer v(fitGrid(m.bounds, depth, name), depth, VoxelMode::Conservative);
  v.enableColour(m.textures);
  v.add(m.triangles, m.colours);
  OctreeColouring out;
  out.set = v.finish();
  const std::vector<ColourSum> sums = v.takeColourSums();
  out.dag = reduceToDag(buildSvo(out.set));
  out.preorder = octreeColours(out.dag.view(), countOctreeNodes(out.dag.view()),
                               voxelColoursOf(out.set, sums));
  out.levels = colourLevelsOfPreorder(out.dag.view(), out.preorder);
  return out;
}

}  // namespace svodag::testing
