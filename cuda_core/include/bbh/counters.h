// Benchmark counters as a compile-time policy (the article's BenchmarkMode / ProductionMode):
// the production type is empty, so its calls inline away and the object itself vanishes.
#pragma once
#include <type_traits>
#include "config.h"

namespace bbh {

struct CountingMode {
    static constexpr bool enabled = true;
    uint32_t box_tests = 0;
    uint32_t tri_tests = 0;
    BBH_HD void record_box_test() { ++box_tests; }
    BBH_HD void record_triangle_test() { ++tri_tests; }
};

struct ProductionMode {
    static constexpr bool enabled = false;
    BBH_HD void record_box_test() {}
    BBH_HD void record_triangle_test() {}
};

static_assert(std::is_empty<ProductionMode>::value, "production counters must cost nothing");

}  // namespace bbh
