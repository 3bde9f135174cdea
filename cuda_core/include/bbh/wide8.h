// The 8-wide traversal: Wide8Walk, a resumable one-ray walk (ordered, far-first stack), and
// traverse_wide8. The node, slab test, triangle tests and ordering helpers it runs have one
// header each (wide8_node.h, wide8_slab.h, wide8_triangles.h, wide8_order.h).
#pragma once
#include "wide8_node.h"
#include "wide8_order.h"
#include "wide8_slab.h"
#include "wide8_triangles.h"

namespace bbh {
namespace detail {

// Ordered traversal of the 8-wide tree, as traverse_wide: the nearest hit child is entered at
// once and the others pushed far-first; popped entries farther than the best hit are dropped.
// One and two hit children (most nodes) take a compare or two; three or more are sorted by
// far_first_key. Any-hit queries skip the ordering.
//
// The traversal is a resumable walk: step() visits one node or one leaf. traverse_wide8 runs
// one walk from the root to its end; the packet traversal (wide8_packet.h) starts one at the
// subtree where a ray leaves its packet, seeded with the ray's best hit so far.
template <bool AnyHit, class Isect, class Counter>
struct Wide8Walk {
    Box8Ray br;
    // The caller's ray, which outlives the walk: read in place, not copied (a copy's vector loads
    // of a ray the caller had just built field by field stalled on store forwarding, once per ray).
    const Ray* ray;
    typename Isect::RayData rd;
    Hit best;
    Counter counter;
    int32_t child;
    uint32_t tris;
    int sp;
    // The stack as three arrays, so that a sorted node pushes with three vector stores (all
    // eight lanes: hence the slack).
    alignas(32) int32_t stack_child[kWide8Stack + kWide8Width];
    alignas(32) uint32_t stack_tris[kWide8Stack + kWide8Width];
    alignas(32) float stack_t[kWide8Stack + kWide8Width];

    // Starts at the root; best.t is the ray's tmax. False when there is nothing to walk. r must
    // outlive the walk.
    BBH_HD bool start(const Wide8View& w, const Ray& r, const typename Isect::RayData& data) {
        ray = &r;
        rd = data;
        best = Hit{};
        best.t = r.tmax;
        counter = Counter{};
        br = make_box8_ray<Isect::is_robust>(r, w.fused_origin_limit);
        child = 0;
        tris = 0;
        sp = 0;
        return w.node_count != 0;
    }

