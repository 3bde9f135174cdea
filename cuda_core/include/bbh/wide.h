// The 4-wide BBH: each node stores its four children's boxes (structure of arrays, so one
// node fetch tests four boxes with SIMD-friendly loops) and leaves hold triangles in blocks of
// four. Built by collapsing the binary tree (src/wide_builder.cpp). BBH_HD like the rest: on
// the CPU the four-lane loops vectorise, on the GPU they run as plain scalar loops.
#pragma once
#include "counters.h"
#include "intersectors.h"
#include "ties.h"

#if !defined(BBH_NO_SIMD) && !defined(__CUDACC__) && (defined(__SSE2__) || defined(_M_X64))
#include <emmintrin.h>
#define BBH_SSE 1
#else
#define BBH_SSE 0
#endif

namespace bbh {

constexpr int kWideWidth = 4;
// Each wide level pushes at most three children; wide depth <= binary depth <= kMaxDepth.
constexpr int kWideStack = (kWideWidth - 1) * int(kMaxDepth) + 1;

struct alignas(64) WideNode {
    float lo[3][kWideWidth];  // [axis][child]; an empty slot has lo = hi = +inf
    float hi[3][kWideWidth];
    int32_t child[kWideWidth];        // inner child: wide node index; leaf: first TriBlock; empty: -1
    uint32_t leaf_tris[kWideWidth];   // leaf: triangle count; inner or empty: 0
};
static_assert(sizeof(WideNode) == 128, "wide node is two cache lines");

// Four triangles as vertices p[vertex][axis][lane]; unused lanes have prim = -1.
struct alignas(16) TriBlock {
    float p[3][3][kWideWidth];
    int32_t prim[kWideWidth];  // the caller's triangle index
};

// The vertices of the triangle at Hit::slot `slot` (4 x block + lane) of a wide layout.
BBH_HD void block_triangle(const TriBlock* blocks, int32_t slot, Vec3& p0, Vec3& p1, Vec3& p2) {
    const TriBlock& b = blocks[slot / kWideWidth];
    const int k = slot % kWideWidth;
    p0 = Vec3{b.p[0][0][k], b.p[0][1][k], b.p[0][2][k]};
    p1 = Vec3{b.p[1][0][k], b.p[1][1][k], b.p[1][2][k]};
    p2 = Vec3{b.p[2][0][k], b.p[2][1][k], b.p[2][2][k]};
}

// The fast closest hit's t from its triangle's vertices (triangle.h: refined_t).
BBH_HD float refined_hit_t(const TriBlock* blocks, int32_t slot, const Ray& r, float t) {
    Vec3 p0, p1, p2;
    block_triangle(blocks, slot, p0, p1, p2);
    return refined_t(r, p0, p1, p2, t);
}

struct WideView {
    const WideNode* nodes = nullptr;
    uint32_t node_count = 0;
    const TriBlock* blocks = nullptr;
};

namespace detail {

BBH_HD int lowest_bit(uint32_t m) {
#if defined(__CUDA_ARCH__)
    return __ffs(int(m)) - 1;
#else
    return __builtin_ctz(m);
#endif
}
// The four slab tests of a node: entry distances into dist, hit children as a bit mask.
// Empty slots (child -1, lo = hi = +inf) are masked out: with no hit yet (limit = inf) their
// slab test would give inf <= inf.
template <bool Conservative>
BBH_HD uint32_t box_entry4(const WideNode& n, const Ray& r, float limit, float dist[kWideWidth]) {
    if constexpr (Conservative) {
        // Robust mode: the very slab logic of box.h (exact for zero direction components,
        // padded exit), lane by lane.
        uint32_t mask = 0;
        for (int k = 0; k < kWideWidth; ++k) {
            float x0, x1, y0, y1, z0, z1;
            conservative_slab(n.lo[0][k], n.hi[0][k], r.o.x, r.d.x, r.inv.x, x0, x1);
            conservative_slab(n.lo[1][k], n.hi[1][k], r.o.y, r.d.y, r.inv.y, y0, y1);
            conservative_slab(n.lo[2][k], n.hi[2][k], r.o.z, r.d.z, r.inv.z, z0, z1);
            const float tnear = max_f(max_f(x0, y0), max_f(z0, r.tmin));
            const float tfar = min_f(min_f(min_f(x1, y1), z1), limit) * kSlabPad;
            dist[k] = tnear;
            mask |= uint32_t((tnear <= tfar) & (n.child[k] >= 0)) << k;
        }
        return mask;
    }
#if BBH_SSE
    const __m128 ox = _mm_set1_ps(r.o.x), oy = _mm_set1_ps(r.o.y), oz = _mm_set1_ps(r.o.z);
    const __m128 ix = _mm_set1_ps(r.inv.x), iy = _mm_set1_ps(r.inv.y), iz = _mm_set1_ps(r.inv.z);
    const __m128 tx0 = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(n.lo[0]), ox), ix);
    const __m128 tx1 = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(n.hi[0]), ox), ix);
    const __m128 ty0 = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(n.lo[1]), oy), iy);
    const __m128 ty1 = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(n.hi[1]), oy), iy);
    const __m128 tz0 = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(n.lo[2]), oz), iz);
    const __m128 tz1 = _mm_mul_ps(_mm_sub_ps(_mm_load_ps(n.hi[2]), oz), iz);
    const __m128 tnear = _mm_max_ps(_mm_max_ps(_mm_min_ps(tx0, tx1), _mm_min_ps(ty0, ty1)),
                                    _mm_max_ps(_mm_min_ps(tz0, tz1), _mm_set1_ps(r.tmin)));
    __m128 tfar = _mm_min_ps(_mm_max_ps(tx0, tx1), _mm_min_ps(_mm_max_ps(ty0, ty1), _mm_max_ps(tz0, tz1)));
    tfar = _mm_min_ps(tfar, _mm_set1_ps(limit));
    _mm_storeu_ps(dist, tnear);
    const uint32_t empty = uint32_t(_mm_movemask_ps(_mm_castsi128_ps(_mm_load_si128((const __m128i*)n.child))));
    return uint32_t(_mm_movemask_ps(_mm_cmple_ps(tnear, tfar))) & ~empty;
