#include "pipeline/cell_colours.h"

#include <fcntl.h>
#include <unistd.h>

#include <bit>
#include <cerrno>
#include <cstring>

#include "core/error.h"
#include "formats/file_io.h"
#include "formats/xxh3_stream.h"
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
  } else if (cell.known <= 8 && (cell.rgb[0] | cell.rgb[1] | cell.rgb[2]) < (1u << 19)) {
    // An octant's (at most 8 voxels): x / d as x * ceil(2^32 / d) >> 32,
    // exact for x < 2^20 (the error x * (ceil(2^32 / d) * d - 2^32) / 2^32
    // stays under 1 / d).
    static constexpr uint64_t kReciprocal[9] = {0,
                                                1ull << 32,
                                                (1ull << 32) / 2,
                                                ((1ull << 32) + 2) / 3,
                                                (1ull << 32) / 4,
                                                ((1ull << 32) + 4) / 5,
                                                ((1ull << 32) + 5) / 6,
                                                ((1ull << 32) + 6) / 7,
                                                (1ull << 32) / 8};
    const uint64_t reciprocal = kReciprocal[cell.known], half = cell.known / 2;
    for (int k = 0; k < 3; ++k) out[size_t(k)] = uint16_t((cell.rgb[k] + half) * reciprocal >> 32);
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

namespace {

// The tile's cells summed level by level in one walk over its octants (in
// Morton order, so each cell's children come together): a cell's sum is
// finished when the walk leaves it, coded to sRGB then (a cell with a known
// voxel) or noted to take its parent's code (one without), and added to its
// parent. Only the codes are kept, 3 bytes a cell: what the file holds.
class TileCellCoder {
 public:
  explicit TileCellCoder(int tileDepth)
      : depth_(tileDepth),
        codes_(size_t(tileDepth)),
        open_(size_t(tileDepth)),
        unknown_(size_t(tileDepth)) {}

  // Level tileDepth: the voxels' codes, written in place by the walk.
  std::vector<uint8_t>& voxelCodes() { return codes_.back(); }
  // The voxel `index` has no colour: it takes its octant's, the one being summed.
  void unknownVoxel(uint64_t index) { unknown_.back().push_back({index, octants()}); }
  // Opens the octant of key `octant` (inside the tile): the cells above it
  // that the walk leaves are finished first.
  void openOctant(uint64_t octant) {
    const int octantLevel = depth_ - 1;
    if (started_) {
      int changed = octantLevel;  // the highest level whose cell is another
      for (int l = 1; l < octantLevel; ++l)
        if (octant >> (3 * (octantLevel - l)) != open_[size_t(l)].key) {
          changed = l;
          break;
        }
      for (int l = octantLevel - 1; l >= changed; --l) finish(l);
      for (int l = changed; l < octantLevel; ++l)
        open_[size_t(l)] = {.key = octant >> (3 * (octantLevel - l))};
    } else {
      for (int l = 1; l < octantLevel; ++l)
        open_[size_t(l)] = {.key = octant >> (3 * (octantLevel - l))};
      started_ = true;
    }
    open_[size_t(octantLevel)] = {.key = octant};
  }
  // The known voxels of the open octant, summed by the caller (in registers:
  // a sum in memory per voxel waits on its own store).
  void addVoxels(uint64_t r, uint64_t g, uint64_t b, uint64_t known) {
    CellColourSum& cell = open_.back();
    cell.rgb[0] += r, cell.rgb[1] += g, cell.rgb[2] += b;
    cell.known += known;
  }
  void closeOctant() { finish(depth_ - 1); }

  // Every cell finished; the root's sums.
  CellColourSum finishAll() {
    if (started_)
      for (int l = depth_ - 2; l >= 1; --l) finish(l);
    return open_[0];
  }
  // The unknown cells' codes, from the top down (each its parent's);
  // `root` the root's code.
  void fillUnknown(const std::array<uint8_t, 3>& root) {
    for (size_t l = 0; l < codes_.size(); ++l)
      for (const Unknown& u : unknown_[l]) {
        const uint8_t* from = l == 0 ? root.data() : &codes_[l - 1][3 * u.parent];
        std::memcpy(&codes_[l][3 * u.cell], from, 3);
      }
  }
  // Level l's codes (1 .. tileDepth).
  const std::vector<uint8_t>& codes(int l) const { return codes_[size_t(l) - 1]; }
  uint64_t cells(int l) const { return codes(l).size() / 3; }

 private:
  struct Unknown {
    uint64_t cell, parent;  // indices on the cell's level and its parent's
  };
  uint64_t octants() const { return codes_[size_t(depth_) - 2].size() / 3; }

  // The open cell of level l (1 .. tileDepth - 1) is complete.
  void finish(int l) {
    const CellColourSum& cell = open_[size_t(l)];
    std::vector<uint8_t>& codes = codes_[size_t(l) - 1];
    const uint64_t index = codes.size() / 3;
    codes.resize(codes.size() + 3);  // one growth check, not three
    if (cell.known) {
      const Linear16 mean = meanOf(cell);
      const uint8_t* srgb = linear16ToSrgb8Table();
      uint8_t* code = &codes[3 * index];
      code[0] = srgb[mean[0]], code[1] = srgb[mean[1]], code[2] = srgb[mean[2]];
    } else {
      // The parent open now is the next of its level: its index is that count.
      const uint64_t parent = l == 1 ? 0 : codes_[size_t(l) - 2].size() / 3;
      unknown_[size_t(l) - 1].push_back({index, parent});
    }
    CellColourSum& parent = open_[size_t(l) - 1];
    for (int k = 0; k < 3; ++k) parent.rgb[k] += cell.rgb[k];
    parent.known += cell.known;
  }

  int depth_;
  std::vector<std::vector<uint8_t>> codes_;  // per level 1 .. tileDepth (index l - 1)
  std::vector<CellColourSum> open_;          // per level 0 .. tileDepth - 1: the cell being summed
  std::vector<std::vector<Unknown>> unknown_;  // per level 1 .. tileDepth (index l - 1)
  bool started_ = false;
};

}  // namespace

TileColours writeTileColours(const VoxelSet& voxels, const std::vector<VoxelSums>& sums,
                             int tileDepth, const std::string& path) {
  // One walk over the bricks and the sums gives each voxel's code and every
  // cell's above it (TileCellCoder); the unknown take theirs after it.
  TileCellCoder coder(tileDepth);
  const uint64_t voxelCount = voxels.voxelCount();
  if (!sums.empty() && sums.size() != voxelCount)
    throw Error(ErrorKind::Internal, "tile colours: " + std::to_string(sums.size()) + " sums for " +
                                         std::to_string(voxelCount) + " voxels");
  std::vector<uint8_t>& voxelCodes = coder.voxelCodes();
  voxelCodes.resize(3 * voxelCount);
  const uint8_t* srgb = linear16ToSrgb8Table();
  {
    const uint64_t octantMask = (uint64_t{1} << (3 * tileDepth - 3)) - 1;
    uint64_t index = 0;
    uint8_t* triple = voxelCodes.data();
    for (const Brick& brick : voxels.bricks)
      for (int octant = 0; octant < 8; ++octant) {
        const uint64_t byte = brick.mask >> (8 * octant) & 0xff;
        if (!byte) continue;
        coder.openOctant((brick.key << 3 | uint64_t(octant)) & octantMask);
        uint64_t r = 0, g = 0, b = 0, known = 0;
        for (uint64_t bits = byte; bits; bits &= bits - 1, ++index, triple += 3) {
          if (!sums.empty() && sums[index].weight != 0) {
            const Linear16 colour = meanColour(sums[index].weight, sums[index].rgb);
            r += colour[0], g += colour[1], b += colour[2], ++known;
            triple[0] = srgb[colour[0]], triple[1] = srgb[colour[1]], triple[2] = srgb[colour[2]];
          } else {
            coder.unknownVoxel(index);
          }
        }
        coder.addVoxels(r, g, b, known);
        coder.closeOctant();
      }
  }
  TileColours out;
  out.root = coder.finishAll();
  if (out.root.known) {
    const Linear16 root = meanOf(out.root);
    coder.fillUnknown({srgb[root[0]], srgb[root[1]], srgb[root[2]]});
  }
  // The header, then (when a voxel is known) each level's codes.
  std::vector<uint8_t> header(kTileColourMagic, kTileColourMagic + 8);
  const uint32_t fields[2] = {uint32_t(tileDepth), out.root.known ? 1u : 0u};
  header.insert(header.end(), reinterpret_cast<const uint8_t*>(fields),
                reinterpret_cast<const uint8_t*>(fields) + sizeof fields);
  for (int l = 1; l <= tileDepth; ++l) {
    const uint64_t cells = coder.cells(l);
    header.insert(header.end(), reinterpret_cast<const uint8_t*>(&cells),
                  reinterpret_cast<const uint8_t*>(&cells) + 8);
  }
  Xxh3Stream state;
  // Unflushed, like the tile's DAG: its checksum is checked before reuse.
  AtomicFileWriter file(path, false);
  const auto put = [&](const std::vector<uint8_t>& bytes) {
    file.write(bytes.data(), bytes.size());
    state.update(bytes.data(), bytes.size());
    out.bytes += bytes.size();
  };
  put(header);
  if (out.root.known)
    for (int l = 1; l <= tileDepth; ++l) put(coder.codes(l));
  file.commit();
  out.checksum = state.digest();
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
