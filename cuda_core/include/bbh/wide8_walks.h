// The incoherent rays of the CPU batch loop in fast mode, traced two at a time with their
// walks' steps interleaved (host code).
//
// One ray's 8-wide traversal is a chain of dependent steps: a node's child index, its load, its
// slab tests, the next index. On trees that outgrow the L2 cache (the bunny's; the batch loop
// takes this path above kWide8PrefetchNodes nodes) each load waits for L3 and one ray leaves the
// core idle meanwhile; a second, independent walk fills that wait with its own work. On trees
// that stay cached (Suzanne's) it did not pay. Walks outlive the caller's groups of eight: a
// group's rays are queued and a finished walk takes the next one at once, so that no ray waits
// for the slowest of its group.
// Robust walks carry the watertight ray's constants as well; two of them were slower than one
// (the batch loop runs those one at a time).
#pragma once
#include "ray_batch.h"
#include "wide8.h"

namespace bbh {
namespace detail {

// A ray in the tree's frame, its place in the batch, and the scale that takes its t back.
struct QueuedRay {
    Ray ray;
    int64_t index;
    float t_back;
};

template <bool AnyHit, class Isect>
class InterleavedWalks {
public:
    static constexpr int kWalks = 2;
    bool refine_t = true;  // false: hit distances unrefined (TraceOptions::refine_t)

    // Queues a ray. At most kQueue between two calls of run.
    void add(const QueuedRay& q) { queue_[queued_++] = q; }

    // Steps the walks, a finished one taking the next queued ray, until one is over with no ray
    // left to take (drain: until every walk is over). Finished rays' hits are written to out.
    void run(const Wide8View& w, const HitBatch& out, CounterTotals& totals, bool drain) {
        for (;;) {
            bool stepped = false;
            for (int j = 0; j < kWalks; ++j) {
                if (!live_[j] && !refill(j, w, out, totals)) {
                    if (!drain) return;
                    continue;
                }
                stepped = true;
                if (!walk_[j].step(w)) {
                    finish(j, w, out, totals);
                    live_[j] = false;
                }
            }
            if (!stepped) return;
        }
    }

private:
    static constexpr int kQueue = 8;  // one group: run returns with the queue empty

    // Starts walk j on the next queued ray that has something to walk; false when none is left.
    bool refill(int j, const Wide8View& w, const HitBatch& out, CounterTotals& totals) {
        while (taken_ < queued_) {
            ray_[j] = queue_[taken_++];
            if (walk_[j].start(w, ray_[j].ray, Isect::prepare(ray_[j].ray))) {
                live_[j] = true;
                break;
            }
            finish(j, w, out, totals);  // an empty tree: a miss
        }
        if (taken_ == queued_) taken_ = queued_ = 0;
        return live_[j];
    }

    void finish(int j, const Wide8View& w, const HitBatch& out, CounterTotals& totals) {
        const Hit& h = walk_[j].best;
        const int64_t i = ray_[j].index;
        const bool hit = h.found();
        float t = h.t;
        if constexpr (!Isect::is_robust)  // the fast hit's t, refined (triangle.h: refined_t)
            if (hit && refine_t) t = refined_hit_t(w.blocks, h.slot, ray_[j].ray, t);
        out.write(i, hit, t * ray_[j].t_back, h.u, h.v, h.prim);
        totals.add_ray(hit);
    }

    Wide8Walk<AnyHit, Isect, ProductionMode> walk_[kWalks];
    QueuedRay ray_[kWalks];
    bool live_[kWalks] = {};
    QueuedRay queue_[kQueue];
    int queued_ = 0, taken_ = 0;
};

}  // namespace detail
}  // namespace bbh
