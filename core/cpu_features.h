#pragma once
// What the processor offers beyond the x86-64 baseline, asked in one place.
// Code built for vector lanes ([[gnu::target("avx2")]]) runs only where
// this says so; the scalar code beside it gives the same bits elsewhere.
namespace svodag {

// AVX2, with the system saving its registers (GCC's check does both), asked
// once per process.
inline bool hasAvx2() {
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
}

}  // namespace svodag
