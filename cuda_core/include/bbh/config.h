// Compile-target glue: the same headers build for the CPU and, under nvcc, for the device.
#pragma once
#include <cstdint>

#if defined(__CUDACC__)
#define BBH_HD __host__ __device__ __forceinline__
#define BBH_HD_INLINED BBH_HD
#else
#define BBH_HD inline
// For the few helpers of the traversal loops that must stay in their loop: left to the
// compiler's size heuristics, the choice moves as code is added elsewhere in the unit.
#define BBH_HD_INLINED __attribute__((always_inline)) inline
#endif
// The same for host-only SIMD code (the AVX2 and AVX-512 builds): helpers that return structs
// of vector registers, which a call passes through memory, forced inline into their loops.
#define BBH_INLINED __attribute__((always_inline)) inline

namespace bbh {

// Deepest leaf the builders create. The ray-direction traversal keeps one trail bit per
// level in a uint64_t, and the ordered traversal a stack of this many entries, so the
// builders never go deeper (a leaf is forced at this depth instead).
constexpr uint32_t kMaxDepth = 64;

constexpr float kInf = __builtin_huge_valf();

BBH_HD float min_f(float a, float b) { return a < b ? a : b; }
BBH_HD float max_f(float a, float b) { return a > b ? a : b; }

// True for finite floats only (false for NaN and +-inf); no <cmath> needed on the device.
BBH_HD bool is_finite(float x) { return x - x == 0.0f; }

}  // namespace bbh
