// The 8-wide BBH: each node holds its eight children's boxes (structure of arrays: one AVX
// register per box plane), leaves hold triangles in the 4-wide blocks of wide.h, tested two
// blocks (eight triangles) per AVX step. Built by collapsing the binary tree
// (src/wide_builder.cpp).
//
// One source, three targets: compiled with AVX2 (src/isa/isa_avx2.cpp) or AVX-512
// (src/isa/isa_avx512.cpp) it uses those instructions; anywhere else (the default x86-64 build,
// the scalar test build, the CUDA device) it runs the plain loops below, with the very same
// operations in the same order, so every target returns bitwise the same hits and counters.
#pragma once
#include "node.h"
#include "shared_leaf.h"
#include "wide.h"

#if !defined(BBH_NO_SIMD) && !defined(__CUDACC__) && defined(__AVX2__)
#include <immintrin.h>
#define BBH_AVX2 1
#else
#define BBH_AVX2 0
#endif

namespace bbh {

constexpr int kWide8Width = 8;
// Each level pushes at most seven children; wide depth <= binary depth <= kMaxDepth.
constexpr int kWide8Stack = (kWide8Width - 1) * int(kMaxDepth) + 1;

struct alignas(64) Node8 {
    // [axis][child]. An empty slot has lo = +inf and hi = -inf: its near plane is +inf and its
    // far plane -inf whichever the ray's direction, so it misses every ray (even with tmax = inf)
    // and needs no mask.
    float lo[3][kWide8Width];
    float hi[3][kWide8Width];
    int32_t child[kWide8Width];       // inner child: Node8 index; leaf: first TriBlock; empty: -1
    uint32_t leaf_tris[kWide8Width];  // leaf: triangle count; inner or empty: 0
};
static_assert(sizeof(Node8) == 256, "8-wide node is four cache lines");

// Trees of more nodes than this (~128 KB of nodes, several times that in triangles) outgrow
// the L1 and L2 caches under incoherent rays: their traversal prefetches each entered child.
// Smaller ones stay cached, and the prefetches would only cost instructions.
constexpr uint32_t kWide8PrefetchNodes = 512;

// Trees of at most this many nodes are traced as packets whatever the rays (wide8_batch.h).
constexpr uint32_t kPacketTreeNodes = 8;

struct Wide8View {
    const Node8* nodes = nullptr;
    uint32_t node_count = 0;
    const TriBlock* blocks = nullptr;
    bool prefetch = false;
    SharedLeafTable shared{};  // the robust packets' shared-vertex leaves, where the tree has them
    float fused_origin_limit = kInf;  // FastModeLimits': which rays take the fused slab planes
};

BBH_HD Wide8View make_wide8_view(const BBHView& bvh) {
    return Wide8View{bvh.wide8_nodes, bvh.wide8_node_count, bvh.wide8_blocks, bvh.wide8_node_count > kWide8PrefetchNodes,
                     SharedLeafTable{}, bvh.fast_limits.fused_origin_limit};
}

namespace detail {

// Per-ray constants of the 8-wide box test. The near plane of an axis is lo when the ray
// heads towards +axis and hi otherwise, so (near - o) * inv is min(t0, t1) of the two slab
// distances exactly (rounding is monotone) and the per-axis min/max disappear.
//
// Fast mode takes each plane's distance as one fused multiply-subtract, plane * inv - o * inv
// (o * inv per ray), where the ray allows it (fused): every |o_a| within the tree's
// fused_origin_limit (frame.h) and every o * inv finite. That rounds once where (plane - o) *
// inv rounds twice, but o * inv's own rounding, eps |o| |inv|, does not shrink with the
// distance to the box: an origin far from the world's origin (an offset mesh) would get boxes
// culled that it enters. A zero direction component (inv = +-2^126, safe_inverse) makes
// o * inv exact, so such planes come out exactly as before. Other rays, and robust mode (whose
// slab padding is derived for the unfused form), keep (plane - o) * inv.
struct Box8Ray {
    int near_off[3], far_off[3];  // float offsets into the node: a * 8 (+ 24 for hi)
    uint32_t zero_axes;           // robust mode: axes whose direction component is exactly 0
    bool fused;                   // fast mode: planes as fused_slab
    float o[3], inv[3], o_inv[3], tmin;
#if BBH_AVX2
    __m256 vo[3], vinv[3], vo_inv[3], vtmin;
#endif
};

// plane * inv - o_inv, rounded once: the fused slab distance on every target.
BBH_HD float fused_slab(float plane, float inv, float o_inv) {
#if defined(__CUDA_ARCH__)
    return __fmaf_rn(plane, inv, -o_inv);
#else
    return __builtin_fmaf(plane, inv, -o_inv);
#endif
}

// Whether origin o may take the fused planes (fused_limit: Wide8View::fused_origin_limit).
BBH_HD bool fused_origin(Vec3 o, float fused_limit) {
    return max_f(max_f(fabsf(o.x), fabsf(o.y)), fabsf(o.z)) <= fused_limit;
}

BBH_HD Box8Ray make_box8_ray(const Ray& r, float fused_limit) {
    Box8Ray b;
    for (int a = 0; a < 3; ++a) {
        const bool neg = r.inv[a] < 0.0f;
        b.near_off[a] = a * kWide8Width + (neg ? 3 * kWide8Width : 0);
        b.far_off[a] = a * kWide8Width + (neg ? 0 : 3 * kWide8Width);
        b.o[a] = r.o[a];
        b.inv[a] = r.inv[a];
        b.o_inv[a] = r.o[a] * r.inv[a];
    }
    b.fused = is_finite(b.o_inv[0]) && is_finite(b.o_inv[1]) && is_finite(b.o_inv[2]) && fused_origin(r.o, fused_limit);
    b.zero_axes = uint32_t(r.d.x == 0.0f) | uint32_t(r.d.y == 0.0f) << 1 | uint32_t(r.d.z == 0.0f) << 2;
    b.tmin = r.tmin;
#if BBH_AVX2
    for (int a = 0; a < 3; ++a) {
        b.vo[a] = _mm256_set1_ps(b.o[a]);
        b.vinv[a] = _mm256_set1_ps(b.inv[a]);
        b.vo_inv[a] = _mm256_set1_ps(b.o_inv[a]);
    }
    b.vtmin = _mm256_set1_ps(r.tmin);
#endif
    return b;
}

#if BBH_AVX2
// The slab test's steps on eight lanes, shared by the one-ray test (eight children, one ray)
// and the packet's (one child, eight rays: wide8_packet.h), so both round alike.
// A plane's distance: fused (fast mode's fused_slab) or (plane - o) * inv.
BBH_INLINED __m256 slab_fused8(__m256 plane, __m256 inv, __m256 o_inv) { return _mm256_fmsub_ps(plane, inv, o_inv); }
BBH_INLINED __m256 slab_plain8(__m256 plane, __m256 o, __m256 inv) { return _mm256_mul_ps(_mm256_sub_ps(plane, o), inv); }

// box.h's conservative rule for an axis whose direction component is exactly 0: the slab is
// (-inf, inf) where o lies within [lo, hi], and empty (+inf, -inf) elsewhere.
struct Slab8 {
    __m256 enter, exit;
};
BBH_INLINED Slab8 zero_axis_slab8(__m256 o, __m256 lo, __m256 hi) {
    const __m256 inf = _mm256_set1_ps(kInf), ninf = _mm256_set1_ps(-kInf);
    const __m256 inside = _mm256_and_ps(_mm256_cmp_ps(o, lo, _CMP_GE_OQ), _mm256_cmp_ps(o, hi, _CMP_LE_OQ));
    return Slab8{_mm256_blendv_ps(inf, ninf, inside), _mm256_blendv_ps(ninf, inf, inside)};
}

// Entry distance (into tnear) and the lanes that enter, from the three axes' entry and exit
// distances: max of entries and tmin against min of exits and limit, the exit padded by
// kSlabPad in robust mode.
template <bool Conservative>
BBH_INLINED __m256 slab_enter8(const __m256 t0[3], const __m256 t1[3], __m256 tmin, __m256 limit, __m256& tnear) {
    tnear = _mm256_max_ps(_mm256_max_ps(t0[0], t0[1]), _mm256_max_ps(t0[2], tmin));
    __m256 tfar = _mm256_min_ps(_mm256_min_ps(_mm256_min_ps(t1[0], t1[1]), t1[2]), limit);
    if constexpr (Conservative) tfar = _mm256_mul_ps(tfar, _mm256_set1_ps(kSlabPad));
    return _mm256_cmp_ps(tnear, tfar, _CMP_LE_OQ);
}
#endif

// The eight slab tests of a node: entry distances into dist, hit children as a bit mask.
// Conservative (robust mode) is box.h's conservative test: zero direction components exact,
// exit distance padded by kSlabPad.
template <bool Conservative>
BBH_HD_INLINED uint32_t box_entry8(const Node8& n, const Box8Ray& r, float limit, float dist[kWide8Width]) {
    const float* base = &n.lo[0][0];
#if BBH_AVX2
    __m256 t0[3], t1[3];
    if (!Conservative && r.fused) {
        for (int a = 0; a < 3; ++a) {
            t0[a] = slab_fused8(_mm256_load_ps(base + r.near_off[a]), r.vinv[a], r.vo_inv[a]);
            t1[a] = slab_fused8(_mm256_load_ps(base + r.far_off[a]), r.vinv[a], r.vo_inv[a]);
        }
    } else {
        for (int a = 0; a < 3; ++a) {
            t0[a] = slab_plain8(_mm256_load_ps(base + r.near_off[a]), r.vo[a], r.vinv[a]);
            t1[a] = slab_plain8(_mm256_load_ps(base + r.far_off[a]), r.vo[a], r.vinv[a]);
        }
    }
    if constexpr (Conservative) {
        for (uint32_t m = r.zero_axes; m; m &= m - 1) {
            const int a = lowest_bit(m);
            const Slab8 s = zero_axis_slab8(r.vo[a], _mm256_load_ps(n.lo[a]), _mm256_load_ps(n.hi[a]));
            t0[a] = s.enter;
            t1[a] = s.exit;
        }
    }
    __m256 tnear;
    const __m256 in = slab_enter8<Conservative>(t0, t1, r.vtmin, _mm256_set1_ps(limit), tnear);
    _mm256_storeu_ps(dist, tnear);
    return uint32_t(_mm256_movemask_ps(in));
#else
    uint32_t mask = 0;
    for (int k = 0; k < kWide8Width; ++k) {
        float t0[3], t1[3];
        const bool fused = !Conservative && r.fused;
        for (int a = 0; a < 3; ++a) {
            const float near = base[r.near_off[a] + k], far = base[r.far_off[a] + k];
            t0[a] = fused ? fused_slab(near, r.inv[a], r.o_inv[a]) : (near - r.o[a]) * r.inv[a];
            t1[a] = fused ? fused_slab(far, r.inv[a], r.o_inv[a]) : (far - r.o[a]) * r.inv[a];
            if (Conservative && (r.zero_axes >> a & 1)) {
                const bool inside = r.o[a] >= n.lo[a][k] && r.o[a] <= n.hi[a][k];
                t0[a] = inside ? -kInf : kInf;
                t1[a] = inside ? kInf : -kInf;
            }
        }
        const float tnear = max_f(max_f(t0[0], t0[1]), max_f(t0[2], r.tmin));
        float tfar = min_f(min_f(min_f(t1[0], t1[1]), t1[2]), limit);
        if (Conservative) tfar = tfar * kSlabPad;
        dist[k] = tnear;
        mask |= uint32_t(tnear <= tfar) << k;
    }
    return mask;
#endif
}

#if BBH_AVX2
// Lanes whose value is finite (not NaN, not +-inf), as is_finite.
inline __m256 finite_lanes(__m256 x) {
    return _mm256_cmp_ps(_mm256_sub_ps(x, x), _mm256_setzero_ps(), _CMP_EQ_OQ);
}

// Moller-Trumbore's determinant, barycentrics and distance for eight (triangle, ray) pairs:
// eight triangles against one ray (intersect_block_pair_fast), or one triangle against eight
// rays (the packets of wide8_packet.h). The operations and their order are those of
// intersect_moller_trumbore, so each pair rounds exactly as there.
struct MollerTrumbore8 {
    __m256 det, u, v, t;
};

inline MollerTrumbore8 moller_trumbore8(const __m256 p0[3], const __m256 e1[3], const __m256 e2[3],
                                        const __m256 d[3], const __m256 o[3]) {
    auto cross = [](const __m256* a, const __m256* b, __m256* c) {
        c[0] = _mm256_sub_ps(_mm256_mul_ps(a[1], b[2]), _mm256_mul_ps(a[2], b[1]));
        c[1] = _mm256_sub_ps(_mm256_mul_ps(a[2], b[0]), _mm256_mul_ps(a[0], b[2]));
        c[2] = _mm256_sub_ps(_mm256_mul_ps(a[0], b[1]), _mm256_mul_ps(a[1], b[0]));
    };
    auto dot = [](const __m256* a, const __m256* b) {
        return _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(a[0], b[0]), _mm256_mul_ps(a[1], b[1])),
                             _mm256_mul_ps(a[2], b[2]));
    };
    __m256 pv[3], qv[3];
    cross(d, e2, pv);
    const __m256 det = dot(e1, pv);
    const __m256 inv_det = _mm256_div_ps(_mm256_set1_ps(1.0f), det);
    const __m256 tv[3] = {_mm256_sub_ps(o[0], p0[0]), _mm256_sub_ps(o[1], p0[1]), _mm256_sub_ps(o[2], p0[2])};
    const __m256 u = _mm256_mul_ps(dot(tv, pv), inv_det);
    cross(tv, e1, qv);
    return MollerTrumbore8{det, u, _mm256_mul_ps(dot(d, qv), inv_det), _mm256_mul_ps(dot(e2, qv), inv_det)};
}

