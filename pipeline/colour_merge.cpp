#include "pipeline/colour_merge.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>

#include "core/error.h"
#include "formats/file_io.h"

namespace svodag {

namespace {

// Bytes read and written at a time, a multiple of a triple.
constexpr uint64_t kChunk = uint64_t{3} << 18;

}  // namespace

std::vector<ColourLevelSource> mergeTileColours(const TileGrid& grid,
                                                const std::vector<TileColourFile>& tiles,
                                                const std::function<std::string(int)>& levelPath) {
  if (tiles.empty()) throw Error(ErrorKind::Internal, "colour merge: no tiles");
  const int top = grid.tileLevels();
  std::vector<ColourLevelSource> out(size_t(grid.depth) + 1);
  // At and above the tiles: the tiles' roots and their ancestors, summed up
  // and coloured down (the root with no known voxel anywhere is white).
  std::vector<std::vector<CellColourSum>> levels(size_t(top) + 1);
  for (const TileColourFile& t : tiles) {
    if (!levels[size_t(top)].empty() && t.tile <= levels[size_t(top)].back().key)
      throw Error(ErrorKind::Internal, "colour merge: tiles out of order");
    CellColourSum root = t.root;
    root.key = t.tile;
    levels[size_t(top)].push_back(root);
  }
  for (int g = top; g > 0; --g) levels[size_t(g) - 1] = parentSums(levels[size_t(g)]);
  std::vector<Linear16> above = {levels[0][0].known ? meanOf(levels[0][0])
                                                    : Linear16{65535, 65535, 65535}};
  std::vector<uint8_t> triples;
  for (int g = 0; g <= top; ++g) {
    std::vector<Linear16> colours =
        g == 0 ? above : cellColours(levels[size_t(g)], levels[size_t(g) - 1], above);
    triples.clear();
    appendSrgb(colours, triples);
    const std::string path = levelPath(g);
    // Unflushed: merged levels live only until the file is written.
    AtomicFileWriter level(path, false);
    level.write(triples.data(), triples.size());
    level.commit();
    out[size_t(g)] = {{}, path, colours.size()};
    above = std::move(colours);
  }
  // Each tile's root colour, for the tiles whose cells all take it.
  std::vector<uint8_t> rootTriples;
  appendSrgb(above, rootTriples);
  // Below the tiles: each tile's level in turn.
  std::vector<TileColourLayout> layouts;
  for (const TileColourFile& t : tiles)
    layouts.push_back(readTileColourLayout(t.path, grid.tileDepth));
  std::vector<uint8_t> buffer;
  for (int l = 1; l <= grid.tileDepth; ++l) {
    const int g = top + l;
    const std::string path = levelPath(g);
    AtomicFileWriter level(path, false);
    uint64_t cells = 0;
    for (size_t i = 0; i < tiles.size(); ++i) {
      const TileColourLayout& layout = layouts[i];
      const uint64_t n = layout.cells[size_t(l) - 1];
      cells += n;
      if (!layout.known) {
        buffer.clear();
        for (uint64_t c = 0; c < std::min(n, kChunk / 3); ++c)
          buffer.insert(buffer.end(), &rootTriples[3 * i], &rootTriples[3 * i] + 3);
        for (uint64_t done = 0; done < n; done += kChunk / 3)
          level.write(buffer.data(), size_t(3 * std::min(kChunk / 3, n - done)));
        continue;
      }
      const int fd = ::open(tiles[i].path.c_str(), O_RDONLY | O_CLOEXEC);
      if (fd < 0) throwIoError(tiles[i].path, "cannot open", errno);
      try {
        for (uint64_t done = 0; done < 3 * n;) {
          buffer.resize(size_t(std::min(kChunk, 3 * n - done)));
          readExactlyAt(fd, tiles[i].path, buffer.data(), buffer.size(),
                        layout.offsets[size_t(l) - 1] + done);
          level.write(buffer.data(), buffer.size());
          done += buffer.size();
        }
      } catch (...) {
        ::close(fd);
        throw;
      }
      ::close(fd);
    }
    level.commit();
    out[size_t(g)] = {{}, path, cells};
  }
  return out;
}

}  // namespace svodag
