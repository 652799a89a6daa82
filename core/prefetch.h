#pragma once
// Asks for the cache line at `address` (read, all levels), a hint that
// the compiler keeps: GCC 12 dropped some __builtin_prefetch calls of the
// compact stage's inlined loops (none was left in its fold, seen with
// objdump), so on x86-64 it is an asm statement it may not remove.
namespace svodag {

inline void prefetchLine(const void* address) {
#if defined(__x86_64__)
  asm volatile("prefetcht0 %0" : : "m"(*static_cast<const char*>(address)));
#else
  __builtin_prefetch(address);
#endif
}

}  // namespace svodag