// Moller-Trumbore on two 4-wide blocks (eight triangles) in one AVX step: the operations of
// intersect_block_fast in the same order, so each triangle rounds exactly as there; ties go to
// the lower triangle index (nearer_by_prim). An any-hit query takes a hit of the first block if
// it has one, as two intersect_block_fast calls would. lanes masks the triangles tested (0x0F:
// b0's only, b1 then being b0 again).
template <bool AnyHit>
BBH_HD int intersect_block_pair_fast(const TriBlock& b0, const TriBlock& b1, const Ray& r, Hit& best, int32_t slot0,
                                     uint32_t lanes = 0xFFu) {
    auto ld = [&](int v, int a) { return _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_load_ps(b0.p[v][a])),
                                                              _mm_load_ps(b1.p[v][a]), 1); };
    __m256 p0[3], e1[3], e2[3];
    for (int a = 0; a < 3; ++a) {
        p0[a] = ld(0, a);
        e1[a] = _mm256_sub_ps(ld(1, a), p0[a]);
        e2[a] = _mm256_sub_ps(ld(2, a), p0[a]);
    }
    const __m256 d[3] = {_mm256_set1_ps(r.d.x), _mm256_set1_ps(r.d.y), _mm256_set1_ps(r.d.z)};
    const __m256 o[3] = {_mm256_set1_ps(r.o.x), _mm256_set1_ps(r.o.y), _mm256_set1_ps(r.o.z)};
    const MollerTrumbore8 m = moller_trumbore8(p0, e1, e2, d, o);
    const __m256 det = m.det, u = m.u, v = m.v, t = m.t;
    const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f);
    __m256 ok = _mm256_cmp_ps(det, zero, _CMP_NEQ_UQ);
    ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_cmp_ps(u, zero, _CMP_GE_OQ), _mm256_cmp_ps(u, one, _CMP_LE_OQ)));
    ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_cmp_ps(v, zero, _CMP_GE_OQ),
                                         _mm256_cmp_ps(_mm256_add_ps(u, v), one, _CMP_LE_OQ)));
    ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_cmp_ps(t, _mm256_set1_ps(r.tmin), _CMP_GT_OQ),
                                         _mm256_cmp_ps(t, _mm256_set1_ps(best.t), _CMP_LE_OQ)));
    uint32_t mask = uint32_t(_mm256_movemask_ps(ok));
    // padding lanes have prim = -1: the sign bit
    mask &= ~(uint32_t(_mm_movemask_ps(_mm_castsi128_ps(_mm_load_si128((const __m128i*)b0.prim)))) |
              uint32_t(_mm_movemask_ps(_mm_castsi128_ps(_mm_load_si128((const __m128i*)b1.prim)))) << 4);
    mask &= lanes;
    if (!mask) return -1;
    if (AnyHit && (mask & 0xFu)) mask &= 0xFu;
    alignas(32) float tt[8], uu[8], vv[8];
    _mm256_store_ps(tt, t); _mm256_store_ps(uu, u); _mm256_store_ps(vv, v);
    int found = -1;
    for (; mask; mask &= mask - 1) {
        const int k = lowest_bit(mask);
        const int32_t prim = k < 4 ? b0.prim[k] : b1.prim[k - 4];
        if (nearer_by_prim(tt[k], prim, best)) {
            best.t = tt[k]; best.u = uu[k]; best.v = vv[k]; best.prim = prim; best.slot = slot0 + k;
            found = k;
        }
    }
    return found;
}

