#include "formats/mesh/vertex_store.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "formats/file_io.h"

namespace svodag {

namespace {

constexpr uint64_t kVertexBytes = sizeof(Point3);
constexpr uint64_t kMinimumCapacity = 1024;

// The process's file-backed resident pages (/proc/self/statm, third field),
// in bytes: the mapped vertex file, mapped inputs and shared libraries.
uint64_t sharedResidentBytes() {
  std::ifstream statm("/proc/self/statm");
  uint64_t size = 0, resident = 0, shared = 0;
  if (!(statm >> size >> resident >> shared)) return 0;
  static const uint64_t page = uint64_t(::sysconf(_SC_PAGESIZE));
  return shared * page;
}

}  // namespace

VertexStore::VertexStore(uint64_t memoryBudget, std::string temporaryDirectory)
    : budget_(memoryBudget), temporaryDirectory_(std::move(temporaryDirectory)) {}

VertexStore::~VertexStore() {
  if (fd_ >= 0) {
    ::munmap(data_, capacity_ * kVertexBytes);
    ::close(fd_);
  }
}

void VertexStore::reserve(uint64_t count) {
  if (count > capacity_) setCapacity(count);
}

void VertexStore::grow(uint64_t minimum) {
  // Doubling keeps pushes amortized O(1), but not past the budget while the
  // vertices still fit on the heap.
  uint64_t wanted = std::max({minimum, capacity_ * 2, kMinimumCapacity});
  const uint64_t heapLimit = budget_ / kVertexBytes;
  if (!spilled() && minimum <= heapLimit) wanted = std::min(wanted, heapLimit);
  setCapacity(wanted);
}

void VertexStore::setCapacity(uint64_t capacity) {
  if (spilled()) return mapCapacity(capacity);
  if (capacity > budget_ / kVertexBytes) return spillTo(capacity);
  auto bigger = std::make_unique_for_overwrite<Point3[]>(capacity);
  if (size_ > 0) std::memcpy(bigger.get(), heap_.get(), size_ * kVertexBytes);
  heap_ = std::move(bigger);
  data_ = heap_.get();
  capacity_ = capacity;
}

void VertexStore::spillTo(uint64_t capacity) {
  if (temporaryDirectory_.empty()) {
    std::error_code ec;
    temporaryDirectory_ = std::filesystem::temp_directory_path(ec).string();
    if (ec)
      throwIoError("the temporary directory", "cannot find it for the vertex file", ec.value());
  }
  std::string name =
      (std::filesystem::path(temporaryDirectory_) / "svodag-vertices-XXXXXX").string();
  fd_ = ::mkostemp(name.data(), O_CLOEXEC);
  if (fd_ < 0) throwIoError(temporaryDirectory_, "cannot create a temporary vertex file", errno);
  // Unlinked at once: the open descriptor keeps the storage, and nothing is
  // left behind however the process ends.
  ::unlink(name.c_str());
  sharedBaseline_ = sharedResidentBytes();
  const Point3* old = data_;
  data_ = nullptr;
  const uint64_t oldCapacity = capacity_;
  capacity_ = 0;
  try {
    mapCapacity(capacity);
  } catch (...) {
    ::close(fd_);
    fd_ = -1;
    data_ = heap_.get();
    capacity_ = oldCapacity;
    throw;
  }
  if (size_ > 0) std::memcpy(data_, old, size_ * kVertexBytes);
  heap_.reset();
}

// What the store added to the file-backed resident pages since it spilled
// (the libraries were there before) is held to the budget.
void VertexStore::limitResident() const {
  touches_ = 0;
  const uint64_t shared = sharedResidentBytes();
  if (shared > sharedBaseline_ + budget_) ::madvise(data_, capacity_ * kVertexBytes, MADV_DONTNEED);
}

void VertexStore::mapCapacity(uint64_t capacity) {
  const uint64_t bytes = capacity * kVertexBytes;
  if (::ftruncate(fd_, static_cast<off_t>(bytes)) != 0)
    throwIoError(temporaryDirectory_,
                 "cannot grow the temporary vertex file to " + std::to_string(bytes) + " bytes",
                 errno);
  // Allocating the blocks now makes a full disk an error here instead of a
  // SIGBUS on some later store into the mapping.
  const uint64_t mappedBytes = capacity_ * kVertexBytes;
  if (const int err = ::posix_fallocate(fd_, static_cast<off_t>(mappedBytes),
                                        static_cast<off_t>(bytes - mappedBytes));
      err != 0)
    throwIoError(temporaryDirectory_,
                 "cannot grow the temporary vertex file to " + std::to_string(bytes) + " bytes",
                 err);
  void* mapped = data_ == nullptr
                     ? ::mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, 0)
                     : ::mremap(data_, mappedBytes, bytes, MREMAP_MAYMOVE);
  if (mapped == MAP_FAILED)
    throwIoError(temporaryDirectory_, "cannot map the temporary vertex file", errno);
  data_ = static_cast<Point3*>(mapped);
  capacity_ = capacity;
}

}  // namespace svodag
