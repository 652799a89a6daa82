#include "pipeline/resume.h"

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/crash_point.h"
#include "core/error.h"
#include "formats/file_io.h"
#include "pipeline/build.h"
#include "pipeline/json_text.h"
#include "pipeline/workdir.h"

namespace svodag {

std::vector<SideFile> sideFilesNow(const std::vector<std::string>& paths) {
  std::vector<SideFile> files;
  for (const std::string& path : paths) {
    SideFile f{std::filesystem::absolute(path).lexically_normal().string(), 0, "missing"};
    try {
      const InputFile file(path);
      f.bytes = file.bytes(), f.xxh3 = hex64(file.checksum());
    } catch (const Error&) {
      // A manifest that names the file differs; the reader says what is wrong with it.
    }
    files.push_back(f);
  }
  return files;
}

std::vector<std::string> sideFilesOfManifest(const std::string& manifest) {
  const auto m = nlohmann::json::parse(manifest, nullptr, false);
  std::vector<std::string> paths;
  if (m.is_object() && m.contains("side_files") && m["side_files"].is_object())
    for (auto it = m["side_files"].begin(); it != m["side_files"].end(); ++it)
      paths.push_back(it.key());
  return paths;
}

namespace {

nlohmann::json sideFilesJson(const std::vector<SideFile>& files) {
  nlohmann::json out = nlohmann::json::object();
  for (const SideFile& f : files) out[f.path] = {{"bytes", f.bytes}, {"xxh3", f.xxh3}};
  return out;
}

}  // namespace

std::string sideFileChanges(const std::string& manifest) {
  const auto m = nlohmann::json::parse(manifest, nullptr, false);
  if (!m.is_object() || !m.contains("side_files")) return "";
  const nlohmann::json now = sideFilesJson(sideFilesNow(sideFilesOfManifest(manifest)));
  return manifestDifferences(jsonText(nlohmann::json{{"side_files", m["side_files"]}}),
                             jsonText(nlohmann::json{{"side_files", now}}));
}

std::string manifestJson(const std::vector<InputFile>& inputs,
                         const std::vector<uint64_t>& checksums, const BuildOptions& o,
                         int tileDepth, const std::vector<SideFile>& sideFiles) {
  nlohmann::json files = nlohmann::json::array();
  for (size_t i = 0; i < inputs.size(); ++i)
    files.push_back(
        {{"path", std::filesystem::absolute(inputs[i].path()).lexically_normal().string()},
         {"bytes", inputs[i].bytes()},
         {"mtime_ns", inputs[i].mtimeNs()},
         {"xxh3", hex64(checksums[i])}});
  nlohmann::json manifest{{"svodag_work", 1},
                          {"inputs", files},
                          {"parameters",
                           {{"depth", o.depth},
                            {"voxel_size", o.voxelSize},
                            {"mode", o.mode},
                            {"fill", o.fill},
                            {"skip_bad", o.skipBad},
                            {"strict", o.strict},
                            {"colour", o.colour},
                            {"colour_error", o.colourMaxError},
                            {"tile_depth", tileDepth}}}};
  // Keyed by path, so that a refusal names the file that changed; absent
  // without any, so that a build without colour has the manifest it had.
  if (!sideFiles.empty()) manifest["side_files"] = sideFilesJson(sideFiles);
  return jsonText(manifest, 2);
}

bool sameBuildButTileDepth(const std::string& before, const std::string& now, int& oldTileDepth) {
  auto old = nlohmann::json::parse(before, nullptr, false);
  auto current = nlohmann::json::parse(now, nullptr, false);
  if (old.is_discarded() || !old.contains("parameters") || !old["parameters"].is_object())
    return false;
  const auto& oldTile = old["parameters"]["tile_depth"];
  oldTileDepth = oldTile.is_number_integer() ? oldTile.get<int>() : 0;
  old["parameters"].erase("tile_depth");
  current["parameters"].erase("tile_depth");
  return old == current;
}

BuildOptions optionsOfManifest(const std::string& manifest, const std::string& path) {
  const auto m = nlohmann::json::parse(manifest, nullptr, false);
  if (m.is_discarded() || !m.contains("inputs") || !m.contains("parameters"))
    throw Error(ErrorKind::Format, path + ": not a manifest of svodag");
  BuildOptions o;
  try {
    for (const auto& f : m["inputs"]) o.inputs.push_back(f.at("path").get<std::string>());
    const auto& q = m["parameters"];
    o.depth = q.at("depth").get<int>();
    o.voxelSize = q.at("voxel_size").get<double>();
    o.mode = q.at("mode").get<std::string>();
    o.fill = q.at("fill").get<std::string>();
    o.skipBad = q.at("skip_bad").get<bool>();
    o.strict = q.at("strict").get<bool>();
    o.tileDepth = q.at("tile_depth").get<int>();
    o.colour = q.value("colour", true);  // a plan made before colour reads colour
    o.colourMaxError = q.value("colour_error", 0);
  } catch (const nlohmann::json::exception& e) {
    throw Error(ErrorKind::Format, path + ": " + e.what());
  }
  return o;
}

void adoptManifest(const WorkDir& work, Journal& journal, const std::string& before,
                   const std::string& manifest, bool force) {
  if (const std::string differences = before.empty() ? "" : manifestDifferences(before, manifest);
      !differences.empty()) {
    if (!force)
      throw Error(ErrorKind::Usage,
                  work.root() + ": this work directory holds another build; what differs:\n" +
                      differences + "give --force to start over, or another --work directory");
    journal.clear();
    work.removeArtifacts();
  }
  if (before != manifest) writeText(work.manifest(), manifest);
}

std::string readText(const std::string& path) {
  std::error_code error;
  const bool exists = std::filesystem::exists(path, error);
  crashPoint("resume-read", error);
  if (error) throwIoError(path, "cannot read", error);
  if (!exists) return "";
  // Read by system calls, not a stream: a failed read keeps its errno.
  std::string text;
  readFileInChunks(path, [&](const char* data, size_t bytes) { text.append(data, bytes); });
  return text;
}

void writeText(const std::string& path, const std::string& text) {
  AtomicFileWriter out(path);
  out.write(text.data(), text.size());
  out.commit();
}

uint64_t journalCount(const std::string& text, const std::string& journal) {
  if (text.empty() || text.size() > 19 || text.find_first_not_of("0123456789") != std::string::npos)
    throw Error(ErrorKind::Format, journal + ": expected a count, found '" + text +
                                       "' (remove the work directory or give --force)");
  return std::stoull(text);
}

const std::vector<std::string>* lastEntry(const Journal& journal, const std::string& step) {
  const auto& entries = journal.entries();
  for (auto it = entries.rbegin(); it != entries.rend(); ++it)
    if (!it->empty() && (*it)[0] == step) return &*it;
  return nullptr;
}

// "scan TRIANGLES SKIPPED MINX MINY MINZ MAXX MAXY MAXZ [BAD-INPUT ...] [coloured]"
std::vector<std::string> ScanRecord::fields() const {
  std::vector<std::string> e = {"scan", std::to_string(triangles), std::to_string(skipped)};
  for (int a = 0; a < 3; ++a) e.push_back(exactDouble(bounds.min[a]));
  for (int a = 0; a < 3; ++a) e.push_back(exactDouble(bounds.max[a]));
  for (uint64_t b : badInputs) e.push_back(std::to_string(b));
  if (coloured) e.push_back("coloured");
  return e;
}

std::optional<ScanRecord> ScanRecord::last(const Journal& journal, const std::string& where) {
  constexpr size_t kTriangles = 1, kSkipped = 2, kMin = 3, kMax = 6, kBadInputs = 9;
  const auto* e = lastEntry(journal, "scan");
  if (!e || e->size() < kBadInputs) return std::nullopt;
  ScanRecord r;
  r.triangles = journalCount((*e)[kTriangles], where);
  r.skipped = journalCount((*e)[kSkipped], where);
  for (int a = 0; a < 3; ++a) {
    r.bounds.min[a] = parseExactDouble((*e)[kMin + a], where);
    r.bounds.max[a] = parseExactDouble((*e)[kMax + a], where);
  }
  size_t end = e->size();
  if (end > kBadInputs && (*e)[end - 1] == "coloured") r.coloured = true, --end;
  for (size_t i = kBadInputs; i < end; ++i) r.badInputs.push_back(journalCount((*e)[i], where));
  return r;
}

// "partition RECORDS BINS BIN-BYTES INDEX-CHECKSUM"
std::vector<std::string> PartitionRecord::fields() const {
  return {"partition", std::to_string(records), std::to_string(bins), std::to_string(binBytes),
          hex64(indexChecksum)};
}

std::optional<PartitionRecord> PartitionRecord::last(const Journal& journal,
                                                     const std::string& where) {
  const auto* e = lastEntry(journal, "partition");
  if (!e || e->size() < 5) return std::nullopt;
  return PartitionRecord{.records = journalCount((*e)[1], where),
                         .bins = journalCount((*e)[2], where),
                         .binBytes = journalCount((*e)[3], where),
                         .indexChecksum = parseHex64((*e)[4], where)};
}

// "tile INDEX VOXELS BYTES HEADER-CHECKSUM SVO-NODES OPEN-RAYS", and for a
// coloured build's tile " COLOUR-BYTES COLOUR-CHECKSUM RED GREEN BLUE KNOWN"
std::vector<std::string> TileRecord::fields() const {
  std::vector<std::string> e = {"tile",
                                hex64(tile),
                                std::to_string(voxels),
                                std::to_string(bytes),
                                hex64(checksum),
                                std::to_string(svoNodes),
                                std::to_string(openRays)};
  if (coloured) {
    e.push_back(std::to_string(colourBytes));
    e.push_back(hex64(colourChecksum));
    for (uint64_t c : colourRgb) e.push_back(std::to_string(c));
    e.push_back(std::to_string(colourKnown));
  }
  return e;
}

std::optional<TileRecord> TileRecord::parse(const std::vector<std::string>& e,
                                            const std::string& where) {
  if ((e.size() != 7 && e.size() != 13) || e[0] != "tile") return std::nullopt;
  TileRecord r{.tile = parseHex64(e[1], where),
               .voxels = journalCount(e[2], where),
               .bytes = journalCount(e[3], where),
               .checksum = parseHex64(e[4], where),
               .svoNodes = journalCount(e[5], where),
               .openRays = journalCount(e[6], where)};
  if (e.size() == 13) {
    r.coloured = true;
    r.colourBytes = journalCount(e[7], where);
    r.colourChecksum = parseHex64(e[8], where);
    for (int k = 0; k < 3; ++k) r.colourRgb[k] = journalCount(e[9 + size_t(k)], where);
    r.colourKnown = journalCount(e[12], where);
  }
  return r;
}

// "colour-level LEVEL TILES-DIGEST CELLS BYTES CHECKSUM"
std::vector<std::string> ColourLevelRecord::fields() const {
  return {"colour-level",        std::to_string(level), hex64(tiles),
          std::to_string(cells), std::to_string(bytes), hex64(checksum)};
}

std::optional<ColourLevelRecord> ColourLevelRecord::parse(const std::vector<std::string>& e,
                                                          const std::string& where) {
  if (e.size() != 6 || e[0] != "colour-level") return std::nullopt;
  const uint64_t level = journalCount(e[1], where);
  if (level > 64)
    throw Error(ErrorKind::Format, where + ": colour level " + e[1] +
                                       " out of range (remove the work directory or give --force)");
  return ColourLevelRecord{.level = int(level),
                           .tiles = parseHex64(e[2], where),
                           .cells = journalCount(e[3], where),
                           .bytes = journalCount(e[4], where),
                           .checksum = parseHex64(e[5], where)};
}

// "done HEADER-CHECKSUM BYTES"
std::vector<std::string> DoneRecord::fields() const {
  return {"done", hex64(headerChecksum), std::to_string(bytes)};
}

std::optional<DoneRecord> DoneRecord::last(const Journal& journal, const std::string& where) {
  const auto* e = lastEntry(journal, "done");
  if (!e || e->size() != 3) return std::nullopt;
  return DoneRecord{.headerChecksum = parseHex64((*e)[1], where),
                    .bytes = journalCount((*e)[2], where)};
}

}  // namespace svodag