// The float part of the watertight test (triangle.h: intersect_robust) on eight (triangle, ray)
// pairs: eight triangles against one ray (intersect_block_pair_robust), or one triangle against
// eight rays (the robust packets of wide8_packet.h). A, B, C: vertex - origin per axis; Ap, Bp,
// Cp: the same as (kx, ky, kz) of each pair's ray. The operations and their order are those of
// intersect_robust, so each pair's edges, bounds and decisions round exactly as there. miss: the
// decided edges prove a miss (in the sign bit only, all that movemask and blendv read); decided:
// every edge decided and t's products in range (the float answer stands); the others go to
// intersect_robust's double fallback.
struct Watertight8 {
    __m256 e1, e2, det, tscaled, miss, decided;
};

// The steps of watertight8, also run on their own by the robust packets' shared-vertex leaves
// (wide8_packet.h), which shear each vertex and evaluate each edge once for all its triangles.
// Each of them, watertight8 and watertight_in_range is BBH_INLINED: their results are structs
// of AVX registers, passed through memory by a call in the robust tests' innermost loops.
// One vertex as the rays see it: sheared x, y, its coordinate error (intersect_robust's ea)
// and its magnitude |x| + |y| + error (na). Its scaled z (sz * P[kz]) only enters t, after the
// edges: computed there, it keeps the edges' registers free.
struct WatertightVertex8 {
    __m256 x, y, err, mag;
};

