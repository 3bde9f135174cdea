// The body of one ISA translation unit (isa_scalar.cpp, isa_avx2.cpp, isa_avx512.cpp). The
// including file defines BBH_ISA_NS (this TU's namespace for the whole core), BBH_ISA_SUFFIX
// and BBH_ISA_ALL_TRAVERSALS (1: every traversal; 0: the 8-wide one only).
//
// The core's headers are compiled inside BBH_ISA_NS by renaming the token `bbh` while they are
// included: every inline function and template they define gets this TU's own mangled name,
// so the linker never merges, say, an AVX-512 copy of intersect_robust with the default one.
// Standard headers are included first (their include guards keep them out of the renamed
// region), and only code that is always inlined (intrinsics) or local to this TU is used.
#include <cmath>
#include <cstdint>
#include <type_traits>
#if defined(__AVX2__) && !defined(BBH_NO_SIMD)
#include <immintrin.h>
#endif

#define bbh BBH_ISA_NS
#include "bbh/article_rays.h"
#include "bbh/dispatch.h"
#include "bbh/ray_batch.h"
#include "bbh/wide8_batch.h"

namespace bbh {
namespace {

template <class Counter>
void add(CounterTotals& t, const Counter& c, bool hit) {
    t.add_ray(hit);
    if constexpr (Counter::enabled) { t.box_tests += c.box_tests; t.tri_tests += c.tri_tests; }
}

constexpr bool implements(Traversal t) { return BBH_ISA_ALL_TRAVERSALS || t == Traversal::Wide8; }

void to_array(const CounterTotals& t, uint64_t* out) {
    out[0] += t.rays; out[1] += t.hits; out[2] += t.box_tests; out[3] += t.tri_tests;
}

// Production queries on the 8-wide traversal, rays [begin, end): coherent groups of rays as
// packets where opt.packets (wide8_batch.h, AVX units), else ray by ray.
template <bool AnyHit, class Isect>
void trace_wide8_production(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt,
                            int64_t begin, int64_t end, CounterTotals& local) {
#if BBH_AVX2
    if (opt.packets) {
        trace_wide8_batch<AnyHit, Isect>(bvh, rays, out, begin, end, local, opt.refine_t, opt.interval);
        return;
    }
#endif
    for (int64_t i = begin; i < end; ++i) {
        ProductionMode c;
        trace_batch_item<Traversal::Wide8, AnyHit, Isect>(bvh, rays, out, i, c);
        add(local, c, out.prim[i] >= 0);
    }
}

void trace_range(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt,
                 int64_t begin, int64_t end, uint64_t* totals) {
    dispatch_options(opt, [&](auto T, auto A, auto R, auto C) {
        if constexpr (implements(decltype(T)::value)) {
            using Isect = IntersectorFor<decltype(R)::value>;
            using Counter = CounterFor<decltype(C)::value>;
            CounterTotals local;
            if constexpr (decltype(T)::value == Traversal::Wide8 && !decltype(C)::value) {
                trace_wide8_production<decltype(A)::value, Isect>(bvh, rays, out, opt, begin, end, local);
                to_array(local, totals);
                return;
            }
            for (int64_t i = begin; i < end; ++i) {
                Counter c;
                trace_batch_item<decltype(T)::value, decltype(A)::value, Isect>(bvh, rays, out, i, c);
                add(local, c, out.prim[i] >= 0);
                if constexpr (Counter::enabled) {
                    if (out.box_tests) out.box_tests[i] = c.box_tests;
                    if (out.tri_tests) out.tri_tests[i] = c.tri_tests;
                }
            }
            to_array(local, totals);
        }
    });
}

// One packet of a caller that brings its own threads (the Mitsuba plugin's Embree packets, up to
// RayPacket::kMaxLanes rays): the 8-wide traversal in production mode, with neither the options'
// dispatch over every traversal and counter policy nor the totals of trace_range (the plugin
// counts nothing there: a packet's fixed costs weighed as much as its traversal on small meshes).
void trace_packet(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt) {
    auto run = [&](auto A, auto R) {
        CounterTotals unused;
        trace_wide8_production<decltype(A)::value, IntersectorFor<decltype(R)::value>>(bvh, rays, out, opt, 0,
                                                                                       rays.count, unused);
    };
    if (opt.any_hit) {
        if (opt.robust) run(Bool<true>{}, Bool<true>{}); else run(Bool<true>{}, Bool<false>{});
    } else {
        if (opt.robust) run(Bool<false>{}, Bool<true>{}); else run(Bool<false>{}, Bool<false>{});
    }
}

void article_range(const BBHView& bvh, uint64_t seed, Vec3 center, float radius, const TraceOptions& opt,
                   int64_t begin, int64_t end, uint64_t* totals) {
    dispatch_options(opt, [&](auto T, auto A, auto R, auto C) {
        if constexpr (implements(decltype(T)::value)) {
            using Isect = IntersectorFor<decltype(R)::value>;
            using Counter = CounterFor<decltype(C)::value>;
            CounterTotals local;
            for (int64_t i = begin; i < end; ++i) {
                Vec3 o, d;
                article_ray(seed, uint64_t(i), center, radius, o, d);
                Counter c;
                const Hit h = trace_one<decltype(T)::value, decltype(A)::value, Isect>(bvh, o, d, 0.0f, kInf, c);
                add(local, c, h.found());
            }
            to_array(local, totals);
        }
    });
}

}  // namespace
}  // namespace bbh
#undef bbh

