#include "pipeline/cell_colours.h"

#include <fcntl.h>
#include <unistd.h>
#include <xxhash.h>

#include <bit>
#include <cerrno>
#include <cstring>

#include "core/error.h"
#include "formats/file_io.h"
#include "pipeline/octree_colours.h"

namespace svodag {

namespace {

constexpr char kTileColourMagic[8] = {'S', 'V', 'D', 'C', 'O', 'L', 'T', '1'};

}  // namespace

std::vector<CellColourSum> parentSums(const std::vector<CellColourSum>& cells) {
  std::vector<CellColourSum> parents;
  for (const CellColourSum& c : cells) {
    if (parents.empty() || parents.back().key != c.key >> 3) parents.push_back({.key = c.key >> 3});
    CellColourSum& p = parents.back();
    for (int k = 0; k < 3; ++k) p.rgb[k] += c.rgb[k];
    p.known += c.known;
  }
  return parents;
}

Linear16 meanOf(const CellColourSum& cell) {
  Linear16 out{};
  // Most cells hold one known voxel or a few: no 64-bit division for them.
  if (cell.known == 1) {
    for (int k = 0; k < 3; ++k) out[size_t(k)] = uint16_t(cell.rgb[k]);
  } else if (cell.rgb[0] <= UINT32_MAX && cell.rgb[1] <= UINT32_MAX && cell.rgb[2] <= UINT32_MAX) {
    // Sums of at most 65536 voxels of 16-bit colours fit 32 bits: the same
    // quotient, from the narrower division.
    const uint32_t known = uint32_t(cell.known), half = known / 2;
    for (int k = 0; k < 3; ++k)
      out[size_t(k)] = uint16_t(uint32_t(uint32_t(cell.rgb[k]) + half) / known);
  } else {
    for (int k = 0; k < 3; ++k)
      out[size_t(k)] = uint16_t((cell.rgb[k] + cell.known / 2) / cell.known);
  }
  return out;
}

std::vector<Linear16> cellColours(const std::vector<CellColourSum>& cells,
                                  const std::vector<CellColourSum>& parents,
                                  const std::vector<Linear16>& parentColours) {
  std::vector<Linear16> out(cells.size());
  size_t p = 0;
  for (size_t i = 0; i < cells.size(); ++i) {
    const CellColourSum& c = cells[i];
    while (p < parents.size() && parents[p].key != c.key >> 3) ++p;
    if (p == parents.size())
      throw Error(ErrorKind::Internal, "cell colours: a cell without its parent");
    out[i] = c.known ? meanOf(c) : parentColours[p];
  }
  return out;
}

void appendSrgb(const std::vector<Linear16>& colours, std::vector<uint8_t>& out) {
  const size_t at = out.size();
  out.resize(at + 3 * colours.size());
  uint8_t* to = out.data() + at;
  const uint8_t* srgb = linear16ToSrgb8Table();
  for (const Linear16& c : colours)
    for (uint16_t v : c) *to++ = srgb[v];
}

TileColours writeTileColours(const VoxelSet& voxels, const std::vector<ColourSum>& sums,
                             int tileDepth, const std::string& path) {
  // The tile's levels from its octants up, their keys inside the tile. The
  // voxels are not kept as cells: one walk over the bricks and the sums
  // gives the octants' sums and each voxel's sRGB code (a voxel without a
  // colour is given its octant's below, once the octants have theirs).
  std::vector<std::vector<CellColourSum>> levels(static_cast<size_t>(tileDepth));
  const uint64_t voxelCount = voxels.voxelCount();
  std::vector<uint8_t> voxelTriples(3 * voxelCount);
  std::vector<uint64_t> unknown(voxelCount / 64 + 1, 0);  // voxel i without a colour: bit i
  const uint8_t* srgb = linear16ToSrgb8Table();
  {
    const uint64_t octantMask = (uint64_t{1} << (3 * tileDepth - 3)) - 1;
    std::vector<CellColourSum>& octants = levels.back();
    size_t s = 0;
    uint64_t index = 0;
    uint8_t* triple = voxelTriples.data();
    for (const Brick& brick : voxels.bricks)
      for (int octant = 0; octant < 8; ++octant) {
        const uint64_t byte = brick.mask >> (8 * octant) & 0xff;
        if (!byte) continue;
        CellColourSum cell{.key = (brick.key << 3 | uint64_t(octant)) & octantMask};
        for (uint64_t bits = byte << (8 * octant); bits; bits &= bits - 1, ++index, triple += 3) {
          const uint64_t key = brick.key << 6 | uint64_t(std::countr_zero(bits));
          while (s < sums.size() && sums[s].key < key) ++s;
          if (s < sums.size() && sums[s].key == key) {
            const std::array<uint16_t, 3> colour = meanColour(sums[s]);
            for (int k = 0; k < 3; ++k) {
              cell.rgb[k] += colour[size_t(k)];
              triple[k] = srgb[colour[size_t(k)]];
            }
            ++cell.known;
          } else {
            unknown[index / 64] |= uint64_t{1} << (index % 64);
          }
        }
        octants.push_back(cell);
      }
  }
  for (int l = tileDepth - 1; l > 0; --l) levels[size_t(l) - 1] = parentSums(levels[size_t(l)]);
  TileColours out;
  out.root = levels[0].at(0);
  const uint32_t header[2] = {uint32_t(tileDepth), out.root.known ? 1u : 0u};
  std::vector<uint8_t> bytes(kTileColourMagic, kTileColourMagic + 8);
  bytes.insert(bytes.end(), reinterpret_cast<const uint8_t*>(header),
               reinterpret_cast<const uint8_t*>(header) + sizeof header);
  for (int l = 1; l <= tileDepth; ++l) {
    const uint64_t cells = l == tileDepth ? voxelCount : levels[size_t(l)].size();
    bytes.insert(bytes.end(), reinterpret_cast<const uint8_t*>(&cells),
                 reinterpret_cast<const uint8_t*>(&cells) + 8);
  }
  if (out.root.known) {
    std::vector<Linear16> above = {meanOf(out.root)};
    for (int l = 1; l < tileDepth; ++l) {
      std::vector<Linear16> colours = cellColours(levels[size_t(l)], levels[size_t(l) - 1], above);
      levels[size_t(l) - 1] = {};
      appendSrgb(colours, bytes);
      above = std::move(colours);
    }
    // The voxels without a colour take their octant's (`above`, in the
    // walk's order).
    uint64_t index = 0;
    size_t octant = 0;
    for (const Brick& brick : voxels.bricks)
      for (int o = 0; o < 8; ++o) {
        const int n = std::popcount(brick.mask >> (8 * o) & 0xff);
        if (!n) continue;
        for (int v = 0; v < n; ++v, ++index)
          if (unknown[index / 64] >> (index % 64) & 1)
            for (int k = 0; k < 3; ++k)
              voxelTriples[3 * index + size_t(k)] = srgb[above[octant][size_t(k)]];
        ++octant;
      }
    bytes.insert(bytes.end(), voxelTriples.begin(), voxelTriples.end());
  }
  // Unflushed, like the tile's DAG: its checksum is checked before reuse.
  AtomicFileWriter file(path, false);
  file.write(bytes.data(), bytes.size());
  file.commit();
  out.bytes = bytes.size();
  out.checksum = XXH3_64bits(bytes.data(), bytes.size());
  return out;
}

TileColourLayout readTileColourLayout(const std::string& path, int tileDepth) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throwIoError(path, "cannot open", errno);
  const size_t headerBytes = 16 + 8 * size_t(tileDepth);
  std::vector<uint8_t> header(headerBytes);
  const off_t fileBytes = ::lseek(fd, 0, SEEK_END);
  try {
    if (fileBytes < off_t(headerBytes))
      throw Error(ErrorKind::Format, path + ": too short for a tile colour file");
    readExactlyAt(fd, path, header.data(), header.size(), 0);
  } catch (...) {
    ::close(fd);
    throw;
  }
  ::close(fd);
  uint32_t fields[2];
  std::memcpy(fields, header.data() + 8, 8);
  if (std::memcmp(header.data(), kTileColourMagic, 8) != 0 || fields[0] != uint32_t(tileDepth))
    throw Error(ErrorKind::Format,
                path + ": not a tile colour file of tile depth " + std::to_string(tileDepth));
  TileColourLayout layout;
  layout.known = fields[1] != 0;
  layout.cells.resize(size_t(tileDepth));
  std::memcpy(layout.cells.data(), header.data() + 16, 8 * size_t(tileDepth));
  uint64_t offset = headerBytes;
  for (uint64_t cells : layout.cells) {
    layout.offsets.push_back(offset);
    if (layout.known) offset += 3 * cells;
  }
  if (uint64_t(fileBytes) != offset)
    throw Error(ErrorKind::Format, path + ": " + std::to_string(fileBytes) +
                                       " bytes, its header says " + std::to_string(offset));
  return layout;
}

}  // namespace svodag
