// Turns the run-time options of a call into the compile-time policies of one traversal
// instantiation; the CPU driver and the CUDA launcher share it.
#pragma once
#include <type_traits>
#include "traversal.h"

namespace bbh {

struct TraceOptions {
    Traversal traversal = Traversal::DirHeur;
    bool any_hit = false;
    bool robust = false;
    bool counters = false;
    bool packets = true;  // the 8-wide CPU traversal may trace coherent rays as packets
    // false: the caller reads only which rays hit (occlusion queries of the Mitsuba plugin), so
    // the 8-wide CPU batches leave fast mode's hit distances unrefined (triangle.h: refined_t)
    bool refine_t = true;
    bool interval = true;  // fast mode's coherent groups by the interval test (wide8_frustum.h)
};

template <bool B> using Bool = std::integral_constant<bool, B>;
template <Traversal T> using TraversalTag = std::integral_constant<Traversal, T>;

// Calls f(TraversalTag, AnyHit Bool, Robust Bool, Counters Bool).
template <class F>
void dispatch_options(const TraceOptions& o, F&& f) {
    auto with_counters = [&](auto t, auto a, auto r) {
        if (o.counters) f(t, a, r, Bool<true>{}); else f(t, a, r, Bool<false>{});
    };
    auto with_robust = [&](auto t, auto a) {
        if (o.robust) with_counters(t, a, Bool<true>{}); else with_counters(t, a, Bool<false>{});
    };
    auto with_any_hit = [&](auto t) {
        if (o.any_hit) with_robust(t, Bool<true>{}); else with_robust(t, Bool<false>{});
    };
    switch (o.traversal) {
        case Traversal::Baseline: with_any_hit(TraversalTag<Traversal::Baseline>{}); break;
        case Traversal::Cutoff: with_any_hit(TraversalTag<Traversal::Cutoff>{}); break;
        case Traversal::DirHeur: with_any_hit(TraversalTag<Traversal::DirHeur>{}); break;
        case Traversal::Ordered: with_any_hit(TraversalTag<Traversal::Ordered>{}); break;
        case Traversal::Wide: with_any_hit(TraversalTag<Traversal::Wide>{}); break;
        case Traversal::Wide8: with_any_hit(TraversalTag<Traversal::Wide8>{}); break;
    }
}

template <bool Robust> using IntersectorFor = std::conditional_t<Robust, RobustIntersector, FastIntersector>;
template <bool Counting> using CounterFor = std::conditional_t<Counting, CountingMode, ProductionMode>;

}  // namespace bbh