#include "cpu_isa.h"

#define BBH_ISA_CAT2(a, b) a##b
#define BBH_ISA_CAT(a, b) BBH_ISA_CAT2(a, b)

namespace bbh_isa {

void BBH_ISA_CAT(trace_range_, BBH_ISA_SUFFIX)(const void* view, const void* rays, const void* out, const void* opt,
                                               int64_t begin, int64_t end, uint64_t* totals) {
    BBH_ISA_NS::trace_range(*static_cast<const BBH_ISA_NS::BBHView*>(view),
                            *static_cast<const BBH_ISA_NS::RayBatch*>(rays),
                            *static_cast<const BBH_ISA_NS::HitBatch*>(out),
                            *static_cast<const BBH_ISA_NS::TraceOptions*>(opt), begin, end, totals);
}

void BBH_ISA_CAT(trace_packet_, BBH_ISA_SUFFIX)(const void* view, const void* rays, const void* out, const void* opt) {
    BBH_ISA_NS::trace_packet(*static_cast<const BBH_ISA_NS::BBHView*>(view), *static_cast<const BBH_ISA_NS::RayBatch*>(rays),
                             *static_cast<const BBH_ISA_NS::HitBatch*>(out),
                             *static_cast<const BBH_ISA_NS::TraceOptions*>(opt));
}

void BBH_ISA_CAT(article_range_, BBH_ISA_SUFFIX)(const void* view, uint64_t seed, const float* center, float radius,
                                                 const void* opt, int64_t begin, int64_t end, uint64_t* totals) {
    BBH_ISA_NS::article_range(*static_cast<const BBH_ISA_NS::BBHView*>(view), seed,
                              BBH_ISA_NS::Vec3{center[0], center[1], center[2]}, radius,
                              *static_cast<const BBH_ISA_NS::TraceOptions*>(opt), begin, end, totals);
}

bool BBH_ISA_CAT(traces_, BBH_ISA_SUFFIX)(int traversal) {
    return traversal >= 0 && traversal < BBH_ISA_NS::kTraversalCount &&
           BBH_ISA_NS::implements(BBH_ISA_NS::Traversal(traversal));
}

const char* BBH_ISA_CAT(compiler_, BBH_ISA_SUFFIX)() {
#if defined(__clang__)
    return "clang " __clang_version__;
#elif defined(__GNUC__)
    return "gcc " __VERSION__;
#else
    return "unknown";
#endif
}

}  // namespace bbh_isa
