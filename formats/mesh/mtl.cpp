#include "formats/mesh/mtl.h"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <optional>

#include "core/error.h"
#include "formats/mesh/mapped_file.h"
#include "formats/mesh/readers.h"
#include "formats/mesh/side_files.h"
#include "formats/mesh/text_scan.h"

namespace svodag {

namespace {

// The number of values each map option takes (MTL spec, "Options for texture map statements").
int optionArity(std::string_view option) {
  if (option == "-blendu" || option == "-blendv" || option == "-cc" || option == "-clamp" ||
      option == "-boost" || option == "-texres" || option == "-imfchan" || option == "-bm")
    return 1;
  if (option == "-mm") return 2;
  return -1;
}

// "Kd r [g b]": g and b are r when left out (the MTL spec); each a fraction (0..255 written
// as floats would be clamped to white: refused, as other float colours).
void readKd(const std::string& where, const char* p, const char* end, LinearRgb& kd) {
  for (size_t c = 0; c < 3; ++c) {
    p = text::skipBlanks(p, end);
    if (c == 1 && (p == end || *p == '#')) {
      kd[1] = kd[2] = kd[0];
      return;
    }
    double value = 0;
    if (!text::parseDouble(p, end, value) || !std::isfinite(value))
      throwInputError(where + ": Kd needs 1 or 3 finite numbers");
    if (!isColourFraction(value)) throwColourOutside(where + ": Kd", value);
    kd[c] = float(std::clamp(value, 0.0, 1.0));
  }
}

// "map_Kd [options] file": the index of its texture in `textures`; an option that would
// change the colours, or a file that is not a readable regular file, throws Error(Input).
int32_t readMap(const std::string& where, const char* p, const char* end, const std::string& folder,
                const std::string& sideFilesUnder, MtlTextures& textures) {
  TextureRef texture;
  texture.place = where;
  for (;;) {
    p = text::skipBlanks(p, end);
    const char* word = p;
    const std::string_view option = text::nextWord(p, end);
    if (option.empty() || option[0] != '-') {
      p = word;
      break;
    }
    // Offsets and scales of the coordinates would change the colours: refused, not ignored.
    if (option == "-o" || option == "-s" || option == "-t")
      throwInputError(where + ": map_Kd option " + std::string(option) +
                      " (a texture offset or scale) is not supported");
    const int arity = optionArity(option);
    if (arity < 0)
      throwInputError(where + ": map_Kd option " + std::string(option) + " is not known");
    std::string values;  // as written, for -mm's message
    double numbers[2] = {0, 0};
    for (int k = 0; k < arity; ++k) {
      const std::string_view value = text::nextWord(p, end);
      if (value.empty())
        throwInputError(where + ": map_Kd option " + std::string(option) + " lacks its value");
      values += " " + std::string(value);
      if (option == "-mm") {
        const char* at = value.data();
        if (!text::parseDouble(at, value.data() + value.size(), numbers[k]) ||
            at != value.data() + value.size())
          throwInputError(where + ": map_Kd option -mm: '" + std::string(value) +
                          "' is not a number");
      }
      if (option == "-clamp") {
        if (value != "on" && value != "off") throwInputError(where + ": -clamp takes on or off");
        texture.wrapU = texture.wrapV = value == "on" ? WrapMode::Clamp : WrapMode::Repeat;
      }
    }
    // -mm base gain maps each texel t to base + gain * t: only the identity leaves the colours.
    if (option == "-mm" && !(numbers[0] == 0 && numbers[1] == 1))
      throwInputError(where + ": map_Kd option -mm" + values +
                      " (a range other than 0 1 changes the colours) is not supported");
  }
  // The file name is the rest of the line: names may hold spaces.
  std::string name(text::skipBlanks(p, end), end);
  while (!name.empty() && text::isBlank(name.back())) name.pop_back();
  if (name.empty()) throwInputError(where + ": map_Kd without a file name");
  std::replace(name.begin(), name.end(), '\\', '/');  // exporters on Windows
  texture.path = resolveSideFile(name, folder, sideFilesUnder, where + ": map_Kd");
  struct stat info {};
  if (::access(texture.path.c_str(), R_OK) != 0)
    throwInputError(where + ": texture " + texture.path + ": " + std::strerror(errno));
  // The image reader would wait on a FIFO forever, or read a device without end.
  if (::stat(texture.path.c_str(), &info) != 0 || !S_ISREG(info.st_mode))
    throwInputError(where + ": texture " + texture.path + ": not a regular file" +
                    (S_ISFIFO(info.st_mode) ? " (a FIFO)" : ""));
  return textures.add(std::move(texture), uint64_t(info.st_dev), uint64_t(info.st_ino));
}

}  // namespace

int32_t MtlTextures::add(TextureRef texture, uint64_t device, uint64_t inode) {
  const auto [at, added] =
      index.try_emplace({device, inode, texture.wrapU, texture.wrapV}, int32_t(named.size()));
  if (added) named.push_back({std::move(texture)});
  return at->second;
}

int32_t MtlTextures::use(int32_t n) {
  Named& texture = named[size_t(n)];
  if (texture.listed < 0) {
    texture.listed = int32_t(list.size());
    list.push_back(texture.ref);
  }
  return texture.listed;
}

void readMtl(const std::string& path, std::map<std::string, MtlMaterial>& materials,
             MtlTextures& textures, const std::string& sideFilesUnder) {
  // Checked as it is opened (side_files.h): a symlink swapped in since the OBJ's check is seen.
  const int fd = openSideFile(path, sideFilesUnder, path);
  std::optional<MappedFile> mapped;
  try {
    mapped.emplace(MeshSource{path, std::nullopt, fd});
  } catch (...) {
    ::close(fd);
    throw;
  }
  ::close(fd);  // the mapping keeps the file
  const MappedFile& file = *mapped;
  text::LineReader lines(path, text::textStart(path, file.begin(), file.end()), file.end(),
                         /*joinContinuations=*/true);
  const std::string folder = std::filesystem::path(path).parent_path().string();
  MtlMaterial* current = nullptr;
  std::string_view line;
  while (lines.next(line)) {
    const std::string where = path + ":" + std::to_string(lines.lineNumber());
    const char* end = line.data() + line.size();
    const char* p = line.data();
    const std::string_view keyword = text::nextWord(p, end);
    if (keyword == "newmtl") {
      const std::string name(text::nextWord(p, end));
      if (name.empty()) throwInputError(where + ": newmtl without a name");
      current = &materials[name];
      *current = MtlMaterial{};
      continue;
    }
    if (keyword != "Kd" && keyword != "map_Kd") continue;
    if (!current) throwInputError(where + ": " + std::string(keyword) + " before any newmtl");
    // A statement's fault is its material's, thrown when a face uses it (an unused
    // material's line, like its missing texture, must not fail the mesh); the last
    // statement of each keyword counts.
    std::string& fault = keyword == "Kd" ? current->kdFault : current->textureFault;
    fault.clear();
    if (keyword == "map_Kd") current->texture = -1;
    try {
      if (keyword == "Kd")
        readKd(where, p, end, current->kd);
      else
        current->texture = readMap(where, p, end, folder, sideFilesUnder, textures);
    } catch (const Error& e) {
      if (e.kind() != ErrorKind::Input) throw;
      fault = e.what();
    }
  }
}

}  // namespace svodag