#else
    uint32_t mask = 0;
    for (int k = 0; k < kWideWidth; ++k) {
        const float tx0 = (n.lo[0][k] - r.o.x) * r.inv.x, tx1 = (n.hi[0][k] - r.o.x) * r.inv.x;
        const float ty0 = (n.lo[1][k] - r.o.y) * r.inv.y, ty1 = (n.hi[1][k] - r.o.y) * r.inv.y;
        const float tz0 = (n.lo[2][k] - r.o.z) * r.inv.z, tz1 = (n.hi[2][k] - r.o.z) * r.inv.z;
        const float tnear = max_f(max_f(min_f(tx0, tx1), min_f(ty0, ty1)), max_f(min_f(tz0, tz1), r.tmin));
        const float tfar = min_f(min_f(max_f(tx0, tx1), min_f(max_f(ty0, ty1), max_f(tz0, tz1))), limit);
        dist[k] = tnear;
        mask |= uint32_t((tnear <= tfar) & (n.child[k] >= 0)) << k;
    }
    return mask;
#endif
}

// Moller-Trumbore on four lanes at once, with the same operations in the same order as
// intersect_moller_trumbore (no FMA contraction: the build passes -ffp-contract=off), so a
// triangle gives bitwise the same t, u, v whichever layout traced it. Returns the lanes that
// hit in (tmin, best.t); the nearest of them is taken into best (with Hit::slot slot0 + lane).
// Ties::LowerPrim: a hit at exactly best.t replaces it when its triangle index is lower
// (nearer_by_prim).
template <Ties TieRule = Ties::FirstFound>
BBH_HD int intersect_block_fast(const TriBlock& b, const Ray& r, Hit& best, int32_t slot0) {
    float tt[kWideWidth], uu[kWideWidth], vv[kWideWidth];
    uint32_t mask;
#if BBH_SSE
    const __m128 p0x = _mm_load_ps(b.p[0][0]), p0y = _mm_load_ps(b.p[0][1]), p0z = _mm_load_ps(b.p[0][2]);
    const __m128 e1x = _mm_sub_ps(_mm_load_ps(b.p[1][0]), p0x), e1y = _mm_sub_ps(_mm_load_ps(b.p[1][1]), p0y),
                 e1z = _mm_sub_ps(_mm_load_ps(b.p[1][2]), p0z);
    const __m128 e2x = _mm_sub_ps(_mm_load_ps(b.p[2][0]), p0x), e2y = _mm_sub_ps(_mm_load_ps(b.p[2][1]), p0y),
                 e2z = _mm_sub_ps(_mm_load_ps(b.p[2][2]), p0z);
    const __m128 dx = _mm_set1_ps(r.d.x), dy = _mm_set1_ps(r.d.y), dz = _mm_set1_ps(r.d.z);
    // pv = d x e2
    const __m128 pvx = _mm_sub_ps(_mm_mul_ps(dy, e2z), _mm_mul_ps(dz, e2y));
    const __m128 pvy = _mm_sub_ps(_mm_mul_ps(dz, e2x), _mm_mul_ps(dx, e2z));
    const __m128 pvz = _mm_sub_ps(_mm_mul_ps(dx, e2y), _mm_mul_ps(dy, e2x));
    const __m128 det = _mm_add_ps(_mm_add_ps(_mm_mul_ps(e1x, pvx), _mm_mul_ps(e1y, pvy)), _mm_mul_ps(e1z, pvz));
    const __m128 inv_det = _mm_div_ps(_mm_set1_ps(1.0f), det);
    const __m128 tvx = _mm_sub_ps(_mm_set1_ps(r.o.x), p0x), tvy = _mm_sub_ps(_mm_set1_ps(r.o.y), p0y),
                 tvz = _mm_sub_ps(_mm_set1_ps(r.o.z), p0z);
    const __m128 u = _mm_mul_ps(
        _mm_add_ps(_mm_add_ps(_mm_mul_ps(tvx, pvx), _mm_mul_ps(tvy, pvy)), _mm_mul_ps(tvz, pvz)), inv_det);
    // qv = tv x e1
    const __m128 qvx = _mm_sub_ps(_mm_mul_ps(tvy, e1z), _mm_mul_ps(tvz, e1y));
    const __m128 qvy = _mm_sub_ps(_mm_mul_ps(tvz, e1x), _mm_mul_ps(tvx, e1z));
    const __m128 qvz = _mm_sub_ps(_mm_mul_ps(tvx, e1y), _mm_mul_ps(tvy, e1x));
    const __m128 v = _mm_mul_ps(
        _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, qvx), _mm_mul_ps(dy, qvy)), _mm_mul_ps(dz, qvz)), inv_det);
    const __m128 t = _mm_mul_ps(
        _mm_add_ps(_mm_add_ps(_mm_mul_ps(e2x, qvx), _mm_mul_ps(e2y, qvy)), _mm_mul_ps(e2z, qvz)), inv_det);
    const __m128 zero = _mm_setzero_ps(), one = _mm_set1_ps(1.0f);
    __m128 ok = _mm_cmpneq_ps(det, zero);
    ok = _mm_and_ps(ok, _mm_and_ps(_mm_cmpge_ps(u, zero), _mm_cmple_ps(u, one)));
    ok = _mm_and_ps(ok, _mm_and_ps(_mm_cmpge_ps(v, zero), _mm_cmple_ps(_mm_add_ps(u, v), one)));
    ok = _mm_and_ps(ok, _mm_and_ps(_mm_cmpgt_ps(t, _mm_set1_ps(r.tmin)),
                                             (TieRule == Ties::LowerPrim) ? _mm_cmple_ps(t, _mm_set1_ps(best.t))
                                                       : _mm_cmplt_ps(t, _mm_set1_ps(best.t))));
    // padding lanes have prim = -1: the sign bit of the integer lane
    ok = _mm_andnot_ps(_mm_castsi128_ps(_mm_srai_epi32(_mm_load_si128((const __m128i*)b.prim), 31)), ok);
    mask = uint32_t(_mm_movemask_ps(ok));
    if (!mask) return -1;
    _mm_storeu_ps(tt, t); _mm_storeu_ps(uu, u); _mm_storeu_ps(vv, v);
