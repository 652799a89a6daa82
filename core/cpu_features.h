#pragma once
// What the processor offers beyond the x86-64 baseline, asked in one place.
// Code built for vector lanes ([[gnu::target("avx2")]]) runs only where
// this says so; the scalar code beside it gives the same bits elsewhere.
// Functions built several times over (GCC's target_clones, one build picked
// when the library loads) take their list of builds from here too.
namespace svodag {

// AVX2, with the system saving its registers (GCC's check does both), asked
// once per process.
inline bool hasAvx2() {
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
}

}  // namespace svodag

// The baseline and x86-64-v2 (SSE4.1: ceil and floor in one instruction
// where the baseline calls libm; POPCNT). v2 has no fused multiply-add, so
// each build rounds every number as the baseline does: same bytes anywhere.
#define SVODAG_BUILT_FOR_X86_64_V2 __attribute__((target_clones("default", "arch=x86-64-v2")))

// Also x86-64-v3 (AVX2, fused multiply-adds): only for code whose results do
// not depend on the rounding (decisions taken against an error bound far
// above it, as Voxelizer::conservative's).
#define SVODAG_BUILT_FOR_X86_64_V2_V3 \
  __attribute__((target_clones("default", "arch=x86-64-v2", "arch=x86-64-v3")))
