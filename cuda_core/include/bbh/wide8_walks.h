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
#include "wide8_packet.h"

#if BBH_AVX2  // host code of the AVX2 and AVX-512 builds, as the batch loop (wide8_batch.h)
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

    InterleavedWalks() {
        for (int s = 0; s < kSlots; ++s) free_[s] = uint8_t(s);
    }

    // Queues lane k of a packet's rays. At most kQueue between two calls of run.
    BBH_INLINED void add(const PacketRays& rays, int k, int64_t index, float t_back) {
        const uint8_t s = free_[--free_count_];
        slots_[s].ray = rays[k];  // field by field from the packet's lanes: no copy to stall on
        slots_[s].index = index;
        slots_[s].t_back = t_back;
        queue_[queued_++] = s;
    }

    // Steps the walks, a finished one taking the next queued ray, until one is over with no ray
    // left to take (drain: until every walk is over). Finished rays' hits are written to out.
    void run(const Wide8View& w, const HitBatch& out, CounterTotals& totals, bool drain) {
        static_assert(kWalks == 2, "the loop below steps two walks");
        for (;;) {
            // Most steps: both walks live, stepped in turn until one ends, with none of the
            // bookkeeping below (the same steps in the same order).
            if (live_[0] && live_[1]) {
                bool on0, on1;
                do {
                    on0 = walk_[0].step(w);
                    on1 = walk_[1].step(w);
                } while (on0 && on1);
                if (!on0) { finish(0, w, out, totals); live_[0] = false; }
                if (!on1) { finish(1, w, out, totals); live_[1] = false; }
            }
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
    // The rays queued and those of the live walks, each in a slot of its own until its walk is
    // over (a walk reads its ray in place: Wide8Walk::ray), so at most kQueue + kWalks.
    static constexpr int kSlots = kQueue + kWalks;

    // Starts walk j on the next queued ray that has something to walk; false when none is left.
    bool refill(int j, const Wide8View& w, const HitBatch& out, CounterTotals& totals) {
        while (taken_ < queued_) {
            slot_of_[j] = queue_[taken_++];
            const Ray& ray = slots_[slot_of_[j]].ray;
            if (walk_[j].start(w, ray, Isect::prepare(ray))) {
                live_[j] = true;
                break;
            }
            finish(j, w, out, totals);  // an empty tree: a miss
        }
        if (taken_ == queued_) taken_ = queued_ = 0;
        return live_[j];
    }

    // Writes walk j's hit and frees its ray's slot.
    void finish(int j, const Wide8View& w, const HitBatch& out, CounterTotals& totals) {
        const Hit& h = walk_[j].best;
        const QueuedRay& q = slots_[slot_of_[j]];
        const bool hit = h.found();
        float t = h.t;
        if constexpr (!Isect::is_robust)  // the fast hit's t, refined (triangle.h: refined_t)
            if (hit && refine_t) t = refined_hit_t(w.blocks, h.slot, q.ray, t);
        out.write(q.index, hit, t * q.t_back, h.u, h.v, h.prim);
        totals.add_ray(hit);
        free_[free_count_++] = slot_of_[j];
    }

    Wide8Walk<AnyHit, Isect, ProductionMode> walk_[kWalks];
    bool live_[kWalks] = {};
    uint8_t slot_of_[kWalks] = {};
    QueuedRay slots_[kSlots];
    uint8_t free_[kSlots];
    int free_count_ = kSlots;
    uint8_t queue_[kQueue];  // slots of the queued rays, in order
    int queued_ = 0, taken_ = 0;
};

}  // namespace detail
}  // namespace bbh
#endif
