#include "formats/file_mapping.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <mutex>
#include <utility>

#include "core/crash_point.h"
#include "core/error.h"
#include "formats/file_io.h"

namespace svodag {

namespace {

// The mappings the SIGBUS handler may repair. The handler reads only these
// atomics (no lock, no allocation); registering takes the mutex.
struct Slot {
  std::atomic<uintptr_t> begin{0}, end{0};  // begin 0: free
  std::atomic<uint64_t> generation{0};
  std::atomic<bool> faulted{false};
};
constexpr int kSlots =
    16384;  // mappings open at once; a build holds a few, the server one per request in flight
Slot slots[kSlots];
std::atomic<int> slotsInUse{0};  // high-water mark: the handler looks at [0, slotsInUse)
std::mutex registryMutex;
std::string slotPaths[kSlots];  // under registryMutex

struct sigaction previousAction {};
uintptr_t pageBytes = 4096;

// The fault this thread last repaired (slot, generation), for
// takeChangedFileOnThisThread.
thread_local int faultedSlot = -1;
thread_local uint64_t faultedGeneration = 0;

void passOn(int signal, siginfo_t* info, void* context) {
  if (previousAction.sa_flags & SA_SIGINFO) {
    if (previousAction.sa_sigaction) previousAction.sa_sigaction(signal, info, context);
    return;
  }
  if (previousAction.sa_handler != SIG_DFL && previousAction.sa_handler != SIG_IGN) {
    previousAction.sa_handler(signal);
    return;
  }
  // The default action (an ignored SIGBUS from a fault would only fault
  // again): die of SIGBUS once this handler returns.
  struct sigaction fallback {};
  fallback.sa_handler = SIG_DFL;
  sigemptyset(&fallback.sa_mask);
  ::sigaction(SIGBUS, &fallback, nullptr);
  ::raise(SIGBUS);
}

void onSigbus(int signal, siginfo_t* info, void* context) {
  const uintptr_t address = reinterpret_cast<uintptr_t>(info->si_addr);
  const int used = slotsInUse.load(std::memory_order_acquire);
  if (info->si_code > 0) {  // raised by the kernel for a fault, not sent with kill()
    for (int i = 0; i < used; ++i) {
      const uintptr_t begin = slots[i].begin.load(std::memory_order_acquire);
      const uintptr_t end = slots[i].end.load(std::memory_order_acquire);
      if (begin == 0 || address < begin || address >= end) continue;
      const uintptr_t page = address & ~(pageBytes - 1);
      // Zero pages from here to the end of the mapping; the read that
      // faulted is retried on them when the handler returns.
      const int savedErrno = errno;
      void* zeros = ::mmap(reinterpret_cast<void*>(page), end - page, PROT_READ,
                           MAP_PRIVATE | MAP_ANONYMOUS | MAP_FIXED, -1, 0);
      errno = savedErrno;
      if (zeros == MAP_FAILED) break;
      slots[i].faulted.store(true, std::memory_order_release);
      faultedSlot = i;
      faultedGeneration = slots[i].generation.load(std::memory_order_relaxed);
      return;
    }
  }
  passOn(signal, info, context);
}

void installHandler() {
  static std::once_flag once;
  std::call_once(once, [] {
    pageBytes = static_cast<uintptr_t>(::sysconf(_SC_PAGESIZE));
    struct sigaction action {};
    action.sa_sigaction = onSigbus;
    action.sa_flags = SA_SIGINFO | SA_ONSTACK;
    sigemptyset(&action.sa_mask);
    ::sigaction(SIGBUS, &action, &previousAction);
  });
}

int registerMapping(const uint8_t* data, uint64_t bytes, const std::string& path) {
  installHandler();
  std::lock_guard lock(registryMutex);
  int used = slotsInUse.load(std::memory_order_relaxed);
  int free = 0;
  while (free < used && slots[free].begin.load(std::memory_order_relaxed) != 0) ++free;
  if (free == kSlots)
    throw Error(ErrorKind::Io, path + ": cannot map: more than " + std::to_string(kSlots) +
                                   " files mapped at once");
  Slot& slot = slots[free];
  slotPaths[free] = path;
  slot.faulted.store(false, std::memory_order_relaxed);
  slot.generation.fetch_add(1, std::memory_order_relaxed);
  slot.end.store(reinterpret_cast<uintptr_t>(data) + bytes, std::memory_order_release);
  slot.begin.store(reinterpret_cast<uintptr_t>(data), std::memory_order_release);
  if (free == used) slotsInUse.store(used + 1, std::memory_order_release);
  return free;
}

void unregisterMapping(int index) {
  std::lock_guard lock(registryMutex);
  slots[index].begin.store(0, std::memory_order_release);
  slots[index].end.store(0, std::memory_order_release);
  slotPaths[index].clear();
}

int64_t modificationNs(const struct stat& st) {
  return int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
}

}  // namespace

std::string fileChangedMessage(const std::string& path) {
  return path + ": the file changed or shrank while being read";
}

FileMapping::FileMapping(int fd, uint64_t bytes, const std::string& path)
    : size_(bytes), path_(path) {
  struct stat st {};
  if (::fstat(fd, &st) != 0) throwIoError(path, "cannot read", errno);
  mtimeNs_ = modificationNs(st);
  if (bytes == 0) return;
  // A descriptor of its own, to ask later whether the file changed.
  fd_ = ::fcntl(fd, F_DUPFD_CLOEXEC, 0);
  if (fd_ < 0) throwIoError(path, "cannot map for reading", errno);
  void* mapped = ::mmap(nullptr, bytes, PROT_READ, MAP_PRIVATE, fd, 0);
  if (mapped == MAP_FAILED) {
    const int err = errno;
    release();
    throwIoError(path, "cannot map for reading", err);
  }
  data_ = static_cast<const uint8_t*>(mapped);
  try {
    slot_ = registerMapping(data_, bytes, path);
  } catch (...) {
    release();
    throw;
  }
  crashPoint("file-mapped");  // tests/file_changed_test.sh truncates the file here
}

FileMapping::FileMapping(FileMapping&& other) noexcept { *this = std::move(other); }

FileMapping& FileMapping::operator=(FileMapping&& other) noexcept {
  if (this == &other) return *this;
  release();
  data_ = std::exchange(other.data_, nullptr);
  size_ = std::exchange(other.size_, 0);
  path_ = std::move(other.path_);
  fd_ = std::exchange(other.fd_, -1);
  slot_ = std::exchange(other.slot_, -1);
  mtimeNs_ = other.mtimeNs_;
  return *this;
}

FileMapping::~FileMapping() { release(); }

void FileMapping::release() noexcept {
  if (slot_ >= 0) unregisterMapping(slot_);
  if (data_) ::munmap(const_cast<uint8_t*>(data_), size_);
  if (fd_ >= 0) ::close(fd_);
  data_ = nullptr;
  slot_ = -1;
  fd_ = -1;
}

bool FileMapping::faulted() const {
  return slot_ >= 0 && slots[slot_].faulted.load(std::memory_order_acquire);
}

bool FileMapping::changed() const {
  if (faulted()) return true;
  if (fd_ < 0) return false;
  struct stat st {};
  return ::fstat(fd_, &st) != 0 || uint64_t(st.st_size) < size_ || modificationNs(st) != mtimeNs_;
}

void FileMapping::throwIfChanged() const {
  if (changed()) throw Error(ErrorKind::Io, fileChangedMessage(path_));
}

std::string takeChangedFileOnThisThread() {
  const int slot = std::exchange(faultedSlot, -1);
  if (slot < 0) return {};
  std::lock_guard lock(registryMutex);
  if (slots[slot].begin.load(std::memory_order_relaxed) == 0 ||
      slots[slot].generation.load(std::memory_order_relaxed) != faultedGeneration)
    return {};  // that mapping is gone: its owner has reported it
  return fileChangedMessage(slotPaths[slot]);
}

}  // namespace svodag
