#include "pipeline/stages.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>
#include <set>

#include "core/crash_point.h"
#include "core/error.h"
#include "core/parallel.h"
#include "core/units.h"
#include "formats/file_io.h"
#include "formats/svdag.h"
#include "pipeline/build.h"
#include "pipeline/build_checks.h"
#include "pipeline/compact_stage.h"
#include "pipeline/metadata.h"
#include "pipeline/json_text.h"
#include "pipeline/progress.h"
#include "pipeline/resume.h"
#include "pipeline/texture.h"
#include "pipeline/tile.h"
#include "pipeline/workdir.h"

#include <nlohmann/json.hpp>

namespace svodag {

namespace fs = std::filesystem;

WorldTransform sceneGrid(const Bounds& bounds, const BuildOptions& options,
                         const std::string& sceneName, int& depth) {
  if (options.voxelSize > 0) {
    depth = depthForVoxelSize(bounds, options.voxelSize, sceneName);
    return {bounds.min, options.voxelSize};
  }
  return fitGrid(bounds, depth, sceneName);
}

namespace {

// --max-voxels, up front: a closed unit cube meets a plane in at most
// sqrt(2) (its largest section), so the voxels a triangle touches in
// conservative (and exact) mode are at least its area in voxel units over
// sqrt(2): a sound bound for one triangle. The sum over triangles is none
// (overlapping ones share voxels), so only a triangle alone over the limit
// is refused here; the tiles are checked as they are built.
void refuseTrianglesOverTheVoxelLimit(const std::vector<Triangle>& batch,
                                      const WorldTransform& transform, uint64_t maxVoxels,
                                      const std::string& file) {
  for (const Triangle& t : batch) {
    double u[3][3];
    for (int i = 0; i < 3; ++i)
      for (int a = 0; a < 3; ++a) u[i][a] = (t.v[i][a] - transform.origin[a]) / transform.voxelSize;
    const double e1[3] = {u[1][0] - u[0][0], u[1][1] - u[0][1], u[1][2] - u[0][2]};
    const double e2[3] = {u[2][0] - u[0][0], u[2][1] - u[0][1], u[2][2] - u[0][2]};
    const double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                         e1[0] * e2[1] - e1[1] * e2[0]};
    const double area = 0.5 * std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    const double atLeast = std::floor(area / std::sqrt(2.0) *
                                      (1 - 1e-9));  // below the rounding, never above the truth
    if (atLeast > double(maxVoxels))
      throw Error(ErrorKind::Limit,
                  "the build would exceed its limit of " + std::to_string(maxVoxels) +
                      " voxels: a triangle of " + file + " alone touches at least " +
                      std::to_string(uint64_t(atLeast)) + " voxels (its area is " +
                      std::to_string(uint64_t(area)) +
                      " square voxels; give a larger --max-voxels or a smaller depth)");
  }
}

// The textures a coloured partition's colours index, every input's in
// input order, kept beside the bins so that a tile (on any machine, in any
// later run) reads the same ones: the files by path, and the texels a
// reader decoded itself (glTF's images) in files of their own.
void writeTextureList(const WorkDir& work, const std::vector<TextureRef>& refs) {
  nlohmann::json list = nlohmann::json::array();
  std::map<const void*, size_t> written;  // the ref whose file holds each image's texels
  for (size_t i = 0; i < refs.size(); ++i) {
    const TextureRef& r = refs[i];
    nlohmann::json entry = {
        {"path", r.path}, {"place", r.place}, {"wrap_u", int(r.wrapU)}, {"wrap_v", int(r.wrapV)}};
    // One image under several wrap modes (glTF samplers): its texels once, named by the others.
    if (const auto first = r.decoded ? written.find(r.decoded.get()) : written.end();
        first != written.end()) {
      entry["texels_of"] = first->second;
    } else if (r.decoded) {
      written.emplace(r.decoded.get(), i);
      AtomicFileWriter texels(work.decodedTexture(i), false);
      texels.write(r.decoded->data(), r.decoded->size() * sizeof(float));
      texels.commit();
      entry["width"] = r.width, entry["height"] = r.height;
    }
    list.push_back(entry);
  }
  writeText(work.textures(), jsonText(list, 2));
}

std::vector<TextureRef> readTextureList(const WorkLayout& work) {
  const std::string text = readText(work.textures());
  const auto list = nlohmann::json::parse(text, nullptr, false);
  auto damaged = [&](const std::string& why) {
    return Error(ErrorKind::Format, work.textures() + ": " + why +
                                        " (the partition's list of textures; remove the work "
                                        "directory or give --force)");
  };
  if (!list.is_array()) throw damaged(text.empty() ? "missing" : "not a list of textures");
  std::vector<TextureRef> refs;
  try {
    for (const auto& entry : list) {
      TextureRef r;
      r.path = entry.at("path").get<std::string>();
      r.place = entry.at("place").get<std::string>();
      const int wrapU = entry.at("wrap_u").get<int>(), wrapV = entry.at("wrap_v").get<int>();
      if (wrapU < 0 || wrapU > 2 || wrapV < 0 || wrapV > 2)
        throw damaged("a wrap mode out of range");
      r.wrapU = WrapMode(wrapU), r.wrapV = WrapMode(wrapV);
      if (entry.contains("texels_of")) {
        const size_t first = entry.at("texels_of").get<size_t>();
        if (first >= refs.size() || !refs[first].decoded)
          throw damaged("texture " + std::to_string(refs.size()) + "'s texels_of " +
                        std::to_string(first) + " is not a decoded texture before it");
        r.decoded = refs[first].decoded, r.width = refs[first].width, r.height = refs[first].height;
      } else if (entry.contains("width")) {
        r.width = entry.at("width").get<int>(), r.height = entry.at("height").get<int>();
        if (r.width <= 0 || r.height <= 0 || r.width > 65536 || r.height > 65536)
          throw damaged("a decoded texture of " + std::to_string(r.width) + " x " +
                        std::to_string(r.height) + " texels");
        const std::string path = work.decodedTexture(refs.size());
        auto texels = std::make_shared<std::vector<float>>(size_t(r.width) * size_t(r.height) * 3);
        std::error_code error;
        if (fs::file_size(path, error) != texels->size() * sizeof(float) || error)
          throw damaged(path + " is missing or not " + std::to_string(r.width) + " x " +
                        std::to_string(r.height) + " texels");
        const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
        if (fd < 0) throwIoError(path, "cannot open", errno);
        try {
          readExactlyAt(fd, path, texels->data(), texels->size() * sizeof(float), 0);
        } catch (...) {
          ::close(fd);
          throw;
        }
        ::close(fd);
        r.decoded = std::move(texels);
      }
      refs.push_back(std::move(r));
    }
  } catch (const nlohmann::json::exception& e) {
    throw damaged(e.what());
  }
  return refs;
}

// The textures for the tiles, within their share of --memory.
std::vector<Texture> loadTextures(const BuildContext& c) {
  return readTextures(
      readTextureList(c.work),
      c.options.textureReader.empty() ? defaultTextureReaderPath() : c.options.textureReader,
      c.options.sideFilesUnder, textureBudgetOf(c.memory), c.interrupter);
}

}  // namespace