    // Visits the current node or leaf and moves to the next entry; false when the walk is over.
    // Always inlined, as enter_node: left to the compiler's size heuristics, both went out of
    // line when the batch loop grew (issue 24's far-origin step), a call per node visit.
    BBH_HD_INLINED bool step(const Wide8View& w) {
        if (tris == 0) {
            if (enter_node(w)) return true;
        } else if (test_wide8_leaf<AnyHit, Isect>(w, child, tris, *ray, rd, best, counter)) {
            return false;  // any-hit: done
        }
        for (;;) {
            if (sp == 0) return false;
            --sp;
            if (stack_t[sp] <= best.t) break;
        }
        child = stack_child[sp];
        tris = stack_tris[sp];
        return true;
    }

private:
    // Slab-tests node `child`'s children; true when one of them is the next entry.
    BBH_HD_INLINED bool enter_node(const Wide8View& w) {
        const Node8& n = w.nodes[child];
        alignas(32) float dist[kWide8Width];
        const uint32_t hit_mask = box_entry8<Isect::is_robust>(n, br, best.t, dist);
        if constexpr (Counter::enabled)
            for (int k = 0; k < kWide8Width; ++k) if (n.child[k] >= 0) counter.record_box_test();
        if (hit_mask == 0) return false;
#if BBH_AVX2
        // Incoherent rays miss the caches on most nodes: fetch every hit child's node (or
        // first triangle blocks) now, so that it arrives while this node is sorted and, for
        // the pushed ones, long before they are popped.
        for (uint32_t m = w.prefetch ? hit_mask : 0u; m; m &= m - 1) prefetch_child(w, n, lowest_bit(m));
#endif
        const int k0 = lowest_bit(hit_mask);
        const uint32_t rest = hit_mask & (hit_mask - 1);
        if (rest == 0) {  // one hit child
            go(n, k0);
            return true;
        }
        if constexpr (AnyHit) {  // the others pushed in slot order, unsorted
#if BBH_AVX2
            push_slots(n, packed_lanes(rest), _mm256_load_ps(dist), __builtin_popcount(rest));
#else
            for (uint32_t m = rest; m; m &= m - 1) push(n, lowest_bit(m), dist);
#endif
            go(n, k0);
            return true;
        }
        if ((rest & (rest - 1)) == 0) {  // two: enter the nearer, push the farther
            const int k1 = lowest_bit(rest);
            const bool first = dist[k0] <= dist[k1];
            push(n, first ? k1 : k0, dist);
            go(n, first ? k0 : k1);
            return true;
        }
        // Three or more: push all far-first and enter the last pushed (the nearest), whose slot a
        // three-step minimum finds (nearest_slot) while the sort runs: read back from the stack,
        // the next node's loads waited for the sort (Suzanne's trace 5 % slower).
#if BBH_AVX2
        const __m256 vdist = _mm256_load_ps(dist);
        // all but the nearest pushed (it is the sort's last lane, past the new top), then entered
        push_slots(n, sort_slots_far_first(vdist, hit_mask), vdist, __builtin_popcount(hit_mask) - 1);
        go(n, nearest_slot(vdist, hit_mask));
        return true;
#else
        int32_t keys[kWide8Width];
        int count = 0;
        for (uint32_t m = hit_mask; m; m &= m - 1) {  // insertion sort, largest key first
            const int k = lowest_bit(m);
            const int32_t key = far_first_key(dist[k], k);
            int j = count++;
            for (; j > 0 && keys[j - 1] < key; --j) keys[j] = keys[j - 1];
            keys[j] = key;
        }
        for (int i = 0; i < count; ++i) push(n, keys[i] & 7, dist);
        --sp;
        child = stack_child[sp];
        tris = stack_tris[sp];
        return true;
#endif
    }

    BBH_HD void go(const Node8& n, int k) {
        child = n.child[k];
        tris = n.leaf_tris[k];
    }
    BBH_HD void push(const Node8& n, int k, const float* dist) {
        stack_child[sp] = n.child[k];
        stack_tris[sp] = n.leaf_tris[k];
        stack_t[sp] = dist[k];
        ++sp;
    }
#if BBH_AVX2
    // Pushes the children in lanes 0..count-1 of slots (slot indices), in lane order: three
    // vector stores of all eight lanes (hence the stacks' slack).
    BBH_INLINED void push_slots(const Node8& n, __m256i slots, __m256 dist, int count) {
        auto lanes = [](const void* p) { return _mm256_load_si256(reinterpret_cast<const __m256i*>(p)); };
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(stack_child + sp), _mm256_permutevar8x32_epi32(lanes(n.child), slots));
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(stack_tris + sp),
                            _mm256_permutevar8x32_epi32(lanes(n.leaf_tris), slots));
        _mm256_storeu_ps(stack_t + sp, _mm256_permutevar8x32_ps(dist, slots));
        sp += count;
    }
#endif
};

template <bool AnyHit, class Isect, class Counter>
BBH_HD void traverse_wide8(const Wide8View& w, const Ray& ray, const typename Isect::RayData& rd, Hit& best,
                           Counter& counter) {
    Wide8Walk<AnyHit, Isect, Counter> walk;
    if (walk.start(w, ray, rd)) {
        walk.best = best;
        walk.counter = counter;
        while (walk.step(w)) {}
        best = walk.best;
        counter = walk.counter;
    }
}

}  // namespace detail
}  // namespace bbh