#else
    mask = 0;
    for (int k = 0; k < kWideWidth; ++k) {
        const Vec3 p0{b.p[0][0][k], b.p[0][1][k], b.p[0][2][k]};
        const Vec3 e1 = Vec3{b.p[1][0][k], b.p[1][1][k], b.p[1][2][k]} - p0;
        const Vec3 e2 = Vec3{b.p[2][0][k], b.p[2][1][k], b.p[2][2][k]} - p0;
        const Vec3 pv = cross(r.d, e2);
        const float det = dot(e1, pv);
        const float inv_det = 1.0f / det;
        const Vec3 tv = r.o - p0;
        const float u = dot(tv, pv) * inv_det;
        const Vec3 qv = cross(tv, e1);
        const float v = dot(r.d, qv) * inv_det;
        const float t = dot(e2, qv) * inv_det;
        // bitwise &, not &&: one predictable branch instead of six unpredictable ones
        const bool ok = (det != 0.0f) & (u >= 0.0f) & (u <= 1.0f) & (v >= 0.0f) & (u + v <= 1.0f) &
                        (t > r.tmin) & ((TieRule == Ties::LowerPrim) ? t <= best.t : t < best.t) & (b.prim[k] >= 0);
        mask |= uint32_t(ok) << k;
        tt[k] = t; uu[k] = u; vv[k] = v;
    }
    if (!mask) return -1;
