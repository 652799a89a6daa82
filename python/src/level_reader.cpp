#include "level_reader.h"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>

#include "core/error.h"
#include "formats/file_io.h"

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
    const int m = prefix_->levelCount();
    const uint64_t from = prefix_->previousEnd(m);
    metadata_ = prefix_->checkMetadata(
        prefix_->checkSection(m, source_->read(from, prefix_->sectionEnd(m) - from)));
  });
  source_->throwIfChanged();
}

std::vector<uint64_t> LevelReader::nodesPerLevel() const {
  std::vector<uint64_t> nodes;
  for (int l = 0; l < levelCount(); ++l) nodes.push_back(prefix_->entry(l).itemCount);
  return nodes;
}

void LevelReader::load(int count) {
  if (count < 1 || count > levelCount())
    throw Error(ErrorKind::Usage, name() + ": levels 0 to " + std::to_string(count - 1) +
                                      " asked for; the file has " + std::to_string(levelCount()));
  const int loadedBefore = loaded();
  if (count <= loadedBefore) return;
  // One read for all the new levels: one range request over HTTP.
  const uint64_t from = prefix_->previousEnd(loadedBefore);
  auto bytes = source_->read(from, prefix_->sectionEnd(count - 1) - from);
  if (source_->mayChange()) {
    // The walkers trust what was validated: a file rewritten in place must
    // not change it under them, so validate and keep a copy.
    std::vector<uint64_t>& copy = copies_.emplace_back((bytes.size() + 7) / 8);
    std::memcpy(copy.data(), bytes.data(), bytes.size());
    bytes = {reinterpret_cast<const uint8_t*>(copy.data()), bytes.size()};
  }
  checked([&] {
    std::vector<std::span<const uint8_t>> sections;
    for (int l = loadedBefore; l < count; ++l) {
      const uint64_t at = prefix_->previousEnd(l) - from;
      sections.push_back(
          prefix_->checkSection(l, bytes.subspan(at, prefix_->sectionEnd(l) - from - at)));
    }
    prefix_->addLevels(sections);
    if (count == levelCount()) prefix_->checkWhole();
  });
  source_->throwIfChanged();
}

}  // namespace svodag::python