// Stage 2: the triangles into bins, unless the bins are there and match
// the journal (every extent is checked before a tile trusts it).
std::unique_ptr<TriangleBins> partitionStage(const BuildContext& c,
                                             const std::vector<const InputFile*>& goodInputs,
                                             BuildReport& report) {
  if (const auto e =
          PartitionRecord::last(c.planJournal ? *c.planJournal : c.journal, c.work.journal())) {
    std::error_code error;
    if (std::filesystem::file_size(c.work.bins(), error) == e->binBytes && !error) {
      try {
        auto bins = std::make_unique<TriangleBins>(c.work.bins());
        if (bins->indexChecksum() == e->indexChecksum && bins->coloured() == c.coloured) {
          bins->verify();
          report.binnedTriangles = e->records;
          return bins;
        }
      } catch (const Error&) {
        // damaged: partition again
      }
    }
  }
  if (c.planJournal)
    throw Error(ErrorKind::Input,
                c.work.bins() + ": the plan's bins are missing or damaged (run svodag plan again)");
  const uint64_t binBytes =
      uint64_t(double(report.triangles) *
               double(sizeof(Triangle) + (c.coloured ? sizeof(BinColour) : 0)) * 1.5) +
      (1u << 20);
  checkFreeSpace(c.work.root(), binBytes, "partitioning the triangles");
  checkDiskLimit(c.options.maxDisk, 0, binBytes, "before partitioning the triangles");
  c.interrupter.check("before the partition");
  c.progress.beginStage("partition", report.triangles, "triangles");
  TrianglePartitioner partitioner(c.grid, c.transform, c.binBy, c.work.bins(),
                                  c.memory.partitionBuffer, c.coloured);
  std::vector<Triangle> batch;
  std::vector<BinColour> colours;
  std::vector<TextureRef> textures;  // every input's, in input order
  for (const InputFile* input : goodInputs) {
    auto stream = openTriangleStream(*input, c.read);
    const int32_t textureBase = int32_t(textures.size());
    while (stream->next(batch, kBatchTriangles) > 0) {
      if (c.options.maxVoxels > 0 && c.fill == Fill::Surface &&
          (c.mode == VoxelMode::Conservative || c.mode == VoxelMode::Exact))
        refuseTrianglesOverTheVoxelLimit(batch, c.transform, c.options.maxVoxels, input->path());
      if (c.coloured) {
        // An input without colour among coloured ones: its triangles are uncoloured.
        const std::vector<SurfaceColour>* given = stream->colours();
        colours.assign(batch.size(), BinColour{{}, {}, -1, 0});
        if (given)
          for (size_t i = 0; i < batch.size(); ++i)
            colours[i] = binColourOf((*given)[i], textureBase);
        partitioner.add(batch, colours);
      } else {
        partitioner.add(batch);
      }
      c.progress.advance(batch.size());
      c.progress.addTriangles(batch.size());
      crashPoint("partition-batch");
      c.interrupter.check("while partitioning " + input->path());
    }
    if (c.coloured)
      for (TextureRef& ref : stream->textures()) textures.push_back(std::move(ref));
  }
  // The list first: the journal's partition names bins whose textures are there.
  if (c.coloured) writeTextureList(c.work, textures);
  const PartitionSummary summary = partitioner.finish();
  crashPoint("partition-done");
  c.journal.append(PartitionRecord{.records = summary.records,
                                   .bins = summary.bins,
                                   .binBytes = summary.binBytes,
                                   .indexChecksum = summary.indexChecksum}
                       .fields());
  report.binnedTriangles = summary.records;
  c.progress.endStage();
  return std::make_unique<TriangleBins>(c.work.bins());
}