// P: vertex - origin per axis (unpermuted); Pp: the same as (kx, ky, kz) of each pair's ray.
BBH_INLINED WatertightVertex8 watertight_vertex8(const __m256 P[3], const __m256 Pp[3],
                                                                         __m256 sx, __m256 sy) {
    const __m256 sign = _mm256_set1_ps(-0.0f);
    auto vabs = [&](__m256 x) { return _mm256_andnot_ps(sign, x); };
    WatertightVertex8 v;
    v.x = _mm256_sub_ps(Pp[0], _mm256_mul_ps(sx, Pp[2]));
    v.y = _mm256_sub_ps(Pp[1], _mm256_mul_ps(sy, Pp[2]));
    v.err = _mm256_mul_ps(_mm256_set1_ps(detail::kCoordErr),
                          _mm256_add_ps(_mm256_add_ps(vabs(P[0]), vabs(P[1])), vabs(P[2])));
    v.mag = _mm256_add_ps(_mm256_add_ps(vabs(v.x), vabs(v.y)), v.err);
    return v;
}

// The edge function from -> to (to.x from.y - to.y from.x) and whether its sign is decided
// (|e| above its error bound). The bound is symmetric in the two vertices, and the edge run the
// other way is the exact negation, so a shared edge is decided alike by both its triangles.
struct WatertightEdge8 {
    __m256 value, decided;
};

