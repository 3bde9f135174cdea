// Closest-hit traversal of the 8-wide tree for a packet of eight rays at once (AVX2 and
// AVX-512 builds, host code only).
//
// The one-ray walk spends most of its time on dependent latencies and on branches that depend
// on the ray; near the root, where a packet's rays mostly visit the same nodes, it is cheaper
// to test one child box against all eight rays in one AVX step, and one triangle against all
// eight, with one branch per packet. Deeper down the rays part ways: a subtree that fewer than
// kPacketMinRays rays enter is finished by each ray's own walk (Wide8Walk), seeded with its
// best hit so far.
//
// Per ray, every slab and triangle test runs the operations of the one-ray code in the same
// order (the near plane of the one-ray test is the min of the two plane distances here, the
// far one the max: rounding is monotone), and a triangle replaces the best hit by
// nearer_by_prim, an order-independent rule: the packet returns bitwise the hits of the one-ray
// traversal.
#pragma once
#include "wide8.h"

#if BBH_AVX2
namespace bbh {
namespace detail {

constexpr int kPacketLanes = 8;
constexpr int kPacketMinRays = 3;

struct Packet8 {
    __m256 o[3], d[3], inv[3], tmin;
    __m256 t, u, v;  // best hit so far (t = the ray's tmax while none)
    __m256i prim;    // -1 while none
};

struct PacketEntry {
    __m256 tnear;  // entry distance per ray; NaN for rays that missed the box
    int32_t child;
    uint32_t tris;
};

inline uint32_t lanes_le(__m256 a, __m256 b) { return uint32_t(_mm256_movemask_ps(_mm256_cmp_ps(a, b, _CMP_LE_OQ))); }

inline float hmin(__m256 x) {
    __m128 m = _mm_min_ps(_mm256_castps256_ps128(x), _mm256_extractf128_ps(x, 1));
    m = _mm_min_ps(m, _mm_movehl_ps(m, m));
    m = _mm_min_ss(m, _mm_shuffle_ps(m, m, 1));
    return _mm_cvtss_f32(m);
}

// Moller-Trumbore of one triangle (lane k of block b) against every ray of the packet, in the
// operations of intersect_block_pair_fast; rays in `lanes` that hit nearer take the hit.
inline void intersect_packet_triangle(const TriBlock& b, int k, Packet8& p, __m256 lanes) {
    __m256 p0[3], e1[3], e2[3];
    for (int a = 0; a < 3; ++a) {
        p0[a] = _mm256_set1_ps(b.p[0][a][k]);
        e1[a] = _mm256_sub_ps(_mm256_set1_ps(b.p[1][a][k]), p0[a]);
        e2[a] = _mm256_sub_ps(_mm256_set1_ps(b.p[2][a][k]), p0[a]);
    }
    const MollerTrumbore8 m = moller_trumbore8(p0, e1, e2, p.d, p.o);
    const __m256 det = m.det, u = m.u, v = m.v, t = m.t;
    const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f);
    __m256 ok = _mm256_and_ps(lanes, _mm256_cmp_ps(det, zero, _CMP_NEQ_UQ));
    ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_cmp_ps(u, zero, _CMP_GE_OQ), _mm256_cmp_ps(u, one, _CMP_LE_OQ)));
    ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_cmp_ps(v, zero, _CMP_GE_OQ),
                                         _mm256_cmp_ps(_mm256_add_ps(u, v), one, _CMP_LE_OQ)));
    ok = _mm256_and_ps(ok, _mm256_cmp_ps(t, p.tmin, _CMP_GT_OQ));
    // nearer_by_prim: t < best, or t == best and a lower triangle index
    const __m256i prim = _mm256_set1_epi32(b.prim[k]);
    const __m256 tie = _mm256_and_ps(_mm256_cmp_ps(t, p.t, _CMP_EQ_OQ),
                                     _mm256_castsi256_ps(_mm256_cmpgt_epi32(p.prim, prim)));
    ok = _mm256_and_ps(ok, _mm256_or_ps(_mm256_cmp_ps(t, p.t, _CMP_LT_OQ), tie));
    if (_mm256_testz_ps(ok, ok)) return;
    p.t = _mm256_blendv_ps(p.t, t, ok);
    p.u = _mm256_blendv_ps(p.u, u, ok);
    p.v = _mm256_blendv_ps(p.v, v, ok);
    p.prim = _mm256_castps_si256(_mm256_blendv_ps(_mm256_castsi256_ps(p.prim), _mm256_castsi256_ps(prim), ok));
}

inline __m256 lane_mask(uint32_t bits) {
    const __m256i bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    return _mm256_castsi256_ps(
        _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(int(bits)), bit), bit));
}