// Stage 3: the tiles. Each bin feeds its tile (or, for solid fill, every
// tile of its column). Tiles the journal has, whose files check out, stay.
// Returns the tiles that hold voxels, in order.
std::vector<TileDagFile> tileStage(const BuildContext& c, const TriangleBins& bins,
                                   BuildReport& report, std::vector<TileColourFile>* colourFiles) {
  if (c.coloured != bins.coloured())
    throw Error(ErrorKind::Internal, c.work.bins() + ": bins with colour for a build without");
  std::vector<uint64_t> tiles;
  if (c.binBy == BinBy::Tile) {
    tiles = bins.bins();
  } else {
    for (uint64_t column : bins.bins())
      for (int64_t tz = 0; tz < c.grid.tilesPerAxis(); ++tz)
        tiles.push_back(c.grid.tileIndex(int64_t(column / uint64_t(c.grid.tilesPerAxis())),
                                         int64_t(column % uint64_t(c.grid.tilesPerAxis())), tz));
    std::sort(tiles.begin(), tiles.end());
  }
  auto binOf = [&](uint64_t tile) { return c.binBy == BinBy::Tile ? tile : c.grid.columnOf(tile); };
  std::map<uint64_t, TileRecord> finished;
  for (const Journal* journal : c.tileJournals)
    for (const auto& e : journal->entries())
      if (const auto record = TileRecord::parse(e, c.work.journal()))
        finished[record->tile] = *record;
  std::vector<uint64_t> todo;
  uint64_t reused = 0;  // empty tiles too: the progress counts every tile
  // What the finished tiles hold, for the limits (--max-voxels, --max-disk).
  uint64_t keptVoxels = 0, keptBytes = 0, largestTileBytes = 1u << 20;
  for (uint64_t tile : tiles) {
    if (c.shards > 1 && tile % uint64_t(c.shards) != uint64_t(c.shard))
      continue;  // another shard's: not read here
    const auto it = finished.find(tile);
    bool good = it != finished.end();
    if (good && it->second.voxels > 0) {
      std::error_code error;
      good = std::filesystem::exists(c.work.tile(tile), error) &&
             std::filesystem::file_size(c.work.tile(tile), error) == it->second.bytes;
      try {
        // Every byte checked, and the file the journal names.
        good = good &&
               SvdagFile::open(c.work.tile(tile)).contents().headerChecksum == it->second.checksum;
        // A coloured build's tile: its colours too.
        const std::string colours = c.work.tileColours(tile);
        good =
            good && it->second.coloured == c.coloured &&
            (!c.coloured || (std::filesystem::file_size(colours, error) == it->second.colourBytes &&
                             !error && fileChecksum(colours) == it->second.colourChecksum));
      } catch (const Error&) {
        good = false;
      }
    }
    if (!good) {
      todo.push_back(tile);
      continue;
    }
    ++reused;
    // The report counts the tiles that hold voxels, and these among them.
    if (it->second.voxels > 0) ++report.tilesReused;
    keptVoxels += it->second.voxels;
    keptBytes += it->second.bytes + it->second.colourBytes;
  }
  if (!c.buildTiles && !todo.empty()) {
    // A merge builds no tile: say which are missing, and whose they are.
    std::string list;
    std::sort(todo.begin(), todo.end());
    for (size_t i = 0; i < todo.size() && i < 20; ++i)
      list += (i ? ", " : "") + std::to_string(todo[i]);
    if (todo.size() > 20) list += ", ...";
    // For each shard count the shards were run with, the shards they belong to.
    std::set<int> shardCounts;
    for (const std::string& path : c.work.shardJournals())
      shardCounts.insert(std::stoi(path.substr(path.rfind('-') + 1)));
    std::string owners;
    for (int n : shardCounts) {
      std::set<uint64_t> shards;
      for (uint64_t tile : todo) shards.insert(tile % uint64_t(n));
      owners += "; in shards";
      for (uint64_t i : shards) owners += " " + std::to_string(i) + "/" + std::to_string(n);
    }
    throw Error(ErrorKind::Usage, c.work.root() + ": " + std::to_string(todo.size()) + " of " +
                                      std::to_string(tiles.size()) +
                                      " tiles are missing or damaged: tiles " + list + owners +
                                      " (run svodag tile --work " + c.work.root() +
                                      " --shard I/N for them)");
  }
  // The largest bins first, so that no thread is left with a big one at the end.
  report.tilesBuilt = todo.size();
  report.tileJobsReused = reused;
  std::vector<std::pair<uint64_t, uint64_t>> bySize;  // (triangles, tile)
  for (uint64_t tile : todo) bySize.push_back({bins.triangles(binOf(tile)), tile});
  std::stable_sort(bySize.begin(), bySize.end(),
                   [](const auto& a, const auto& b) { return a.first > b.first; });
  for (size_t i = 0; i < todo.size(); ++i) todo[i] = bySize[i].second;
  keptBytes += filesBytes({c.work.bins()});
  // Checked before each tile (the disk: room for one more of the largest so
  // far) and after it (the limits): a build stops at the next tile.
  auto checkLimits = [&](const std::string& where) {
    if (c.options.maxVoxels > 0 && keptVoxels > c.options.maxVoxels)
      throw Error(ErrorKind::Limit, "the build exceeded its limit of " +
                                        std::to_string(c.options.maxVoxels) + " voxels " + where +
                                        " (" + std::to_string(keptVoxels) +
                                        " voxels in its finished tiles; they are kept: run it "
                                        "again with a larger --max-voxels to continue)");
    checkDiskLimit(c.options.maxDisk, keptBytes, 0, where);
  };
  checkLimits("before building the tiles");
  checkFreeSpace(c.work.root(), largestTileBytes, "building the tiles");
  c.interrupter.check("before the tiles");
  c.progress.beginStage("tiles", tiles.size(), "tiles");
  c.progress.advance(reused);
  std::atomic<size_t> next{0};
  std::atomic<bool> failed{false};
  std::mutex finishedLock;
  VoxelizeStats totals;
  report.tileThreads = std::min(
      tileThreads(c.grid.tileDepth, c.memory.total, c.threads, c.fill == Fill::Solid, c.coloured),
      int(std::max<size_t>(1, todo.size())));
  // Each tile in flight gets its share of the half of the budget the tiles
  // have: a tile whose voxels need more (a few triangles across a deep grid)
  // is refused with the figures instead of taking the machine's memory.
  const uint64_t tileShare = c.memory.perTile(report.tileThreads);
  // The textures, read once for every tile (only when a tile is built: a
  // merge never loads the texture reader).
  const std::vector<Texture> textures =
      c.coloured && !todo.empty() ? loadTextures(c) : std::vector<Texture>{};
  onThreads(report.tileThreads, [&](int) {
    try {
      for (size_t i; !failed && (i = next.fetch_add(1)) < todo.size();) {
        const uint64_t tile = todo[i];
        c.interrupter.check("before tile " + std::to_string(tile));
        {
          std::lock_guard guard(finishedLock);
          checkFreeSpace(c.work.root(), largestTileBytes, "building tile " + std::to_string(tile));
        }
        TileOutcome outcome;
        const TileColourJob colourJob{&textures, c.work.tileColours(tile)};
        try {
          outcome = buildTile(c.grid, tile, bins, binOf(tile), c.transform, c.mode, c.fill,
                              c.work.tile(tile), tileShare, c.coloured ? &colourJob : nullptr);
        } catch (const MemoryShareExceeded& e) {
          const uint64_t edge = uint64_t{1} << c.grid.tileDepth;
          throw Error(ErrorKind::Usage,
                      c.sceneName + ": tile " + std::to_string(tile) + " (" + std::to_string(edge) +
                          "^3 voxels) needs " + e.what() + ", more than its " + mibText(tileShare) +
                          " of the " + mibText(c.memory.total) + " --memory on " +
                          std::to_string(report.tileThreads) + " thread" +
                          (report.tileThreads > 1 ? "s" : "") +
                          ": give more --memory or a smaller --depth (finished tiles are kept)");
        }
        crashPoint("tile-built");
        // Solid fill: each tile of a column sees the column's open rays; count them once.
        const bool countRays = c.binBy == BinBy::Tile || c.grid.tileCoord(tile).z == 0;
        TileRecord record{.tile = tile,
                          .voxels = outcome.voxels,
                          .bytes = outcome.fileBytes,
                          .checksum = outcome.headerChecksum,
                          .svoNodes = outcome.svoNodes,
                          .openRays = countRays ? outcome.voxelize.openRays : 0};
        if (c.coloured) {
          const TileColours& colour = outcome.colours;
          record.coloured = true;
          record.colourBytes = colour.bytes;
          record.colourChecksum = colour.checksum;
          for (int k = 0; k < 3; ++k) record.colourRgb[k] = colour.root.rgb[k];
          record.colourKnown = colour.root.known;
        }
        c.journal.append(record.fields());
        crashPoint("tile-journaled");
        {
          std::lock_guard guard(finishedLock);
          finished[tile] = record;
          totals.candidatePairs += outcome.voxelize.candidatePairs;
          totals.exactTests += outcome.voxelize.exactTests;
          keptVoxels += outcome.voxels;
          keptBytes += outcome.fileBytes + outcome.colours.bytes;
          largestTileBytes = std::max(largestTileBytes, outcome.fileBytes);
          checkLimits("at tile " + std::to_string(tile));
        }
        c.progress.advance();
        c.progress.addVoxels(outcome.voxels);
      }
    } catch (...) {
      failed = true;
      throw;
    }
  });
  c.progress.endStage();
  report.candidatePairs = totals.candidatePairs;
  report.exactTests = totals.exactTests;
  if (c.shards > 1) {
    // A shard's report: its own tiles.
    for (uint64_t tile : tiles)
      if (tile % uint64_t(c.shards) == uint64_t(c.shard) && finished.count(tile))
        report.voxels += finished.at(tile).voxels, ++report.tiles;
    return {};
  }

  std::vector<TileDagFile> tileFiles;
  uint64_t openRays = 0;
  for (uint64_t tile : tiles) {
    const TileRecord& r = finished.at(tile);
    report.voxels += r.voxels;
    report.svoNodes += r.svoNodes;
    openRays += r.openRays;
    if (r.voxels == 0) continue;
    tileFiles.push_back({tile, c.work.tile(tile)});
    if (c.coloured && colourFiles) {
      TileColourFile colour{
          .tile = tile, .path = c.work.tileColours(tile), .root = {}, .checksum = r.colourChecksum};
      for (int k = 0; k < 3; ++k) colour.root.rgb[k] = r.colourRgb[k];
      colour.root.known = r.colourKnown;
      colourFiles->push_back(colour);
    }
  }
  report.tiles = tileFiles.size();
  // The octree's nodes above the tiles: the tiles' distinct ancestors.
  std::vector<uint64_t> ancestors;
  for (const auto& t : tileFiles) ancestors.push_back(t.tile);
  for (int g = c.grid.tileLevels() - 1; g >= 0; --g) {
    for (uint64_t& key : ancestors) key >>= 3;
    ancestors.erase(std::unique(ancestors.begin(), ancestors.end()), ancestors.end());
    report.svoNodes += ancestors.size();
  }
  if (tileFiles.empty())
    throw Error(
        ErrorKind::Input,
        c.sceneName + (c.fill == Fill::Solid
                           ? ": no voxel centre is inside the mesh (is it closed? " +
                                 std::to_string(openRays) + " rays met it an odd number of times)"
                           : ": no voxels (the mesh lies outside the grid)"));

  return tileFiles;
}

