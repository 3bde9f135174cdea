// The traversals. Each is one function template over compile-time policies:
//   Counter     CountingMode or ProductionMode (counters.h)
//   AnyHit      stop at the first hit in range (shadow rays) instead of the closest
//   Intersector FastIntersector or RobustIntersector (intersectors.h)
// All are BBH_HD: the same code runs in a CPU thread and in a CUDA thread.
#pragma once
#include "counters.h"
#include "intersectors.h"
#include "node.h"
#include "wide.h"
#include "wide8.h"

namespace bbh {

enum class Traversal : int {
    Baseline = 0,  // article: left child first, skip index on a miss, no cutoff
    Cutoff = 1,    // article: + early cutoff (skip boxes not nearer than the best hit)
    DirHeur = 2,   // article: + ray-direction heuristic, stackless with a bit trail
    Ordered = 3,   // nearer child by actual entry distance, small fixed stack
    Wide = 4,      // 4-wide tree, child boxes in the parent, children sorted by entry distance
    Wide8 = 5,     // 8-wide tree (AVX2/AVX-512 on the CPU where available), otherwise as Wide
};
constexpr int kTraversalCount = 6;
// Their names, by value, as the Python API, the plugin and the CLI spell them (bbh._core.traversal_names).
constexpr const char* kTraversalNames[] = {"baseline", "cutoff", "dirheur", "ordered", "wide", "wide8"};
static_assert(sizeof(kTraversalNames) / sizeof(kTraversalNames[0]) == kTraversalCount, "a name per traversal");

namespace detail {

// Tests the leaf's triangles; returns true when an any-hit query may stop.
template <bool AnyHit, class Isect, class Counter>
BBH_HD bool test_leaf(const BBHView& bvh, const Node& leaf, const Ray& ray,
                      const typename Isect::RayData& rd, Hit& best, Counter& counter) {
    for (uint32_t k = leaf.first; k < leaf.first + leaf.count; ++k) {
        counter.record_triangle_test();
        Hit h;
        if (Isect::intersect(rd, ray, bvh.verts + 3 * k, best.t, h)) {
            h.prim = int32_t(k);
            best = h;
            if (AnyHit) return true;
        }
    }
    return false;
}

template <class Isect>
BBH_HD float entry(const Node& n, const Ray& ray, float limit) {
    return box_entry<Isect::is_robust>(n.box, ray, limit);
}

// Near child for the ray-direction heuristic: a ray heading towards +axis meets the
// lower ("left") half first.
BBH_HD int32_t near_child(const Node& n, int32_t index, const Ray& ray) {
    return ray.d[int(n.axis)] > 0.0f ? index + 1 : n.right;
}
BBH_HD int32_t far_child(const Node& n, int32_t index, const Ray& ray) {
    return ray.d[int(n.axis)] > 0.0f ? n.right : index + 1;
}

// Baseline and cutoff: the pre-order walk with skip indices of the article.
template <bool Cutoff, bool AnyHit, class Isect, class Counter>
BBH_HD void traverse_skip(const BBHView& bvh, const Ray& ray, const typename Isect::RayData& rd,
                          Hit& best, Counter& counter) {
    int32_t i = 0;
    const int32_t n = int32_t(bvh.node_count);
    while (i < n) {
        const Node& node = bvh.nodes[i];
        counter.record_box_test();
        const float limit = Cutoff ? best.t : ray.tmax;
        if (entry<Isect>(node, ray, limit) == kInf) { i = node.skip; continue; }
        if (node.is_leaf()) {
            if (test_leaf<AnyHit, Isect>(bvh, node, ray, rd, best, counter)) return;
            i = node.skip;
        } else {
            i = i + 1;
        }
    }
}

// The article's ray-direction heuristic: stackless, one trail bit per level (set once the
// far child is being processed) and parent indices to climb back up. Early cutoff included.
template <bool AnyHit, class Isect, class Counter>
BBH_HD void traverse_dirheur(const BBHView& bvh, const Ray& ray, const typename Isect::RayData& rd,
                             Hit& best, Counter& counter) {
    if (bvh.node_count == 0) return;
    uint64_t trail = 0;
    uint32_t depth = 0;
    int32_t i = 0;
    for (;;) {
        const Node& node = bvh.nodes[i];
        counter.record_box_test();
        if (entry<Isect>(node, ray, best.t) != kInf) {
            if (!node.is_leaf()) {
                trail &= ~(uint64_t(1) << depth);
                i = near_child(node, i, ray);
                ++depth;
                continue;
            }
            if (test_leaf<AnyHit, Isect>(bvh, node, ray, rd, best, counter)) return;
        }
        // Climb until an ancestor whose far child is still to be processed.
        for (;;) {
            if (i == 0) return;
            const int32_t p = bvh.nodes[i].parent;
            --depth;
            const uint64_t bit = uint64_t(1) << depth;
            if (!(trail & bit)) {
                trail |= bit;
                i = far_child(bvh.nodes[p], p, ray);
                ++depth;
                break;
            }
            i = p;
        }
    }
}

// Both children's boxes are tested at every inner node; the nearer is entered first and the
// farther pushed with its entry distance, to be dropped on pop when a hit is already nearer.
template <bool AnyHit, class Isect, class Counter>
BBH_HD void traverse_ordered(const BBHView& bvh, const Ray& ray, const typename Isect::RayData& rd,
                             Hit& best, Counter& counter) {
    if (bvh.node_count == 0) return;
    counter.record_box_test();
    if (entry<Isect>(bvh.nodes[0], ray, best.t) == kInf) return;
    int32_t stack_node[kMaxDepth];
    float stack_entry[kMaxDepth];
    int sp = 0;
    int32_t i = 0;
    for (;;) {
        const Node& node = bvh.nodes[i];
        if (!node.is_leaf()) {
            const int32_t l = i + 1, r = node.right;
            counter.record_box_test();
            counter.record_box_test();
            const float tl = entry<Isect>(bvh.nodes[l], ray, best.t);
            const float tr = entry<Isect>(bvh.nodes[r], ray, best.t);
            if (tl != kInf && tr != kInf) {
                const bool left_first = tl <= tr;
                stack_node[sp] = left_first ? r : l;
                stack_entry[sp] = left_first ? tr : tl;
                ++sp;
                i = left_first ? l : r;
                continue;
            }
            if (tl != kInf) { i = l; continue; }
            if (tr != kInf) { i = r; continue; }
        } else if (test_leaf<AnyHit, Isect>(bvh, node, ray, rd, best, counter)) {
            return;
        }
        for (;;) {
            if (sp == 0) return;
            --sp;
            if (stack_entry[sp] <= best.t) { i = stack_node[sp]; break; }
        }
    }
}

}  // namespace detail

// Traces one ray; the returned hit's prim is the caller's triangle index. The binary
// traversals find leaf-order indices, mapped here through bvh.prim_ids; the wide blocks
// store the caller's indices already.
template <Traversal T, bool AnyHit, class Isect, class Counter>
BBH_HD Hit trace_ray(const BBHView& bvh, const Ray& ray, Counter& counter) {
    Hit best;
    best.t = ray.tmax;
    const typename Isect::RayData rd = Isect::prepare(ray);
    if constexpr (T == Traversal::Baseline) detail::traverse_skip<false, AnyHit, Isect>(bvh, ray, rd, best, counter);
    if constexpr (T == Traversal::Cutoff) detail::traverse_skip<true, AnyHit, Isect>(bvh, ray, rd, best, counter);
    if constexpr (T == Traversal::DirHeur) detail::traverse_dirheur<AnyHit, Isect>(bvh, ray, rd, best, counter);
    if constexpr (T == Traversal::Ordered) detail::traverse_ordered<AnyHit, Isect>(bvh, ray, rd, best, counter);
    if constexpr (T == Traversal::Wide) {
        const WideView w{bvh.wide_nodes, bvh.wide_node_count, bvh.wide_blocks};
        detail::traverse_wide<AnyHit, Isect>(w, ray, rd, best, counter);
        return best.found() ? best : Hit{};  // blocks store the caller's triangle index already
    }
    if constexpr (T == Traversal::Wide8) {
        const Wide8View w = make_wide8_view(bvh);
        detail::traverse_wide8<AnyHit, Isect>(w, ray, rd, best, counter);
        return best.found() ? best : Hit{};
    }
    if (!best.found()) return Hit{};
    best.slot = best.prim;  // the leaf-order index locates the vertices
    best.prim = bvh.prim_ids[best.prim];
    return best;
}

}  // namespace bbh