BBH_INLINED WatertightEdge8 watertight_edge8(const WatertightVertex8& from,
                                                                     const WatertightVertex8& to) {
    const __m256 sign = _mm256_set1_ps(-0.0f);
    auto vabs = [&](__m256 x) { return _mm256_andnot_ps(sign, x); };
    const __m256 pl = _mm256_mul_ps(to.x, from.y), pr = _mm256_mul_ps(to.y, from.x);
    const __m256 e = _mm256_sub_ps(pl, pr);
    const __m256 bound = _mm256_add_ps(
        _mm256_add_ps(_mm256_mul_ps(_mm256_set1_ps(detail::kProductErr), _mm256_add_ps(vabs(pl), vabs(pr))),
                      _mm256_add_ps(_mm256_mul_ps(from.mag, to.err), _mm256_mul_ps(to.mag, from.err))),
        _mm256_set1_ps(detail::kEdgeFloor));
    return WatertightEdge8{e, _mm256_cmp_ps(vabs(e), bound, _CMP_GT_OQ)};
}

// A decided edge's sign, in the sign bit only: a decided edge is neither zero nor NaN, so its
// sign bit says whether it is negative.
BBH_INLINED __m256 surely_positive(const WatertightEdge8& e) {
    return _mm256_andnot_ps(e.value, e.decided);
}
BBH_INLINED __m256 surely_negative(const WatertightEdge8& e) {
    return _mm256_and_ps(e.decided, e.value);
}

// A triangle from its edges e0 = (b, c), e1 = (c, a), e2 = (a, b), their decided masks s0..s2,
// the proven-miss mask (one edge surely positive, one surely negative) and its vertices' scaled
// z (za, zb, zc).
BBH_INLINED Watertight8 watertight_triangle8(__m256 e0, __m256 e1, __m256 e2, __m256 s0,
                                                                     __m256 s1, __m256 s2, __m256 miss, __m256 za,
                                                                     __m256 zb, __m256 zc) {
    const __m256 sign = _mm256_set1_ps(-0.0f);
    auto vabs = [&](__m256 x) { return _mm256_andnot_ps(sign, x); };
    const __m256 det = _mm256_add_ps(_mm256_add_ps(e0, e1), e2);
    const __m256 ta = _mm256_mul_ps(e0, za), tb = _mm256_mul_ps(e1, zb), tc = _mm256_mul_ps(e2, zc);
    const __m256 tscaled = _mm256_add_ps(_mm256_add_ps(ta, tb), tc);
    const __m256 decided = _mm256_and_ps(
        _mm256_and_ps(_mm256_and_ps(s0, s1), _mm256_and_ps(s2, finite_lanes(tscaled))),
        _mm256_and_ps(finite_lanes(det), _mm256_cmp_ps(_mm256_add_ps(_mm256_add_ps(vabs(ta), vabs(tb)), vabs(tc)),
                                                       _mm256_set1_ps(detail::kEdgeFloor), _CMP_GT_OQ)));
    return Watertight8{e1, e2, det, tscaled, miss, decided};
}