namespace {

// What a level-by-level stage does after each level: a progress step, the
// crash point tests stop or kill it at, and a check for a stop.
std::function<void(int)> afterEachLevel(const BuildContext& c, const char* point,
                                        const std::string& doing) {
  return [&c, point, doing](int g) {
    c.progress.advance();
    crashPoint(point);
    c.interrupter.check("after " + doing + " level " + std::to_string(g));
  };
}

}  // namespace

// Stage 4: merge the tiles level by level, then the levels above them.
MergedDag mergeStage(const BuildContext& c, const std::vector<TileDagFile>& tileFiles,
                     BuildReport& report) {
  c.work.clearLevels();  // what a killed merge left
  std::vector<std::string> tilePaths;
  for (const auto& t : tileFiles) tilePaths.push_back(t.path);
  // The merged levels, and per level a remapped copy of the tiles' level and its map.
  const uint64_t tileBytes = filesBytes(tilePaths);
  checkFreeSpace(c.work.root(), 3 * tileBytes, "before merging the tiles");
  checkDiskLimit(c.options.maxDisk, tileBytes + filesBytes({c.work.bins()}), 3 * tileBytes,
                 "before merging the tiles");
  c.interrupter.check("before the merge");
  c.progress.beginStage("merge", uint64_t(c.grid.depth - 1), "levels");
  MergeOptions merge;
  merge.levelPath = [&](int g) { return c.work.level(g); };
  merge.scratchPath = [&](const std::string& name) { return c.work.scratch(name); };
  merge.onLevel = afterEachLevel(c, "merge-level", "merging");
  merge.threads = c.threads;
  merge.bufferBytes = c.memory.mergeBuffers;
  merge.interrupter = &c.interrupter;
  MergedDag merged = mergeTileDags(c.grid, tileFiles, merge);
  c.progress.advance(uint64_t(c.grid.tileLevels()));
  c.progress.endStage();
  for (uint64_t n : merged.nodesPerLevel) report.dagNodes += n;
  report.mergeBufferBytes = merged.bufferPerTile;

  return merged;
}

