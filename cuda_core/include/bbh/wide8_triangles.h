// The 8-wide leaves' triangle tests: Moller-Trumbore and the watertight test on eight
// (triangle, ray) pairs in one AVX step, and a leaf's test (test_wide8_leaf) on every target.
#pragma once
#include "wide8_node.h"

namespace bbh {
namespace detail {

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

}  // namespace detail
}  // namespace bbh