// One ray's walk from (child, tris) to the end of that subtree, seeded with lane k's best hit.
template <bool AnyHit>
inline void finish_lane(const Wide8View& w, const Ray* rays, int k, int32_t child, uint32_t tris, Packet8& p) {
    alignas(32) float t[8], u[8], v[8];
    alignas(32) int32_t prim[8];
    _mm256_store_ps(t, p.t); _mm256_store_ps(u, p.u); _mm256_store_ps(v, p.v);
    _mm256_store_si256(reinterpret_cast<__m256i*>(prim), p.prim);
    Wide8Walk<AnyHit, FastIntersector, ProductionMode> walk;
    walk.start(w, rays[k], FastIntersector::RayData{});
    walk.best = Hit{t[k], u[k], v[k], prim[k]};
    walk.child = child;
    walk.tris = tris;
    while (walk.step(w)) {}
    t[k] = walk.best.t; u[k] = walk.best.u; v[k] = walk.best.v; prim[k] = walk.best.prim;
    p.t = _mm256_load_ps(t); p.u = _mm256_load_ps(u); p.v = _mm256_load_ps(v);
    p.prim = _mm256_load_si256(reinterpret_cast<const __m256i*>(prim));
}

// Closest hits of the rays in `lanes` (bits of rays[0..7]; each already in the tree's frame).
// AnyHit (shadow rays): a ray leaves the packet at its first leaf with a hit; which of its hits
// it reports may then differ from the one-ray walk's, whether it hits does not.
template <bool AnyHit>
inline void traverse_wide8_packet(const Wide8View& w, const Ray* rays, uint32_t lanes, Packet8& p) {
    if (w.node_count == 0 || lanes == 0) return;
    uint32_t done = 0;  // any-hit: rays that have their hit
    PacketEntry stack[kWide8Stack];
    int sp = 0;
    int32_t child = 0;
    uint32_t tris = 0;
    uint32_t active = lanes;
    for (;;) {
        if (uint32_t(__builtin_popcount(active)) < uint32_t(kPacketMinRays)) {
            for (uint32_t m = active; m; m &= m - 1) finish_lane<AnyHit>(w, rays, lowest_bit(m), child, tris, p);
        } else if (tris == 0) {
            const Node8& n = w.nodes[child];
            const __m256 act = lane_mask(active);
            const __m256 inf = _mm256_set1_ps(kInf), nan = _mm256_set1_ps(__builtin_nanf(""));
            __m256 tnear[kWide8Width];
            uint32_t entered[kWide8Width];
            float key[kWide8Width];
            int order[kWide8Width];
            int hits = 0;
            for (int k = 0; k < kWide8Width && n.child[k] >= 0; ++k) {
                __m256 lo_t[3], hi_t[3];
                for (int a = 0; a < 3; ++a) {
                    const __m256 t0 = _mm256_mul_ps(_mm256_sub_ps(_mm256_set1_ps(n.lo[a][k]), p.o[a]), p.inv[a]);
                    const __m256 t1 = _mm256_mul_ps(_mm256_sub_ps(_mm256_set1_ps(n.hi[a][k]), p.o[a]), p.inv[a]);
                    lo_t[a] = _mm256_min_ps(t0, t1);
                    hi_t[a] = _mm256_max_ps(t0, t1);
                }
                const __m256 tn = _mm256_max_ps(_mm256_max_ps(lo_t[0], lo_t[1]), _mm256_max_ps(lo_t[2], p.tmin));
                const __m256 tf = _mm256_min_ps(_mm256_min_ps(_mm256_min_ps(hi_t[0], hi_t[1]), hi_t[2]), p.t);
                const __m256 in = _mm256_and_ps(act, _mm256_cmp_ps(tn, tf, _CMP_LE_OQ));
                if (_mm256_testz_ps(in, in)) continue;
                // Rays that missed get NaN, which no later "entry <= best" test passes (an
                // entry of +inf does, as in the one-ray walk, while the best is +inf too).
                tnear[hits] = _mm256_blendv_ps(nan, tn, in);
                entered[hits] = uint32_t(_mm256_movemask_ps(in));
                key[hits] = hmin(_mm256_blendv_ps(inf, tn, in));
                order[hits++] = k;
                if (w.prefetch) prefetch_child(w, n, k);
            }
            if (hits > 0) {
                // Push far-first (sorted by the packet's nearest entry), enter the nearest.
                int idx[kWide8Width];
                for (int i = 0; i < hits; ++i) {
                    int j = i;
                    while (j > 0 && key[idx[j - 1]] < key[i]) { idx[j] = idx[j - 1]; --j; }
                    idx[j] = i;
                }
                for (int i = 0; i + 1 < hits; ++i) {
                    const int h = idx[i];
                    stack[sp++] = PacketEntry{tnear[h], n.child[order[h]], n.leaf_tris[order[h]]};
                }
                const int h = idx[hits - 1];
                child = n.child[order[h]];
                tris = n.leaf_tris[order[h]];
                active = entered[h];
                continue;
            }
        } else {
            const __m256 act = lane_mask(active);
            const TriBlock* b = w.blocks + child;
            for (uint32_t i = 0; i < tris; ++i) intersect_packet_triangle(b[i / kWideWidth], int(i % kWideWidth), p, act);
            if constexpr (AnyHit) {
                done |= active & uint32_t(_mm256_movemask_ps(_mm256_castsi256_ps(
                                     _mm256_cmpgt_epi32(p.prim, _mm256_set1_epi32(-1)))));
                if (done == lanes) return;
            }
        }
        for (;;) {
            if (sp == 0) return;
            --sp;
            active = lanes_le(stack[sp].tnear, p.t) & ~done;
            if (active) break;
        }
        child = stack[sp].child;
        tris = stack[sp].tris;
    }
}

}  // namespace detail
}  // namespace bbh
#endif
