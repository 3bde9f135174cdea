#include "cpu_batch.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "cpu_isa.h"

namespace bbh {

// ---- instruction-set dispatch ----------------------------------------------------------

namespace {

struct IsaEntry {
    const char* name;
    bbh_isa::TraceRangeFn trace;
    bbh_isa::ArticleRangeFn article;
    bbh_isa::TracesFn traces;
};

const IsaEntry& isa_entry(Isa isa) {
    static const IsaEntry table[kIsaCount] = {
        {"scalar", bbh_isa::trace_range_scalar, bbh_isa::article_range_scalar, bbh_isa::traces_scalar},
        {"default", nullptr, nullptr, nullptr},
#ifdef BBH_WITH_AVX
        {"avx2", bbh_isa::trace_range_avx2, bbh_isa::article_range_avx2, bbh_isa::traces_avx2},
        {"avx512", bbh_isa::trace_range_avx512, bbh_isa::article_range_avx512, bbh_isa::traces_avx512},
#else
        {"avx2", nullptr, nullptr, nullptr},
        {"avx512", nullptr, nullptr, nullptr},
#endif
    };
    return table[int(isa)];
}

bool cpu_has(Isa isa) {
#if defined(BBH_WITH_AVX) && (defined(__x86_64__) || defined(__i386__)) && defined(__GNUC__)
    __builtin_cpu_init();
    const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") && __builtin_cpu_supports("popcnt");
    if (isa == Isa::Avx2) return avx2;
    if (isa == Isa::Avx512)
        return avx2 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
               __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512dq");
#endif
    return isa == Isa::Scalar || isa == Isa::Default;
}

std::string& env_problem() {
    static std::string problem;
    return problem;
}

std::atomic<int>& isa_state() {
    static std::atomic<int> state{[] {
        Isa isa = best_isa();
        const char* env = std::getenv("BBH_ISA");
        Isa forced;
        if (env && *env) {
            if (!isa_from_name(env, forced)) {
                env_problem() += std::string("BBH_ISA='") + env + "': unknown instruction set (expected one of "
                                 "scalar, default, avx2, avx512); ";
            } else if (!isa_supported(forced)) {
                env_problem() += std::string("BBH_ISA='") + env + "': not supported by this CPU or build; ";
            } else {
                isa = forced;
            }
        }
        return int(isa);
    }()};
    return state;
}

}  // namespace

const char* isa_name(Isa isa) { return isa_entry(isa).name; }

bool isa_from_name(const char* name, Isa& isa) {
    for (int k = 0; k < kIsaCount; ++k)
        if (std::strcmp(name, isa_entry(Isa(k)).name) == 0) { isa = Isa(k); return true; }
    return false;
}

bool isa_supported(Isa isa) {
    return (isa == Isa::Default || isa_entry(isa).trace != nullptr) && cpu_has(isa);
}

Isa best_isa() {
    for (int k = kIsaCount - 1; k > 0; --k)
        if (isa_supported(Isa(k))) return Isa(k);
    return Isa::Default;
}

Isa current_isa() { return Isa(isa_state().load(std::memory_order_relaxed)); }

namespace {
// BBH_PACKETS as a switch: 1/true/on/yes or 0/false/off/no (any case); -1 for anything else.
int parse_switch(const char* text) {
    std::string w;
    for (const char* c = text; *c; ++c) w += char(std::tolower(static_cast<unsigned char>(*c)));
    for (const char* on : {"1", "true", "on", "yes"})
        if (w == on) return 1;
    for (const char* off : {"0", "false", "off", "no"})
        if (w == off) return 0;
    return -1;
}

std::atomic<bool>& packets_state() {
    static std::atomic<bool> state{[] {
        const char* env = std::getenv("BBH_PACKETS");
        if (!env || !*env) return true;
        const int on = parse_switch(env);
        if (on < 0) {
            env_problem() += std::string("BBH_PACKETS='") + env + "': expected 0 or 1 (or false/true, off/on, "
                             "no/yes); ";
            return true;
        }
        return on == 1;
    }()};
    return state;
}

thread_local BatchMonitor* t_monitor = nullptr;  // the calling thread's (ScopedBatchMonitor)
}  // namespace

const char* environment_problem() {
    isa_state();
    packets_state();
    static const std::string text = [] {
        std::string p = env_problem();
        return p.size() >= 2 ? p.substr(0, p.size() - 2) : p;  // without the last "; "
    }();
    return text.c_str();
}

ScopedBatchMonitor::ScopedBatchMonitor(BatchMonitor* monitor) : previous_(t_monitor) { t_monitor = monitor; }
ScopedBatchMonitor::~ScopedBatchMonitor() { t_monitor = previous_; }

bool packets_enabled() { return packets_state().load(std::memory_order_relaxed); }
void set_packets(bool enabled) { packets_state().store(enabled, std::memory_order_relaxed); }

bool set_isa(Isa isa) {
    if (!isa_supported(isa)) return false;
    isa_state().store(int(isa), std::memory_order_relaxed);
    return true;
}

namespace {
// The ISA translation unit that traces this traversal, or null for this TU's own code.
const IsaEntry* isa_for(Traversal t) {
    const Isa isa = current_isa();
    if (isa == Isa::Default) return nullptr;
    const IsaEntry& e = isa_entry(isa);
    return e.traces(int(t)) ? &e : nullptr;
}
}  // namespace

int resolve_threads(int requested) {
    if (requested > 0) return requested;
    const unsigned hw = std::thread::hardware_concurrency();
    return hw ? int(hw) : 1;
}

template <class Body>
void parallel_blocks(int64_t n, int threads, Body&& body) {
    constexpr int64_t kBlock = 1024;
    const int64_t blocks = (n + kBlock - 1) / kBlock;
    threads = int(std::max<int64_t>(1, std::min<int64_t>(threads, blocks)));
    std::atomic<int64_t> next{0};
    // The calling thread (slot 0) polls its monitor; the others only see `stop`.
    BatchMonitor* const monitor = t_monitor;
    std::atomic<bool> stop{false};
    std::atomic<int64_t> done{0};
    using Clock = std::chrono::steady_clock;
    const auto interval = std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(BatchMonitor::kPollSeconds));
    auto next_poll = Clock::now() + interval;
    auto worker = [&](int slot) {
        for (int64_t b; !stop.load(std::memory_order_relaxed) &&
                        (b = next.fetch_add(1, std::memory_order_relaxed)) < blocks;) {
            const int64_t end = std::min(n, (b + 1) * kBlock);
            body(b * kBlock, end, slot);
            if (!monitor) continue;
            const int64_t total_done = done.fetch_add(end - b * kBlock, std::memory_order_relaxed) + end - b * kBlock;
            if (slot == 0 && Clock::now() >= next_poll) {
                if (!monitor->poll(total_done, n)) {
                    monitor->stopped = true;
                    stop.store(true, std::memory_order_relaxed);
                }
                next_poll = Clock::now() + interval;
            }
        }
    };
    if (threads == 1) { worker(0); return; }
    std::vector<std::thread> pool;
    pool.reserve(threads - 1);
    for (int s = 1; s < threads; ++s) pool.emplace_back(worker, s);
    worker(0);
    for (auto& t : pool) t.join();
}