// Stage 4, colour: the levels' colour files beside the merged levels.
std::vector<ColourLevelSource> colourMergeStage(const BuildContext& c,
                                                const std::vector<TileColourFile>& colourFiles) {
  if (!c.coloured) return {};
  std::vector<std::string> paths;
  for (const auto& t : colourFiles) paths.push_back(t.path);
  checkFreeSpace(c.work.root(), filesBytes(paths) + (1u << 20), "before merging the colours");
  c.interrupter.check("before merging the colours");
  c.progress.beginStage("colour", uint64_t(c.grid.depth) + 1, "levels");
  // The levels an earlier run finished for these tiles are kept (each
  // level's last record; its file checked against it).
  const uint64_t tiles = tileColoursDigest(colourFiles);
  std::map<int, ColourLevelRecord> finished;
  for (const std::vector<std::string>& entry : c.journal.entries())
    if (const auto r = ColourLevelRecord::parse(entry, c.work.journal())) finished[r->level] = *r;
  ColourMergeLevels levels;
  levels.path = [&](int g) { return c.work.colourLevel(g); };
  levels.finished = [&](int g, uint64_t cells) {
    const auto r = finished.find(g);
    if (r == finished.end() || r->second.tiles != tiles || r->second.cells != cells ||
        r->second.bytes != 3 * cells)
      return false;
    const std::string path = c.work.colourLevel(g);
    std::error_code error;
    if (fs::file_size(path, error) != r->second.bytes || error ||
        fileChecksum(path) != r->second.checksum)
      return false;
    c.progress.advance();
    return true;
  };
  levels.before = [&](int) {
    crashPoint("colour-level");
    c.interrupter.check("while merging the colours");
  };
  levels.made = [&](int g, uint64_t cells, uint64_t bytes, uint64_t checksum) {
    c.journal.append(ColourLevelRecord{
        .level = g, .tiles = tiles, .cells = cells, .bytes = bytes, .checksum = checksum}
                         .fields());
    c.progress.advance();
  };
  std::vector<ColourLevelSource> merged = mergeTileColours(c.grid, colourFiles, levels);
  c.progress.endStage();
  return merged;
}

