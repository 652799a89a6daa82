#pragma once
// The vertex array of a mesh being streamed, for the formats whose faces index
// their vertices (PLY, OBJ, OFF). It lives on the heap while it fits a byte
// budget; past it the array moves to a memory-mapped temporary file, so that
// the page cache rather than the heap holds it. The file is unlinked as soon
// as it is created and so never outlives the process. The pages of the
// mapping that this process touches count as its resident memory: every
// so many accesses the store checks them and, past the budget, hands the
// mapping's pages back to the kernel (they stay in the file and the page
// cache, and come back on the next touch).
#include <cstdint>
#include <memory>
#include <string>

#include "formats/mesh/triangle_stream.h"

namespace svodag {

class VertexStore {
 public:
  // An empty `temporaryDirectory` means the system temporary directory.
  VertexStore(uint64_t memoryBudget, std::string temporaryDirectory);
  VertexStore(const VertexStore&) = delete;
  VertexStore& operator=(const VertexStore&) = delete;
  ~VertexStore();

  // Room for `count` vertices in one step, when the file says how many.
  void reserve(uint64_t count);
  void push(const Point3& p) {
    if (size_ == capacity_) grow(size_ + 1);
    if (fd_ >= 0 && ++touches_ >= kTouchesPerCheck) limitResident();
    data_[size_++] = p;
  }
  const Point3& operator[](uint64_t i) const {
    if (fd_ >= 0 && ++touches_ >= kTouchesPerCheck) limitResident();
    return data_[i];
  }
  uint64_t size() const { return size_; }
  // Whether the vertices are in the mapped file rather than on the heap.
  bool spilled() const { return fd_ >= 0; }

 private:
  void grow(uint64_t minimum);
  void setCapacity(uint64_t capacity);
  void spillTo(uint64_t capacity);
  void mapCapacity(uint64_t capacity);
  void limitResident() const;

  static constexpr uint64_t kTouchesPerCheck = uint64_t{1} << 16;
  mutable uint64_t touches_ = 0;
  uint64_t sharedBaseline_ = 0;  // file-backed resident bytes when the store spilled
  uint64_t budget_;
  std::string temporaryDirectory_;
  std::unique_ptr<Point3[]> heap_;
  Point3* data_ = nullptr;
  uint64_t size_ = 0;
  uint64_t capacity_ = 0;
  int fd_ = -1;
};

}  // namespace svodag
