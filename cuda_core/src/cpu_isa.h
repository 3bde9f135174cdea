// Run-time choice of the CPU instruction set (one binary, CPUID dispatch). Each ISA has its
// own translation unit (src/isa/) compiled with its own -m flags, and each compiles the core
// headers inside its own namespace (bbh_scalar, bbh_avx2, bbh_avx512, bbh_default: see isa/isa_impl.inc),
// so no inline function or template compiled for AVX-512 can be merged by the linker into
// code that runs on an AVX2-only CPU. Their entry points take plain pointers to the default
// build's structs (the same header text, hence the same layout).
#pragma once
#include <cstdint>

// Entry points of the ISA translation units. totals: rays, hits, box tests, triangle tests
// (added to). view/rays/out/opt point to bbh::BBHView, RayBatch, HitBatch, TraceOptions.
namespace bbh_isa {

using TraceRangeFn = void (*)(const void* view, const void* rays, const void* out, const void* opt, int64_t begin,
                              int64_t end, uint64_t* totals);
// One packet (at most RayPacket::kMaxLanes rays) on the 8-wide traversal in production mode:
// opt's any_hit, robust, refine_t, interval and packets apply, its traversal and counters not.
using TracePacketFn = void (*)(const void* view, const void* rays, const void* out, const void* opt);
using ArticleRangeFn = void (*)(const void* view, uint64_t seed, const float* center, float radius, const void* opt,
                                int64_t begin, int64_t end, uint64_t* totals);
// Whether the TU implements a traversal id (the AVX TUs hold only the 8-wide one).
using TracesFn = bool (*)(int traversal);
// The compiler that built the TU ("gcc 12.2.0", "clang 14.0.6": cmake/simd_compiler.cmake).
using CompilerFn = const char* (*)();

#define BBH_ISA_DECLARE(suffix)                                                                              \
    void trace_range_##suffix(const void*, const void*, const void*, const void*, int64_t, int64_t, uint64_t*); \
    void trace_packet_##suffix(const void*, const void*, const void*, const void*);                          \
    void article_range_##suffix(const void*, uint64_t, const float*, float, const void*, int64_t, int64_t,      \
                                uint64_t*);                                                                  \
    bool traces_##suffix(int traversal);                                                                     \
    const char* compiler_##suffix();
BBH_ISA_DECLARE(scalar)
BBH_ISA_DECLARE(default)
BBH_ISA_DECLARE(avx2)
BBH_ISA_DECLARE(avx512)
#undef BBH_ISA_DECLARE

}  // namespace bbh_isa

namespace bbh {

enum class Isa : int {
    Scalar = 0,   // the portable loops the CUDA device runs (src/isa/isa_scalar.cpp, no SIMD)
    Default = 1,  // the default build (src/isa/isa_default.cpp; x86-64: SSE2 for the 4-wide layout)
    Avx2 = 2,     // 8-wide traversal with AVX2 and FMA (every AVX2 CPU has both)
    Avx512 = 3,   // 8-wide traversal with AVX-512 (VL) encodings and mask registers
};
constexpr int kIsaCount = 4;

const char* isa_name(Isa isa);
bool isa_from_name(const char* name, Isa& isa);
bool isa_supported(Isa isa);  // compiled into this binary and supported by this CPU (and OS)
Isa best_isa();
// The ISA traces use: the best supported one unless forced (set_isa, or the BBH_ISA
// environment variable read once at start-up: scalar, default, avx2, avx512). Returns false
// (and changes nothing) for an unsupported one.
Isa current_isa();
bool set_isa(Isa isa);

// Whether the 8-wide traversal may trace groups of rays as packets (wide8_batch.h): on unless
// turned off (set_packets, or BBH_PACKETS=0 at start-up), which benchmarks the one-ray path.
bool packets_enabled();
void set_packets(bool enabled);
// Whether fast mode's coherent groups take the interval test (wide8_frustum.h) rather than the
// packet traversal (wide8_packet.h): on unless turned off (set_interval_packets), which
// benchmarks the one against the other (python -m bbh.comparisons.packet_benchmark).
bool interval_packets_enabled();
void set_interval_packets(bool enabled);

// What is wrong with the environment variables BBH_ISA and BBH_PACKETS, read at start-up
// (an empty string when nothing is): an unknown or unsupported ISA name, a BBH_PACKETS that
// is not 0/1/true/false/on/off/yes/no. The defaults apply meanwhile.
const char* environment_problem();

// One ISA translation unit's entry points (null where this binary lacks it).
struct IsaEntry {
    const char* name;
    bbh_isa::TraceRangeFn trace;
    bbh_isa::TracePacketFn packet;  // every translation unit traces the 8-wide traversal
    bbh_isa::ArticleRangeFn article;
    bbh_isa::TracesFn traces;
    bbh_isa::CompilerFn compiler;
};

// The translation unit that traces a traversal (id) under current_isa(): that ISA's, or the
// default build's for the traversals it leaves out (the AVX ones hold the 8-wide one only).
const IsaEntry& isa_for(int traversal);
// The current ISA's translation unit, for the 8-wide traversal (which every one implements):
// its `packet` entry, without isa_for's question to the unit.
const IsaEntry& current_isa_entry();
// The compiler of the current ISA's translation unit.
const char* isa_compiler();

}  // namespace bbh

