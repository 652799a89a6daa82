#include "pipeline/colour_merge.h"

#include <fcntl.h>
#include <unistd.h>
#include <xxhash.h>

#include <algorithm>
#include <cerrno>

#include "core/error.h"
#include "formats/file_io.h"
#include "formats/xxh3_stream.h"

namespace svodag {

namespace {

// Bytes read and written at a time, a multiple of a triple.
constexpr uint64_t kChunk = uint64_t{3} << 18;

// One level's file being made, and its checksum as it is written.
class LevelWriter {
 public:
  // Unflushed: its checksum is in the journal, checked before reuse.
  explicit LevelWriter(const std::string& path) : file_(path, false) {}
  void write(const uint8_t* data, size_t bytes) {
    file_.write(data, bytes);
    state_.update(data, bytes);
  }
  void commit() { file_.commit(); }
  uint64_t bytes() const { return file_.written(); }
  uint64_t checksum() const { return state_.digest(); }

 private:
  AtomicFileWriter file_;
  Xxh3Stream state_;
};

}  // namespace

uint64_t tileColoursDigest(const std::vector<TileColourFile>& tiles) {
  std::vector<uint64_t> words;
  for (const TileColourFile& t : tiles)
    words.insert(words.end(),
                 {t.tile, t.checksum, t.root.rgb[0], t.root.rgb[1], t.root.rgb[2], t.root.known});
  return XXH3_64bits(words.data(), 8 * words.size());
}

std::vector<ColourLevelSource> mergeTileColours(const TileGrid& grid,
                                                const std::vector<TileColourFile>& tiles,
                                                const ColourMergeLevels& levels) {
  if (tiles.empty()) throw Error(ErrorKind::Internal, "colour merge: no tiles");
  const int top = grid.tileLevels();
  std::vector<ColourLevelSource> out(size_t(grid.depth) + 1);
  // At and above the tiles: the tiles' roots and their ancestors, summed up
  // and coloured down (the root with no known voxel anywhere is white).
  std::vector<std::vector<CellColourSum>> sums(size_t(top) + 1);
  for (const TileColourFile& t : tiles) {
    if (!sums[size_t(top)].empty() && t.tile <= sums[size_t(top)].back().key)
      throw Error(ErrorKind::Internal, "colour merge: tiles out of order");
    CellColourSum root = t.root;
    root.key = t.tile;
    sums[size_t(top)].push_back(root);
  }
  for (int g = top; g > 0; --g) sums[size_t(g) - 1] = parentSums(sums[size_t(g)]);
  std::vector<Linear16> above = {sums[0][0].known ? meanOf(sums[0][0])
                                                  : Linear16{65535, 65535, 65535}};
  // Each level's file, kept from an earlier run or made by `write`.
  const auto level = [&](int g, uint64_t cells, const auto& write) {
    if (levels.finished(g, cells)) {
      out[size_t(g)] = {{}, levels.path(g), cells};
      return;
    }
    levels.before(g);
    const std::string path = levels.path(g);
    LevelWriter file(path);
    write(file);
    file.commit();
    out[size_t(g)] = {{}, path, cells};
    levels.made(g, cells, file.bytes(), file.checksum());
  };
  std::vector<uint8_t> triples;
  for (int g = 0; g <= top; ++g) {
    std::vector<Linear16> colours =
        g == 0 ? above : cellColours(sums[size_t(g)], sums[size_t(g) - 1], above);
    triples.clear();
    appendSrgb(colours, triples);
    level(g, colours.size(),
          [&](LevelWriter& file) { file.write(triples.data(), triples.size()); });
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
    uint64_t cells = 0;
    for (const TileColourLayout& layout : layouts) cells += layout.cells[size_t(l) - 1];
    level(top + l, cells, [&](LevelWriter& file) {
      for (size_t i = 0; i < tiles.size(); ++i) {
        const TileColourLayout& layout = layouts[i];
        const uint64_t n = layout.cells[size_t(l) - 1];
        if (!layout.known) {
          buffer.clear();
          for (uint64_t c = 0; c < std::min(n, kChunk / 3); ++c)
            buffer.insert(buffer.end(), &rootTriples[3 * i], &rootTriples[3 * i] + 3);
          for (uint64_t done = 0; done < n; done += kChunk / 3)
            file.write(buffer.data(), size_t(3 * std::min(kChunk / 3, n - done)));
          continue;
        }
        const int fd = ::open(tiles[i].path.c_str(), O_RDONLY | O_CLOEXEC);
        if (fd < 0) throwIoError(tiles[i].path, "cannot open", errno);
        try {
          for (uint64_t done = 0; done < 3 * n;) {
            buffer.resize(size_t(std::min(kChunk, 3 * n - done)));
            readExactlyAt(fd, tiles[i].path, buffer.data(), buffer.size(),
                          layout.offsets[size_t(l) - 1] + done);
            file.write(buffer.data(), buffer.size());
            done += buffer.size();
          }
        } catch (...) {
          ::close(fd);
          throw;
        }
        ::close(fd);
      }
    });
  }
  return out;
}

}  // namespace svodag
