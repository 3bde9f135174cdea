// CPU batch driver: spreads rays over threads in small blocks taken from a shared counter
// (dynamic scheduling balances the cost of rays that miss against rays that hit).
#pragma once
#include "bbh/article_rays.h"
#include "bbh/brute_force.h"
#include "bbh/dispatch.h"
#include "bbh/ray_batch.h"

namespace bbh {

int resolve_threads(int requested);

// A watcher of long batches (Ctrl-C, progress bars): every function here that spreads rays over
// threads polls the calling thread's monitor between blocks of rays, from the calling thread
// only, at most every kPollSeconds, and stops taking blocks when poll returns false (the rays
// not yet traced are left unwritten). Installed for the calling thread by ScopedBatchMonitor;
// batches without one (the Mitsuba plugin's packets) are never polled.
struct BatchMonitor {
    static constexpr double kPollSeconds = 0.1;
    virtual ~BatchMonitor() = default;
    virtual bool poll(int64_t done, int64_t total) = 0;  // rays done of total; false: stop
    bool stopped = false;                                 // set when a poll stopped a batch
};

class ScopedBatchMonitor {
public:
    explicit ScopedBatchMonitor(BatchMonitor* monitor);
    ~ScopedBatchMonitor();
    ScopedBatchMonitor(const ScopedBatchMonitor&) = delete;
    ScopedBatchMonitor& operator=(const ScopedBatchMonitor&) = delete;

private:
    BatchMonitor* previous_;
};

CounterTotals trace_cpu(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt,
                        int threads);

// Traces the batch in the calling thread (no threads started, nothing allocated), on the
// ISA current_isa() picks: the entry point for callers that bring their own threads, such as
// the Mitsuba shape plugin with Embree's packets (up to 16 rays in SoA arrays, strides 1,
// rays.active as the packet's mask; inactive lanes are written as misses and cost nothing).
CounterTotals trace_serial(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt);

// trace_serial for the 8-wide traversal in production mode (opt's traversal and counters are
// not read): straight into the current ISA unit's packet entry, without the dispatch over every
// traversal and counter policy and without totals (a call's fixed costs weigh as much as its
// traversal on small meshes).
void trace_packet_serial(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt);

struct ArticleBench {
    CounterTotals totals;
    double seconds = 0.0;
};

// The article's benchmark: n rays generated on the fly from seed, traced, totals only.
ArticleBench bench_article_cpu(const BBHView& bvh, int64_t n, uint64_t seed, Vec3 center, float radius,
                               const TraceOptions& opt, int threads);

void article_rays_cpu(int64_t n, uint64_t seed, Vec3 center, float radius, float* origins, float* directions,
                      int threads);

// Brute-force references over a triangle soup (3 vertices per triangle, input order). The
// float32 one, given the tree's frame (builder.h: tree_frame), takes the soup already scaled by
// 2^frame->exp and traces every ray as the traversals do (brute_force.h: brute_force_in_frame),
// so that both make the same decisions; with frame null it intersects the soup and the rays as
// given with the plain tests, a reference that shares none of that machinery.
void brute_force_cpu(const Vec3* verts, uint32_t tri_count, const TreeFrame* frame, const RayBatch& rays,
                     const HitBatch& out, bool robust, bool any_hit, int threads);
void brute_force_f64_cpu(const Vec3* verts, uint32_t tri_count, const RayBatch& rays, double* t, double* u,
                         double* v, int32_t* prim, int threads);

}  // namespace bbh
