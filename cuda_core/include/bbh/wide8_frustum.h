// Closest-hit and any-hit traversal of the 8-wide tree for a coherent packet in fast mode: one
// slab test of a node's eight children against the whole packet, as one ray's test costs
// (AVX2 and AVX-512 builds, host code only).
//
// The packet traversal (wide8_packet.h) tests each child box against each ray: eight times
// the one-ray walk's box work per node, which pays only while all eight rays visit the node.
// A coherent packet (coherent_packets: one octant, directions in a narrow cone, nearby origins;
// camera rays of a pixel, shadow rays of a pixel toward one light) visits nearly the same nodes
// with every ray. Here a node's children are tested against the packet's interval ray (per
// axis the range of its origins and of its inverse directions): a lower bound of every ray's
// entry distance and an upper bound of every ray's exit distance, widened by a margin that
// covers each ray's rounding, so that a box one of the rays enters is entered. A leaf is then
// tested per ray with that ray's own exact slab test of the leaf's box (the packet's, hence
// the one-ray walk's), and only rays that pass test its triangles.
//
// Used on trees that outgrow the caches (Wide8View::prefetch), where it measured faster than the
// packet traversal (python -m bbh.comparisons.packet_benchmark: the bunny's pixel samples and
// shadow rays); on cached trees (Suzanne, the icosahedron) the packet traversal was.
//
// Hits are bitwise the one-ray walk's: every box holds its children's boxes (stored boxes are
// nested, builder.h: stored_box), so a ray that passes a leaf's exact test passes each
// ancestor's exact test with the same limit (rounding is monotone in the plane), and the order
// in which leaves are visited does not change the hit (ties go by triangle index,
// nearer_by_prim), as for the packet traversal.
#pragma once
#include "wide8_order.h"
#include "wide8_packet.h"

