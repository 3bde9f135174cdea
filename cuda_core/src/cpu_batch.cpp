#include "cpu_batch.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

namespace bbh {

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
    auto worker = [&](int slot) {
        for (int64_t b; (b = next.fetch_add(1, std::memory_order_relaxed)) < blocks;)
            body(b * kBlock, std::min(n, (b + 1) * kBlock), slot);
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

CounterTotals trace_cpu(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt,
                        int threads) {
    threads = resolve_threads(threads);
    std::vector<SlotTotals> slots(threads);
    dispatch_options(opt, [&](auto T, auto A, auto R, auto C) {
        using Isect = IntersectorFor<decltype(R)::value>;
        using Counter = CounterFor<decltype(C)::value>;
        parallel_blocks(rays.count, threads, [&](int64_t begin, int64_t end, int slot) {
            CounterTotals local;
            for (int64_t i = begin; i < end; ++i) {
                Counter c;
                trace_batch_item<decltype(T)::value, decltype(A)::value, Isect>(bvh, rays, out, i, c);
                add(local, c, out.prim[i] >= 0);
                if constexpr (Counter::enabled) {
                    if (out.box_tests) out.box_tests[i] = c.box_tests;
                    if (out.tri_tests) out.tri_tests[i] = c.tri_tests;
                }
            }
            slots[slot].t += local;
        });
    });
    return sum(slots);
}

ArticleBench bench_article_cpu(const BBHView& bvh, int64_t n, uint64_t seed, Vec3 center, float radius,
                               const TraceOptions& opt, int threads) {
    threads = resolve_threads(threads);
    std::vector<SlotTotals> slots(threads);
    const auto start = std::chrono::steady_clock::now();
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

void brute_force_cpu(const Vec3* verts, uint32_t tri_count, int32_t frame_exp, const RayBatch& rays,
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
                    Ray ray;
                    float t_back;
                    if (ray_to_frame(frame_exp, rays.origin(i), rays.direction(i), rays.t_min(i), rays.t_max(i), ray,
                                     t_back)) {
                        h = brute_force_ray<decltype(A)::value, Isect>(verts, tri_count, ray);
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
            if (ray_is_valid(o, d, tmin, tmax)) h = brute_force_ray_f64(verts, tri_count, o, d, tmin, tmax);
            t[i] = h.prim >= 0 ? h.t : double(kInf);
            u[i] = h.u; v[i] = h.v; prim[i] = h.prim;
        }
    });
}

}  // namespace bbh