BBH_INLINED Watertight8 watertight8(const __m256 A[3], const __m256 B[3], const __m256 C[3],
                                                              const __m256 Ap[3], const __m256 Bp[3],
                                                              const __m256 Cp[3], __m256 sx, __m256 sy, __m256 sz) {
    const WatertightVertex8 a = watertight_vertex8(A, Ap, sx, sy), b = watertight_vertex8(B, Bp, sx, sy),
                            c = watertight_vertex8(C, Cp, sx, sy);
    const WatertightEdge8 e0 = watertight_edge8(b, c), e1 = watertight_edge8(c, a), e2 = watertight_edge8(a, b);
    const __m256 pos = _mm256_or_ps(_mm256_or_ps(surely_positive(e0), surely_positive(e1)), surely_positive(e2));
    const __m256 neg = _mm256_or_ps(_mm256_or_ps(surely_negative(e0), surely_negative(e1)), surely_negative(e2));
    return watertight_triangle8(e0.value, e1.value, e2.value, e0.decided, e1.decided, e2.decided,
                                _mm256_and_ps(pos, neg), _mm256_mul_ps(sz, Ap[2]), _mm256_mul_ps(sz, Bp[2]),
                                _mm256_mul_ps(sz, Cp[2]));
}

// intersect_robust's range test of a decided pair, tmin < t < tmax in scaled form.
BBH_INLINED __m256 watertight_in_range(const Watertight8& f, __m256 tmin, __m256 tmax) {
    const __m256 tmin_det = _mm256_mul_ps(tmin, f.det), tmax_det = _mm256_mul_ps(tmax, f.det);
    const __m256 in_neg =
        _mm256_and_ps(_mm256_cmp_ps(f.tscaled, tmin_det, _CMP_LT_OQ), _mm256_cmp_ps(f.tscaled, tmax_det, _CMP_GT_OQ));
    const __m256 in_pos =
        _mm256_and_ps(_mm256_cmp_ps(f.tscaled, tmin_det, _CMP_GT_OQ), _mm256_cmp_ps(f.tscaled, tmax_det, _CMP_LT_OQ));
    return _mm256_blendv_ps(in_pos, in_neg, _mm256_cmp_ps(f.det, _mm256_setzero_ps(), _CMP_LT_OQ));
}

// The watertight test (triangle.h: intersect_robust) on up to eight triangles at once: b1
// null tests b0's four only. The float part (shear, edge functions, their error bounds, the
// decided/undecided split) runs in SIMD with the operations of intersect_robust in the same
// order. Lanes that the float part cannot decide are handed to intersect_robust itself (its
// double fallback). The lanes that pass against the incoming best.t are then accepted in lane
// order against the running best.t, exactly as intersect_block_robust<Ties::LowerPrim>'s loop does (ties
// at equal t to the lower triangle index: tie_limit, nearer_by_prim), so hits are bitwise
// those of the scalar path and do not depend on the visiting order. AnyHit stops after the
// first block with a hit.
template <bool AnyHit>
BBH_HD int intersect_block_pair_robust(const TriBlock& b0, const TriBlock* b1, const WatertightRay<float>& w,
                                       Hit& best, int32_t slot0) {
    const TriBlock& hi_block = b1 ? *b1 : b0;
    auto ld = [&](int v, int a) {
        return _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_load_ps(b0.p[v][a])), _mm_load_ps(hi_block.p[v][a]), 1);
    };
    const __m256 o[3] = {_mm256_set1_ps(w.o.x), _mm256_set1_ps(w.o.y), _mm256_set1_ps(w.o.z)};
    __m256 A[3], B[3], C[3];  // vertex - origin, per axis (unpermuted)
    for (int a = 0; a < 3; ++a) {
        A[a] = _mm256_sub_ps(ld(0, a), o[a]);
        B[a] = _mm256_sub_ps(ld(1, a), o[a]);
        C[a] = _mm256_sub_ps(ld(2, a), o[a]);
    }
    const __m256 Ap[3] = {A[w.kx], A[w.ky], A[w.kz]}, Bp[3] = {B[w.kx], B[w.ky], B[w.kz]},
                 Cp[3] = {C[w.kx], C[w.ky], C[w.kz]};
    const Watertight8 f = watertight8(A, B, C, Ap, Bp, Cp, _mm256_set1_ps(w.sx), _mm256_set1_ps(w.sy),
                                      _mm256_set1_ps(w.sz));
    // Range check against the incoming best.t (a lane that fails it fails any nearer limit).
    const __m256 in_range = watertight_in_range(f, _mm256_set1_ps(w.tmin), _mm256_set1_ps(tie_limit(best.t)));
    uint32_t lanes = ~(uint32_t(_mm_movemask_ps(_mm_castsi128_ps(_mm_load_si128((const __m128i*)b0.prim)))) |
                       uint32_t(_mm_movemask_ps(_mm_castsi128_ps(_mm_load_si128((const __m128i*)hi_block.prim)))) << 4);
    lanes &= b1 ? 0xFFu : 0xFu;
    const uint32_t miss = uint32_t(_mm256_movemask_ps(f.miss));
    const uint32_t dec = uint32_t(_mm256_movemask_ps(f.decided));
    const uint32_t dec_hit = dec & uint32_t(_mm256_movemask_ps(in_range));
    uint32_t todo = lanes & ~miss & (dec_hit | ~dec);
    if (!todo) return -1;
    alignas(32) float det_a[8], ts_a[8], e1_a[8], e2_a[8];
    _mm256_store_ps(det_a, f.det); _mm256_store_ps(ts_a, f.tscaled); _mm256_store_ps(e1_a, f.e1);
    _mm256_store_ps(e2_a, f.e2);
    int found = -1;
    for (; todo; todo &= todo - 1) {
        const int k = lowest_bit(todo);
        if (AnyHit && k >= 4 && found >= 0 && found < 4) return found;  // block 0 hit: its caller stops
        const TriBlock& blk = k < 4 ? b0 : hi_block;
        const int j = k & 3;
        float t, u, v;
        const float tmax = tie_limit(best.t);
        if (dec >> k & 1) {
            const float d = det_a[k], ts = ts_a[k];
            if (d < 0 ? !(ts < w.tmin * d && ts > tmax * d) : !(ts > w.tmin * d && ts < tmax * d)) continue;
            const float inv_det = 1.0f / d;
            t = ts * inv_det; u = e1_a[k] * inv_det; v = e2_a[k] * inv_det;
        } else {
            const Vec3 q0{blk.p[0][0][j], blk.p[0][1][j], blk.p[0][2][j]};
            const Vec3 q1{blk.p[1][0][j], blk.p[1][1][j], blk.p[1][2][j]};
            const Vec3 q2{blk.p[2][0][j], blk.p[2][1][j], blk.p[2][2][j]};
            if (!intersect_robust(w, q0, q1, q2, tmax, t, u, v)) continue;
        }
        if (!nearer_by_prim(t, blk.prim[j], best)) continue;
        best.t = t; best.u = u; best.v = v; best.prim = blk.prim[j]; best.slot = slot0 + k;
        found = k;
    }
    return found;
}
#endif