namespace {

// Per-thread totals padded to a cache line so that threads do not share one.
struct alignas(64) SlotTotals {
    CounterTotals t;
};

CounterTotals sum(const std::vector<SlotTotals>& slots) {
    CounterTotals s;
    for (const auto& x : slots) {
        s += x.t;
    }
    return s;
}

template <class Counter>
void add(CounterTotals& t, const Counter& c, bool hit) {
    ++t.rays;
    t.hits += hit;
    if constexpr (Counter::enabled) { t.box_tests += c.box_tests; t.tri_tests += c.tri_tests; }
}

}  // namespace

namespace {

// This TU's own traversals (the default build) on rays [begin, end).
CounterTotals trace_range_default(const BBHView& bvh, const RayBatch& rays, const HitBatch& out,
                                  const TraceOptions& opt, int64_t begin, int64_t end) {
    CounterTotals local;
    dispatch_options(opt, [&](auto T, auto A, auto R, auto C) {
        using Isect = IntersectorFor<decltype(R)::value>;
        using Counter = CounterFor<decltype(C)::value>;
        for (int64_t i = begin; i < end; ++i) {
            Counter c;
            trace_batch_item<decltype(T)::value, decltype(A)::value, Isect>(bvh, rays, out, i, c);
            add(local, c, out.prim[i] >= 0);
            if constexpr (Counter::enabled) {
                if (out.box_tests) out.box_tests[i] = c.box_tests;
                if (out.tri_tests) out.tri_tests[i] = c.tri_tests;
            }
        }
    });
    return local;
}

CounterTotals trace_range(const IsaEntry* isa, const BBHView& bvh, const RayBatch& rays, const HitBatch& out,
                          const TraceOptions& opt, int64_t begin, int64_t end) {
    if (!isa) return trace_range_default(bvh, rays, out, opt, begin, end);
    TraceOptions o = opt;
    o.packets = opt.packets && packets_enabled();
    uint64_t t[4] = {0, 0, 0, 0};
    isa->trace(&bvh, &rays, &out, &o, begin, end, t);
    return CounterTotals{t[0], t[1], t[2], t[3]};
}

}  // namespace

CounterTotals trace_serial(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt) {
    return trace_range(isa_for(opt.traversal), bvh, rays, out, opt, 0, rays.count);
}

CounterTotals trace_cpu(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt,
                        int threads) {
    threads = resolve_threads(threads);
    if (threads == 1 && !t_monitor) return trace_serial(bvh, rays, out, opt);  // a monitor needs blocks
    const IsaEntry* isa = isa_for(opt.traversal);
    std::vector<SlotTotals> slots(threads);
    parallel_blocks(rays.count, threads, [&](int64_t begin, int64_t end, int slot) {
        slots[slot].t += trace_range(isa, bvh, rays, out, opt, begin, end);
    });
    return sum(slots);
}