#if BBH_AVX2
namespace bbh {
namespace detail {

// The interval ray of a packet: per axis the lanes' origin range and inverse-direction range
// (one sign), the near and far plane offsets into a node (as Box8Ray), and the margin.
struct FrustumRay {
    int near_off[3], far_off[3];
    __m256 o_near[3], o_far[3];  // the origin bound that minimises the entry (maximises the exit)
    __m256 inv_lo[3], inv_hi[3];
    __m256 abs_margin[3];        // |o| |inv| at most, times kFrustumSlack: o * inv's rounding
    float tmin;                  // the smallest tmin of the lanes
};

// Relative widening of the interval bounds: each lane's fused plane distance rounds o * inv
// and the result once (2^-24 each), the interval's bounds round the difference and the product
// once each; 2^-20 covers their sum with room to spare.
constexpr float kFrustumSlack = 1.0f / (1 << 20);

// Largest |inv| of a packet that takes the interval test: smaller direction components
// (axis-parallel rays, inv up to 2^126) would make |o| |inv| overflow the margin.
constexpr float kFrustumMaxInv = float(1ull << 40);

// Whether the rays in `lanes` take the interval test, and their FrustumRay: one octant, fused
// planes for every lane (fused: Box8Ray::fused per lane), no huge inverse.
inline bool make_frustum_ray(const Packet8& p, uint32_t lanes, __m256 fused, FrustumRay& f) {
    if ((uint32_t(_mm256_movemask_ps(fused)) & lanes) != lanes) return false;
    const __m256 use = lane_mask(lanes);
    const __m256 inf = _mm256_set1_ps(kInf), ninf = _mm256_set1_ps(-kInf);
    for (int a = 0; a < 3; ++a) {
        const uint32_t neg = uint32_t(_mm256_movemask_ps(p.inv[a])) & lanes;
        if (neg != 0 && neg != lanes) return false;
        const bool down = neg != 0;  // the rays head towards -axis: near plane hi
        f.near_off[a] = near_plane_offset(a, down);
        f.far_off[a] = far_plane_offset(a, down);
        const float o_lo = hmin(_mm256_blendv_ps(inf, p.o[a], use)), o_hi = hmax(_mm256_blendv_ps(ninf, p.o[a], use));
        const float i_lo = hmin(_mm256_blendv_ps(inf, p.inv[a], use)), i_hi = hmax(_mm256_blendv_ps(ninf, p.inv[a], use));
        const float big_inv = max_f(fabsf(i_lo), fabsf(i_hi));
        if (!(big_inv <= kFrustumMaxInv)) return false;
        // Entry (near plane P): up, t = (P - o) inv is least at the largest o; down (inv < 0),
        // at the smallest. Exit (far plane Q): the other way round.
        f.o_near[a] = _mm256_set1_ps(down ? o_lo : o_hi);
        f.o_far[a] = _mm256_set1_ps(down ? o_hi : o_lo);
        f.inv_lo[a] = _mm256_set1_ps(i_lo);
        f.inv_hi[a] = _mm256_set1_ps(i_hi);
        f.abs_margin[a] = _mm256_set1_ps(max_f(fabsf(o_lo), fabsf(o_hi)) * big_inv * kFrustumSlack);
    }
    f.tmin = hmin(_mm256_blendv_ps(inf, p.tmin, use));
    return true;
}

// The children of node n that some ray of the packet may enter before `limit` (the largest
// best t of its rays), as a bit mask, and a lower bound of their entry distances (dist).
BBH_INLINED uint32_t frustum_entry8(const Node8& n, const FrustumRay& f, float limit, __m256& dist) {
    const float* base = &n.lo[0][0];
    const __m256 sign = _mm256_set1_ps(-0.0f), slack = _mm256_set1_ps(kFrustumSlack);
    __m256 near = _mm256_set1_ps(f.tmin), far = _mm256_set1_ps(limit);
    for (int a = 0; a < 3; ++a) {
        const __m256 x = _mm256_sub_ps(_mm256_load_ps(base + f.near_off[a]), f.o_near[a]);
        const __m256 y = _mm256_sub_ps(_mm256_load_ps(base + f.far_off[a]), f.o_far[a]);
        const __m256 t0 = _mm256_min_ps(_mm256_mul_ps(x, f.inv_lo[a]), _mm256_mul_ps(x, f.inv_hi[a]));
        const __m256 t1 = _mm256_max_ps(_mm256_mul_ps(y, f.inv_lo[a]), _mm256_mul_ps(y, f.inv_hi[a]));
        // widened: t0 - (|t0| slack + margin), t1 + (|t1| slack + margin)
        near = _mm256_max_ps(near, _mm256_sub_ps(t0, _mm256_fmadd_ps(_mm256_andnot_ps(sign, t0), slack, f.abs_margin[a])));
        far = _mm256_min_ps(far, _mm256_add_ps(t1, _mm256_fmadd_ps(_mm256_andnot_ps(sign, t1), slack, f.abs_margin[a])));
    }
    dist = near;
    // empty slots (child -1) masked off: their infinite planes make NaN, which min/max drop
    const __m256i filled = _mm256_cmpgt_epi32(_mm256_load_si256(reinterpret_cast<const __m256i*>(n.child)),
                                              _mm256_set1_epi32(-1));
    return uint32_t(_mm256_movemask_ps(_mm256_and_ps(_mm256_cmp_ps(near, far, _CMP_LE_OQ), _mm256_castsi256_ps(filled))));
}

// The lanes of the packet that enter child k of node n by their own exact test (the one-ray
// walk's fused slab planes: every lane of a frustum packet takes them) before their best t.
BBH_INLINED uint32_t exact_child_lanes(const Node8& n, int k, const Packet8& p, const __m256 o_inv[3]) {
    __m256 lo_t[3], hi_t[3];
    for (int a = 0; a < 3; ++a) {
        const __m256 t0 = slab_fused8(_mm256_set1_ps(n.lo[a][k]), p.inv[a], o_inv[a]);
        const __m256 t1 = slab_fused8(_mm256_set1_ps(n.hi[a][k]), p.inv[a], o_inv[a]);
        lo_t[a] = _mm256_min_ps(t0, t1);
        hi_t[a] = _mm256_max_ps(t0, t1);
    }
    __m256 tn;
    return uint32_t(_mm256_movemask_ps(slab_enter8<false>(lo_t, hi_t, p.tmin, p.t, tn)));
}

// A leaf entered by at most this many of the packet's rays is tested ray by ray (one ray
// against eight triangles per AVX step), by more of them triangle by triangle (one triangle
// against eight rays): the one-triangle step costs about as much as the one-ray step, so it
// pays once most lanes take part.
constexpr int kFrustumLeafRays = 5;

struct FrustumEntry {
    float tnear;     // a lower bound of the rays' entry distances
    int32_t parent;  // the node whose child this is, and its slot: a leaf's exact tests
    int32_t slot;
};

// Hits of the rays in `lanes` (a coherent packet that make_frustum_ray accepted as f).
// o_inv: o * inv per lane (the fused planes). AnyHit: a ray is done at its first hit, as in
// the packet traversal.
template <bool AnyHit>
inline void traverse_wide8_frustum(const Wide8View& w, const PacketRays& rays, uint32_t lanes, const FrustumRay& f,
                                   const __m256 o_inv[3], Packet8& p) {
    if (w.node_count == 0 || lanes == 0) return;
    const __m256 ninf = _mm256_set1_ps(-kInf);
    auto largest_best = [&](uint32_t live) { return hmax(_mm256_blendv_ps(ninf, p.t, lane_mask(live))); };
    uint32_t done = 0;
    FrustumEntry stack[kWide8Stack + kWide8Width];
    int sp = 0;
    int32_t node = 0;  // the current inner node; -1 while at a leaf
    FrustumEntry leaf{0.0f, -1, -1};
    // Moves to child k of node n (index parent): a popped entry, or at once the nearest hit
    // child, which the pop would take straight back (its bound lies below the largest best t it
    // was tested against, and no leaf has moved a best t since), without the round trip through
    // the stack.
    auto enter = [&](const Node8& n, int32_t parent, int k, float tnear) {
        if (n.leaf_tris[k]) {
            node = -1;
            leaf = FrustumEntry{tnear, parent, k};
        } else {
            node = n.child[k];
        }
    };
    for (;;) {
        if (node >= 0) {
            const Node8& n = w.nodes[node];
            __m256 dist;
            const uint32_t hit = frustum_entry8(n, f, largest_best(lanes & ~done), dist);
            if (hit) {
                if (w.prefetch)
                    for (uint32_t m = hit; m; m &= m - 1) prefetch_child(w, n, lowest_bit(m));
                alignas(32) float d[kWide8Width];
                _mm256_store_ps(d, dist);
                const int k0 = lowest_bit(hit);
                const uint32_t rest = hit & (hit - 1);
                if (rest == 0) {  // one child (most nodes) or two: no sort
                    enter(n, node, k0, d[k0]);
                } else if ((rest & (rest - 1)) == 0) {
                    const int k1 = lowest_bit(rest);
                    const bool first = d[k0] <= d[k1];  // the nearer entered, the farther pushed
                    stack[sp++] = FrustumEntry{d[first ? k1 : k0], node, first ? k1 : k0};
                    enter(n, node, first ? k0 : k1, d[first ? k0 : k1]);
                } else {
                    alignas(32) int32_t order[kWide8Width];
                    _mm256_store_si256(reinterpret_cast<__m256i*>(order), sort_slots_far_first(dist, hit));
                    const int count = __builtin_popcount(hit);
                    for (int i = 0; i + 1 < count; ++i) stack[sp++] = FrustumEntry{d[order[i]], node, order[i]};
                    const int k = nearest_slot(dist, hit);  // order[count - 1], without waiting for the sort
                    enter(n, node, k, d[k]);
                }
                continue;
            }
        } else {
            const Node8& n = w.nodes[leaf.parent];
            const uint32_t in = exact_child_lanes(n, leaf.slot, p, o_inv) & lanes & ~done;
            if (in) {
                const int32_t first = n.child[leaf.slot];
                const uint32_t tris = n.leaf_tris[leaf.slot];
                if (__builtin_popcount(in) <= kFrustumLeafRays) {
                    // a few rays: each its own leaf test (eight triangles in one AVX step)
                    HitLanes h;
                    h.store(p);
                    for (uint32_t m = in; m; m &= m - 1) {
                        const int k = lowest_bit(m);
                        Hit best = h.hit(k);
                        ProductionMode c;
                        const bool any = test_wide8_leaf<AnyHit, FastIntersector>(w, first, tris, rays[k], FastIntersector::RayData{}, best, c);
                        if (hit_changed(h.hit(k), best)) set_lane(p, k, best);
                        if (AnyHit && any) done |= 1u << k;
                    }
                } else {
                    const __m256 act = lane_mask(in);
                    const TriBlock* b = w.blocks + first;
                    for (uint32_t i = 0; i < tris; ++i) {
                        intersect_packet_triangle(b[i / kWideWidth], int(i % kWideWidth),
                                                  int32_t(uint32_t(first) * kWideWidth + i), p, act);
                        if (AnyHit && (hit_lanes(p) & in) == in) break;  // the leaf's other triangles can't matter
                    }
                    if constexpr (AnyHit) done |= in & hit_lanes(p);
                }
                if (AnyHit && done == lanes) return;
            }
        }
        // The next entry some ray may still enter before its best hit.
        for (;;) {
            if (sp == 0) return;
            --sp;
            if (lanes_le(_mm256_set1_ps(stack[sp].tnear), p.t) & lanes & ~done) break;
        }
        const FrustumEntry& e = stack[sp];
        enter(w.nodes[e.parent], e.parent, e.slot, e.tnear);
    }
}

}  // namespace detail
}  // namespace bbh
#endif