#if BBH_AVX2
// Fetches child k of node n (its node, or its first triangle blocks: four cache lines).
inline void prefetch_child(const Wide8View& w, const Node8& n, int k) {
    const char* p = n.leaf_tris[k] ? reinterpret_cast<const char*>(w.blocks + n.child[k])
                                   : reinterpret_cast<const char*>(w.nodes + n.child[k]);
    _mm_prefetch(p, _MM_HINT_T0);
    _mm_prefetch(p + 64, _MM_HINT_T0);
    _mm_prefetch(p + 128, _MM_HINT_T0);
    _mm_prefetch(p + 192, _MM_HINT_T0);
}
#endif

template <bool AnyHit, class Isect, class Counter>
BBH_HD bool test_wide8_leaf(const Wide8View& w, int32_t first_block, uint32_t tris, const Ray& ray,
                            const typename Isect::RayData& rd, Hit& best, Counter& counter) {
    if constexpr (Counter::enabled)
        for (uint32_t k = 0; k < tris; ++k) counter.record_triangle_test();
    const uint32_t blocks = (tris + kWideWidth - 1) / kWideWidth;
    const TriBlock* b = w.blocks + first_block;
    // Hit::slot of lane k of block i (k >= 4: of block i + 1, which follows it) is slot0(i) + k.
    auto slot0 = [first_block](uint32_t i) { return int32_t(kWideWidth * (uint32_t(first_block) + i)); };
    uint32_t i = 0;
#if BBH_AVX2
    if constexpr (!Isect::is_robust) {
        if (blocks <= 2) {  // every leaf of up to eight triangles: one AVX step, no branch on its size
            const bool two = blocks == 2;
            return intersect_block_pair_fast<AnyHit>(b[0], b[two ? 1 : 0], ray, best, slot0(0), two ? 0xFFu : 0x0Fu) >= 0 &&
                   AnyHit;
        }
        for (; i + 1 < blocks; i += 2)
            if (intersect_block_pair_fast<AnyHit>(b[i], b[i + 1], ray, best, slot0(i)) >= 0 && AnyHit) return true;
    } else {
        for (; i < blocks; i += 2)
            if (intersect_block_pair_robust<AnyHit>(b[i], i + 1 < blocks ? &b[i + 1] : nullptr, rd, best, slot0(i)) >= 0 &&
                AnyHit)
                return true;
    }
#endif
    for (; i < blocks; ++i) {
        int found;
        if constexpr (Isect::is_robust) found = intersect_block_robust<Ties::LowerPrim>(b[i], rd, best, slot0(i));
        else found = intersect_block_fast<Ties::LowerPrim>(b[i], ray, best, slot0(i));
        if (AnyHit && found >= 0) return true;
    }
    return false;
}