// Stage 4b, for compact levels: the merged levels reduced and encoded, into
// levels/ beside them (a rerun merges again, so it reduces again).
std::vector<LevelSource> compactStage(const BuildContext& c, const std::vector<LevelSource>& plain,
                                      BuildReport& report) {
  const uint64_t plainBytes = [&] {
    uint64_t bytes = 0;
    for (const LevelSource& level : plain) bytes += levelByteCount(level);
    return bytes;
  }();
  // The compact levels are smaller than the plain ones they come from.
  checkFreeSpace(c.work.root(), plainBytes, "before reducing the merged levels");
  checkDiskLimit(c.options.maxDisk, filesBytes({c.work.bins()}) + plainBytes, plainBytes,
                 "before reducing the merged levels");
  c.interrupter.check("before reducing the merged levels");
  c.progress.beginStage("compact", uint64_t(c.grid.depth - 1), "levels");
  CompactStageOptions options;
  options.group = SymmetryGroup(c.options.symmetry);
  options.levelPath = [&](int g) { return c.work.scratch("compact-" + std::to_string(g)); };
  options.spillPath = [&](const std::string& name) { return c.work.scratch(name); };
  options.beforeSpilling = [&](uint64_t bytes) {
    checkFreeSpace(c.work.root(), plainBytes + bytes, "before spilling the compact stage's runs");
    checkDiskLimit(c.options.maxDisk, filesBytes({c.work.bins()}) + plainBytes, plainBytes + bytes,
                   "before spilling the compact stage's runs");
  };
  options.onLevel = afterEachLevel(c, "compact-level", "reducing");
  options.threads = c.threads;
  options.memoryLimit = c.memory.compactLevels;
  options.interrupter = &c.interrupter;
  const CompactedDag compacted = compactMergedLevels(c.grid.depth, plain, options);
  c.progress.endStage();
  report.dagNodes = compacted.nodes;
  return compacted.levels;
}