#endif
    int found = -1;
    for (; mask; mask &= mask - 1) {
        const int k = lowest_bit(mask);
        if ((TieRule == Ties::LowerPrim) ? nearer_by_prim(tt[k], b.prim[k], best) : tt[k] < best.t) {
            best.t = tt[k]; best.u = uu[k]; best.v = vv[k]; best.prim = b.prim[k]; best.slot = slot0 + k;
            found = k;
        }
    }
    return found;
}

// The watertight test on a block's triangles in lane order; TieRule as intersect_block_fast
// (the 8-wide walks: ties at equal t go to the lower triangle index, see tie_limit).
template <Ties TieRule = Ties::FirstFound>
BBH_HD int intersect_block_robust(const TriBlock& b, const WatertightRay<float>& w, Hit& best, int32_t slot0) {
    int found = -1;
    for (int k = 0; k < kWideWidth; ++k) {
        if (b.prim[k] < 0) continue;
        const Vec3 p0{b.p[0][0][k], b.p[0][1][k], b.p[0][2][k]};
        const Vec3 p1{b.p[1][0][k], b.p[1][1][k], b.p[1][2][k]};
        const Vec3 p2{b.p[2][0][k], b.p[2][1][k], b.p[2][2][k]};
        float t, u, v;
        if (TieRule == Ties::FirstFound ? intersect_watertight<float>(w, p0, p1, p2, best.t, t, u, v)
                       : intersect_watertight<float>(w, p0, p1, p2, tie_limit(best.t), t, u, v) &&
                             nearer_by_prim(t, b.prim[k], best)) {
            best.t = t; best.u = u; best.v = v; best.prim = b.prim[k]; best.slot = slot0 + k;
            found = k;
        }
    }
    return found;
}