// Three or more hit children are pushed far-first by one sort of integer keys: the entry
// distance's bits made monotone as a signed integer, the low three bits replaced by the slot.
// Keys are distinct, so their order is one order on every target; near-equal distances (within
// eight units in the last place) fall back to slot order, which only changes the visiting order,
// not the hit (ties go by triangle index, nearer_by_prim). Misses get a key below any hit's.
BBH_HD int32_t far_first_key(float dist, int slot) {
#if defined(__CUDA_ARCH__)
    int32_t bits = __float_as_int(dist);
#else
    int32_t bits;
    __builtin_memcpy(&bits, &dist, sizeof bits);
#endif
    bits ^= int32_t(uint32_t(bits >> 31) >> 1);  // negative floats: flip the magnitude bits
    return (bits & ~7) | slot;
}

#if BBH_AVX2
// One layer of a sorting network: each lane meets its partner lane; the lower lane of each
// pair (a bit of KeepMax) keeps the larger key.
template <int KeepMax>
inline __m256i sort_layer(__m256i key, __m256i partner) {
    return _mm256_blend_epi32(_mm256_min_epi32(key, partner), _mm256_max_epi32(key, partner), KeepMax);
}

// The slots of a node's hit children (mask) sorted by far_first_key, largest first, in lanes
// 0..popcount(mask)-1: the 19-comparator sorting network for eight keys, six layers of a
// shuffle, a min, a max and a blend each, branch-free (the branches of an insertion sort
// mispredict on incoherent rays).
inline __m256i sort_slots_far_first(__m256 dist, uint32_t mask) {
    const __m256i slot = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    __m256i bits = _mm256_castps_si256(dist);
    bits = _mm256_xor_si256(bits, _mm256_srli_epi32(_mm256_srai_epi32(bits, 31), 1));
    const __m256i hit_key = _mm256_or_si256(_mm256_andnot_si256(_mm256_set1_epi32(7), bits), slot);
    const __m256i hit = _mm256_cmpgt_epi32(
        _mm256_and_si256(_mm256_set1_epi32(int32_t(mask)), _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128)),
        _mm256_setzero_si256());
    __m256i key = _mm256_blendv_epi8(_mm256_or_si256(_mm256_set1_epi32(INT32_MIN), slot), hit_key, hit);
    key = sort_layer<0x33>(key, _mm256_shuffle_epi32(key, _MM_SHUFFLE(1, 0, 3, 2)));  // (0,2)(1,3)(4,6)(5,7)
    key = sort_layer<0x0F>(key, _mm256_permute2x128_si256(key, key, 1));             // (0,4)(1,5)(2,6)(3,7)
    key = sort_layer<0x55>(key, _mm256_shuffle_epi32(key, _MM_SHUFFLE(2, 3, 0, 1)));  // (0,1)(2,3)(4,5)(6,7)
    key = sort_layer<0x0C>(key, _mm256_permutevar8x32_epi32(key, _mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7)));
    key = sort_layer<0x0A>(key, _mm256_permutevar8x32_epi32(key, _mm256_setr_epi32(0, 4, 2, 6, 1, 5, 3, 7)));
    key = sort_layer<0x2A>(key, _mm256_permutevar8x32_epi32(key, _mm256_setr_epi32(0, 2, 1, 4, 3, 6, 5, 7)));
    return _mm256_and_si256(key, _mm256_set1_epi32(7));
}
#endif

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
    Ray ray;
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

    // Starts at the root; best.t is the ray's tmax. False when there is nothing to walk.
    BBH_HD bool start(const Wide8View& w, const Ray& r, const typename Isect::RayData& data) {
        ray = r;
        rd = data;
        best = Hit{};
        best.t = r.tmax;
        counter = Counter{};
        br = make_box8_ray(r, w.fused_origin_limit);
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
        } else if (test_wide8_leaf<AnyHit, Isect>(w, child, tris, ray, rd, best, counter)) {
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
        if constexpr (AnyHit) {
            for (uint32_t m = rest; m; m &= m - 1) push(n, lowest_bit(m), dist);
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
        // Three or more: push all far-first, enter the last pushed (nearest).
#if BBH_AVX2
        const __m256 vdist = _mm256_load_ps(dist);
        const __m256i slots = sort_slots_far_first(vdist, hit_mask);
        auto lanes = [](const void* p) { return _mm256_load_si256(reinterpret_cast<const __m256i*>(p)); };
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(stack_child + sp), _mm256_permutevar8x32_epi32(lanes(n.child), slots));
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(stack_tris + sp),
                            _mm256_permutevar8x32_epi32(lanes(n.leaf_tris), slots));
        _mm256_storeu_ps(stack_t + sp, _mm256_permutevar8x32_ps(vdist, slots));
        sp += __builtin_popcount(hit_mask);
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
#endif
        --sp;
        child = stack_child[sp];
        tris = stack_tris[sp];
        return true;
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
