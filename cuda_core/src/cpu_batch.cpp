#include "cpu_batch.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

#include "cpu_isa.h"
#include "threads.h"

namespace bbh {

namespace {
thread_local BatchMonitor* t_monitor = nullptr;  // the calling thread's (ScopedBatchMonitor)
}  // namespace

ScopedBatchMonitor::ScopedBatchMonitor(BatchMonitor* monitor) : previous_(t_monitor) { t_monitor = monitor; }
ScopedBatchMonitor::~ScopedBatchMonitor() { t_monitor = previous_; }

int resolve_threads(int requested) { return requested > 0 ? requested : hardware_threads(); }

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

// opt with the process's packet switches (bbh.core.set_packets, set_interval_packets) applied.
TraceOptions with_packet_switches(const TraceOptions& opt) {
    TraceOptions o = opt;
    o.packets = opt.packets && packets_enabled();
    o.interval = opt.interval && interval_packets_enabled();
    return o;
}

// Rays [begin, end) through the ISA translation unit that traces opt's traversal.
CounterTotals trace_range(const IsaEntry& isa, const BBHView& bvh, const RayBatch& rays, const HitBatch& out,
                          const TraceOptions& opt, int64_t begin, int64_t end) {
    const TraceOptions o = with_packet_switches(opt);
    uint64_t t[4] = {0, 0, 0, 0};
    isa.trace(&bvh, &rays, &out, &o, begin, end, t);
    return CounterTotals{t[0], t[1], t[2], t[3]};
}

}  // namespace

CounterTotals trace_serial(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt) {
    return trace_range(isa_for(int(opt.traversal)), bvh, rays, out, opt, 0, rays.count);
}

void trace_packet_serial(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt) {
    const TraceOptions o = with_packet_switches(opt);
    current_isa_entry().packet(&bvh, &rays, &out, &o);
}

CounterTotals trace_cpu(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt,
                        int threads) {
    threads = resolve_threads(threads);
    if (threads == 1 && !t_monitor) return trace_serial(bvh, rays, out, opt);  // a monitor needs blocks
    const IsaEntry& isa = isa_for(int(opt.traversal));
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
    const IsaEntry& isa = isa_for(int(opt.traversal));
    const float c[3] = {center.x, center.y, center.z};
    parallel_blocks(n, threads, [&](int64_t begin, int64_t end, int slot) {
        uint64_t t[4] = {0, 0, 0, 0};
        isa.article(&bvh, seed, c, radius, &opt, begin, end, t);
        slots[slot].t += CounterTotals{t[0], t[1], t[2], t[3]};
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
                    out.write(i, h);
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
