// The 8-wide slab test: one ray against a node's eight child boxes (box_entry8), and the
// steps on eight lanes that the packets' test (one box, eight rays: wide8_packet.h) shares.
#pragma once
#include "wide8_node.h"

namespace bbh {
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
#if BBH_AVX2
    __m256 vo[3], vinv[3], vo_inv[3], vtmin;  // (the AVX test reads only these; vo_inv only if fused, vo only if not)
#else
    float o[3], inv[3], o_inv[3], tmin;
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

// Float offsets into a Node8 of axis a's near and far planes (lo at a * 8, hi 24 floats on) for
// a ray heading towards -axis (down) or +axis.
BBH_HD int near_plane_offset(int a, bool down) { return a * kWide8Width + (down ? 3 * kWide8Width : 0); }
BBH_HD int far_plane_offset(int a, bool down) { return a * kWide8Width + (down ? 0 : 3 * kWide8Width); }

// Conservative (robust mode, box_entry8<true>): the fields its test reads, zero_axes and o;
// fast mode's: fused and, where the ray takes the fused planes, inv and o * inv only.
template <bool Conservative>
BBH_HD Box8Ray make_box8_ray(const Ray& r, float fused_limit) {
    Box8Ray b;
    float o_inv[3];
    for (int a = 0; a < 3; ++a) {
        const bool neg = r.inv[a] < 0.0f;
        b.near_off[a] = near_plane_offset(a, neg);
        b.far_off[a] = far_plane_offset(a, neg);
        o_inv[a] = r.o[a] * r.inv[a];
    }
    b.fused = !Conservative && is_finite(o_inv[0]) && is_finite(o_inv[1]) && is_finite(o_inv[2]) &&
              fused_origin(r.o, fused_limit);
    b.zero_axes = Conservative ? uint32_t(r.d.x == 0.0f) | uint32_t(r.d.y == 0.0f) << 1 | uint32_t(r.d.z == 0.0f) << 2
                               : 0u;
#if BBH_AVX2
    for (int a = 0; a < 3; ++a) {
        b.vinv[a] = _mm256_set1_ps(r.inv[a]);
        if (b.fused) b.vo_inv[a] = _mm256_set1_ps(o_inv[a]);
        else b.vo[a] = _mm256_set1_ps(r.o[a]);
    }
    b.vtmin = _mm256_set1_ps(r.tmin);
#else
    for (int a = 0; a < 3; ++a) { b.o[a] = r.o[a]; b.inv[a] = r.inv[a]; b.o_inv[a] = o_inv[a]; }
    b.tmin = r.tmin;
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

}  // namespace detail
}  // namespace bbh