// Stage 5: the file, atomically: it exists whole or not at all.
// The journal says "done" with the file's header checksum and size before
// the file is renamed into place: a run killed after the rename finds its
// output finished (finishWrittenBuild), one killed before it writes it again.
void writeStage(const BuildContext& c, const MergedDag& merged,
                const std::vector<ColourLevelSource>& colourLevels,
                const std::vector<SourceFile>& sources, BuildReport& report) {
  std::vector<LevelSource> levels = merged.levels();
  if (c.options.symmetry != 0) levels = compactStage(c, levels, report);
  std::vector<std::string> levelFiles;
  for (const LevelSource& level : levels)
    if (!level.file.empty()) levelFiles.push_back(level.file);
  const std::string outputDir = std::filesystem::path(c.options.output).parent_path().string();
  std::vector<std::string> colourFiles;
  for (const ColourLevelSource& level : colourLevels) colourFiles.push_back(level.file);
  checkFreeSpace(outputDir.empty() ? "." : outputDir,
                 filesBytes(levelFiles) + filesBytes(colourFiles) + (1u << 20),
                 "writing " + c.options.output);
  c.interrupter.check("before writing " + c.options.output);
  c.progress.beginStage("write", 1, "files");
  WriteOptions write{
      .flushToDisk = true,
      .afterSection =
          [&] {
            crashPoint("write-section");
            c.interrupter.check("while writing " + c.options.output);
          },
      .beforeRename =
          [&](uint64_t headerChecksum, uint64_t bytes) {
            // The command checked the output at its start; another build
            // with its own work directory may have written it since.
            if (!c.options.force && pathExists(c.options.output))
              throw Error(ErrorKind::Usage, c.options.output +
                                                ": exists already (written while this build ran); "
                                                "give --force to replace it (" +
                                                c.work.root() + " keeps the finished work)");
            c.journal.append(DoneRecord{.headerChecksum = headerChecksum, .bytes = bytes}.fields());
          }};
  write.symmetryGroup = c.options.symmetry;
  // The colour levels go to the writer here (docs/colour.md): files of raw
  // triples, one per level, root first; none without colour.
  write.colourLevels = colourLevels;
  write.colourMaxError = c.options.colourMaxError;
  writeSvdagLevels(c.options.output, c.grid.depth, levels, c.transform, report.voxels,
                   buildMetadata(c.options, sources, c.grid.depth, c.transform, report.triangles,
                                 report.skippedTriangles, report.voxels),
                   write);
  crashPoint("output-renamed");
  report.fileBytes = fileBytes(c.options.output);
  c.progress.advance();
  c.progress.endStage();
}

std::optional<BuildReport> outputTheJournalNames(const Journal& journal,
                                                 const std::string& journalPath,
                                                 const std::string& output, int symmetry) {
  try {
    const std::optional<DoneRecord> done = DoneRecord::last(journal, journalPath);
    if (!done) return std::nullopt;
    const SvdagFile file = SvdagFile::open(output);
    const SvdagContents& c = file.contents();
    if (c.headerChecksum != done->headerChecksum || c.fileBytes != done->bytes ||
        c.symmetryGroup != symmetry)
      return std::nullopt;
    BuildReport report;
    report.voxels = c.voxelCount;
    report.fileBytes = c.fileBytes;
    report.depth = c.dag.depth;
    return report;
  } catch (const Error&) {
    return std::nullopt;  // not a record or a file this run wrote
  }
}

}  // namespace svodag