ArticleBench bench_article_cpu(const BBHView& bvh, int64_t n, uint64_t seed, Vec3 center, float radius,
                               const TraceOptions& opt, int threads) {
    threads = resolve_threads(threads);
    std::vector<SlotTotals> slots(threads);
    const auto start = std::chrono::steady_clock::now();
    if (const IsaEntry* isa = isa_for(opt.traversal)) {
        const float c[3] = {center.x, center.y, center.z};
        parallel_blocks(n, threads, [&](int64_t begin, int64_t end, int slot) {
            uint64_t t[4] = {0, 0, 0, 0};
            isa->article(&bvh, seed, c, radius, &opt, begin, end, t);
            slots[slot].t += CounterTotals{t[0], t[1], t[2], t[3]};
        });
        const auto stop = std::chrono::steady_clock::now();
        return ArticleBench{sum(slots), std::chrono::duration<double>(stop - start).count()};
    }
    dispatch_options(opt, [&](auto T, auto A, auto R, auto C) {
        using Isect = IntersectorFor<decltype(R)::value>;
        using Counter = CounterFor<decltype(C)::value>;
        parallel_blocks(n, threads, [&](int64_t begin, int64_t end, int slot) {
            CounterTotals local;
            for (int64_t i = begin; i < end; ++i) {
                Vec3 o, d;
                article_ray(seed, uint64_t(i), center, radius, o, d);
                Counter c;
                const Hit h = trace_one<decltype(T)::value, decltype(A)::value, Isect>(bvh, o, d, 0.0f, kInf, c);
                add(local, c, h.found());
            }
            slots[slot].t += local;
        });
    });
    const auto stop = std::chrono::steady_clock::now();
    return ArticleBench{sum(slots), std::chrono::duration<double>(stop - start).count()};
}

void article_rays_cpu(int64_t n, uint64_t seed, Vec3 center, float radius, float* origins, float* directions,
                      int threads) {
    parallel_blocks(n, resolve_threads(threads), [&](int64_t begin, int64_t end, int) {
        for (int64_t i = begin; i < end; ++i) {
            Vec3 o, d;
            article_ray(seed, uint64_t(i), center, radius, o, d);
            origins[3 * i] = o.x; origins[3 * i + 1] = o.y; origins[3 * i + 2] = o.z;
            directions[3 * i] = d.x; directions[3 * i + 1] = d.y; directions[3 * i + 2] = d.z;
        }
    });
}

void brute_force_cpu(const Vec3* verts, uint32_t tri_count, const TreeFrame* frame, const RayBatch& rays,
                     const HitBatch& out, bool robust, bool any_hit, int threads) {
    TraceOptions opt;
    opt.robust = robust;
    opt.any_hit = any_hit;
    dispatch_options(opt, [&](auto, auto A, auto R, auto C) {
        if constexpr (!decltype(C)::value) {
            using Isect = IntersectorFor<decltype(R)::value>;
            parallel_blocks(rays.count, resolve_threads(threads), [&](int64_t begin, int64_t end, int) {
                for (int64_t i = begin; i < end; ++i) {
                    Hit h;
                    const Vec3 o = rays.origin(i), d = rays.direction(i);
                    const float tmin = rays.t_min(i), tmax = rays.t_max(i);
                    Ray ray;
                    float t_back;
                    if (!frame) {  // the caller's coordinates, the plain tests
                        if (ray_is_valid(o, d, tmin, tmax))
                            h = brute_force_ray<decltype(A)::value, Isect>(verts, tri_count, make_ray(o, d, tmin, tmax));
                    } else if (ray_to_frame(frame->exp, o, d, tmin, tmax, ray, t_back)) {
                        h = brute_force_in_frame<decltype(A)::value, Isect>(verts, tri_count, frame->limits, ray);
                        h.t *= t_back;
                    }
                    out.t[i] = h.found() ? h.t : kInf;
                    out.u[i] = h.u; out.v[i] = h.v; out.prim[i] = h.prim;
                }
            });
        }
    });
}

void brute_force_f64_cpu(const Vec3* verts, uint32_t tri_count, const RayBatch& rays, double* t, double* u,
                         double* v, int32_t* prim, int threads) {
    parallel_blocks(rays.count, resolve_threads(threads), [&](int64_t begin, int64_t end, int) {
        for (int64_t i = begin; i < end; ++i) {
            const Vec3 o = rays.origin(i), d = rays.direction(i);
            const float tmin = rays.t_min(i), tmax = rays.t_max(i);
            HitD h;
            // tmax capped as the float32 paths cap it (ray_to_frame): t must fit in a float.
            if (ray_is_valid(o, d, tmin, tmax))
                h = brute_force_ray_f64(verts, tri_count, o, d, tmin, min_f(tmax, kMaxT));
            t[i] = h.prim >= 0 ? h.t : double(kInf);
            u[i] = h.u; v[i] = h.v; prim[i] = h.prim;
        }
    });
}

}  // namespace bbh
