#include "level_reader.h"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>

#include "core/error.h"
#include "formats/file_io.h"
#include "formats/svdag.h"

namespace svodag::python {

using namespace svdag;

MappedFileSource::MappedFileSource(const std::string& path) {
  struct stat st {};
  const int fd = openRegularFile(path, st);  // a FIFO or a device is refused, not waited on
  try {
    mapping_ = FileMapping(fd, uint64_t(st.st_size), path);  // keeps a descriptor of its own
  } catch (...) {
    ::close(fd);
    throw;
  }
  ::close(fd);
}

template <class Check>
auto LevelReader::checked(Check&& check) const -> decltype(check()) {
  try {
    return check();
  } catch (const Error&) {
    source_->throwIfChanged();  // zero pages of a shrunk file are its change, not its corruption
    throw;
  }
}

LevelReader::LevelReader(std::unique_ptr<ByteSource> source, std::string name)
    : source_(std::move(source)) {
  const uint64_t size = source_->size();
  checked([&] {
    prefix_ = std::make_unique<SvdagPrefix>(
        source_->read(0, std::min<uint64_t>(size, sizeof(FileHeader))), size, std::move(name));
    prefix_->readTable(source_->read(kTableOffset, prefix_->tableEnd() - kTableOffset));
    for (int i = 0; i < prefix_->sectionCount(); ++i) prefix_->checkEntry(i);
    prefix_->checkEnd();
    const int m = prefix_->metadataEntry();
    const uint64_t from = prefix_->previousEnd(m);
    metadata_ = prefix_->checkMetadata(
        prefix_->checkSection(m, source_->read(from, prefix_->sectionEnd(m) - from)));
  });
  source_->throwIfChanged();
  sections_.resize(size_t(prefix_->sectionCount()));
}

std::vector<uint64_t> LevelReader::nodesPerLevel() const {
  std::vector<uint64_t> nodes;
  for (int l = 0; l < levelCount(); ++l)
    nodes.push_back(prefix_->entry(prefix_->levelEntry(l)).itemCount);
  return nodes;
}

int LevelReader::lastEntry(int count) const {
  // Level count-1's colour sections run to the next level, or to the metadata.
  return count == levelCount() ? prefix_->metadataEntry() - 1 : prefix_->levelEntry(count) - 1;
}

const ColourAttribute& LevelReader::colour() {
  if (!colour_) colour_ = checked([&] { return parseColour(view(), sections_, *prefix_, name()); });
  source_->throwIfChanged();
  return *colour_;
}

void LevelReader::load(int count) {
  if (count < 1 || count > levelCount())
    throw Error(ErrorKind::Usage, name() + ": levels 0 to " + std::to_string(count - 1) +
                                      " asked for; the file has " + std::to_string(levelCount()));
  const int loadedBefore = loaded();
  if (count > loadedBefore) loadLevels(loadedBefore, count);
  // The whole file is its colour too, as svodag verify checks it (again after a fault).
  if (count == levelCount() && hasColour()) colour();
}

void LevelReader::loadLevels(int loadedBefore, int count) {
  // One read for all the new levels and their colour sections: one range request over HTTP.
  const int first = loadedBefore == 0 ? 0 : lastEntry(loadedBefore) + 1, last = lastEntry(count);
  const uint64_t from = prefix_->previousEnd(first);
  auto bytes = source_->read(from, prefix_->sectionEnd(last) - from);
  if (source_->mayChange()) {
    // The walkers trust what was validated: a file rewritten in place must
    // not change it under them, so validate and keep a copy.
    std::vector<uint64_t>& copy = copies_.emplace_back((bytes.size() + 7) / 8);
    std::memcpy(copy.data(), bytes.data(), bytes.size());
    bytes = {reinterpret_cast<const uint8_t*>(copy.data()), bytes.size()};
  }
  checked([&] {
    std::vector<std::span<const uint8_t>> checkedSections(size_t(last + 1 - first)), levels;
    for (int i = first; i <= last; ++i) {
      const uint64_t at = prefix_->previousEnd(i) - from;
      checkedSections[size_t(i - first)] =
          prefix_->checkSection(i, bytes.subspan(at, prefix_->sectionEnd(i) - from - at));
    }
    for (int l = loadedBefore; l < count; ++l)
      levels.push_back(checkedSections[size_t(prefix_->levelEntry(l) - first)]);
    prefix_->addLevels(levels);
    // Kept once the levels are added (a fault in addLevels adds none of them).
    std::copy(checkedSections.begin(), checkedSections.end(), sections_.begin() + first);
    if (count == levelCount()) prefix_->checkWhole();
  });
  source_->throwIfChanged();
}

}  // namespace svodag::python