template <bool AnyHit, class Isect, class Counter>
BBH_HD bool test_wide_leaf(const WideView& w, int32_t first_block, uint32_t tris, const Ray& ray,
                           const typename Isect::RayData& rd, Hit& best, Counter& counter) {
    const uint32_t blocks = (tris + kWideWidth - 1) / kWideWidth;
    for (uint32_t b = 0; b < blocks; ++b) {
        const uint32_t lanes = tris - b * kWideWidth;
        for (uint32_t k = 0; k < lanes && k < uint32_t(kWideWidth); ++k) counter.record_triangle_test();
        const int32_t slot0 = int32_t(kWideWidth * (uint32_t(first_block) + b));
        int found;
        if constexpr (Isect::is_robust) found = intersect_block_robust(w.blocks[first_block + b], rd, best, slot0);
        else found = intersect_block_fast(w.blocks[first_block + b], ray, best, slot0);
        if (AnyHit && found >= 0) return true;
    }
    return false;
}

// Ordered traversal of the wide tree: the hit children of a node are sorted by entry
// distance, the nearest is entered at once and the others pushed far-first; popped entries
// farther than the best hit are dropped. One hit child (the common case deep in the tree)
// takes no sorting and no stack traffic.
template <bool AnyHit, class Isect, class Counter>
BBH_HD void traverse_wide(const WideView& w, const Ray& ray, const typename Isect::RayData& rd, Hit& best,
                          Counter& counter) {
    if (w.node_count == 0) return;
    int32_t stack_child[kWideStack];
    uint32_t stack_tris[kWideStack];
    float stack_t[kWideStack];
    int sp = 0;
    int32_t child = 0;   // the entry being processed: an inner node (tris == 0) or a leaf
    uint32_t tris = 0;
    for (;;) {
        if (tris == 0) {
            const WideNode& n = w.nodes[child];
            float dist[kWideWidth];
            uint32_t mask = box_entry4<Isect::is_robust>(n, ray, best.t, dist);
            if (Counter::enabled)
                for (int k = 0; k < kWideWidth; ++k) if (n.child[k] >= 0) counter.record_box_test();
            if (mask != 0) {
                int nearest = lowest_bit(mask);
                if (AnyHit) {
                    // Any hit ends the query, so the order is free: no sorting, slot order.
                    for (uint32_t m = mask & (mask - 1); m; m &= m - 1) {
                        const int k = lowest_bit(m);
                        stack_child[sp] = n.child[k]; stack_tris[sp] = n.leaf_tris[k]; stack_t[sp] = dist[k];
                        ++sp;
                    }
                } else if (mask & (mask - 1)) {  // more than one child hit
                    // Sort the hit children (2..4) by entry distance, push all but the nearest.
                    int order[kWideWidth];
                    int hit_count = 0;
                    for (uint32_t m = mask; m; m &= m - 1) {
                        const int k = lowest_bit(m);
                        int j = hit_count++;
                        while (j > 0 && dist[order[j - 1]] > dist[k]) { order[j] = order[j - 1]; --j; }
                        order[j] = k;
                    }
                    for (int j = hit_count - 1; j > 0; --j) {
                        const int k = order[j];
                        stack_child[sp] = n.child[k]; stack_tris[sp] = n.leaf_tris[k]; stack_t[sp] = dist[k];
                        ++sp;
                    }
                    nearest = order[0];
                }
                child = n.child[nearest];
                tris = n.leaf_tris[nearest];
                continue;
            }
        } else if (test_wide_leaf<AnyHit, Isect>(w, child, tris, ray, rd, best, counter)) {
            return;
        }
        // Pop the nearest pending entry that may still hold a nearer hit.
        for (;;) {
            if (sp == 0) return;
            --sp;
            if (stack_t[sp] <= best.t) break;
        }
        child = stack_child[sp];
        tris = stack_tris[sp];
    }
}

}  // namespace detail
}  // namespace bbh
