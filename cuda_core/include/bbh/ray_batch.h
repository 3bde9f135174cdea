// Strided views of a batch of rays and of its results, and the per-ray body that the CPU
// driver and the CUDA kernels both run. Strides are in elements, so (N,3) row-major arrays,
// (3,N) Dr.Jit-style arrays and three separate component buffers all fit without copies.
#pragma once
#include "traversal.h"

namespace bbh {

struct StridedFloat {
    const float* data = nullptr;
    int64_t stride = 1;
    BBH_HD float operator[](int64_t i) const { return data[i * stride]; }
};

struct RayBatch {
    StridedFloat ox, oy, oz, dx, dy, dz;
    StridedFloat tmin, tmax;  // data may be null: then the scalar default is used
    float tmin_default = 0.0f, tmax_default = kInf;
    int64_t count = 0;
    // Optional per-ray active mask (nonzero = trace); null: every ray is active. An inactive
    // ray is written as a miss and costs no box or triangle test.
    const uint8_t* active = nullptr;
    // Set by a caller whose columns all have stride 1 (or no data): the CPU batch loop then
    // reads eight rays without checking each column (the Mitsuba plugin's packets: a check of
    // every column on every call).
    bool contiguous = false;
    BBH_HD bool is_active(int64_t i) const { return !active || active[i] != 0; }
    BBH_HD Vec3 origin(int64_t i) const { return {ox[i], oy[i], oz[i]}; }
    BBH_HD Vec3 direction(int64_t i) const { return {dx[i], dy[i], dz[i]}; }
    BBH_HD float t_min(int64_t i) const { return tmin.data ? tmin[i] : tmin_default; }
    BBH_HD float t_max(int64_t i) const { return tmax.data ? tmax[i] : tmax_default; }
};

struct HitBatch {
    float* t = nullptr;
    float* u = nullptr;
    float* v = nullptr;
    int32_t* prim = nullptr;
    uint32_t* box_tests = nullptr;  // optional per-ray counters (null: not written)
    uint32_t* tri_tests = nullptr;

    // The one writer of ray i's result, for every traversal, batch loop and reference: a hit
    // (t already back in the caller's units) when found, else a miss (t = inf, u = v = 0,
    // prim = -1), as selects. Forced inline: it sits in the batch loops' innermost code, and
    // as a call GCC's size heuristics put it out of line there (the 8-wide fast icosahedron
    // measured 4-5 % slower that way on the 2-core AMD EPYC).
    BBH_HD_INLINED void write(int64_t i, bool found, float hit_t, float hit_u, float hit_v, int32_t hit_prim) const {
        t[i] = found ? hit_t : kInf;
        u[i] = found ? hit_u : 0.0f;
        v[i] = found ? hit_v : 0.0f;
        prim[i] = found ? hit_prim : -1;
    }
    BBH_HD_INLINED void write(int64_t i, const Hit& h) const { write(i, h.found(), h.t, h.u, h.v, h.prim); }
    BBH_HD_INLINED void write_miss(int64_t i) const { write(i, false, kInf, 0.0f, 0.0f, -1); }
};

// Totals a batch adds up; 64-bit so that ten million rays do not overflow.
struct CounterTotals {
    uint64_t rays = 0, hits = 0, box_tests = 0, tri_tests = 0;
    BBH_HD CounterTotals& operator+=(const CounterTotals& o) {
        rays += o.rays; hits += o.hits; box_tests += o.box_tests; tri_tests += o.tri_tests;
        return *this;
    }
    BBH_HD void add_ray(bool hit) {
        ++rays;
        hits += hit;
    }
};

// The largest t a hit may have (FLT_MAX): the caps of tmax that keep t finite.
constexpr float kMaxT = 3.40282347e+38f;

// 2^k as a float, for k in [-126, 127] (clamped), built from its bits: exact and cheap.
BBH_HD float pow2f(int k) {
    k = k < -126 ? -126 : (k > 127 ? 127 : k);
    const uint32_t bits = uint32_t(k + 127) << 23;
#if defined(__CUDA_ARCH__)
    return __uint_as_float(bits);
#else
    float f;
    __builtin_memcpy(&f, &bits, sizeof f);
    return f;
#endif
}

// The unbiased binary exponent of a finite x > 0 (subnormals: -127).
BBH_HD int exponent_of(float x) {
#if defined(__CUDA_ARCH__)
    const uint32_t bits = __float_as_uint(x);
#else
    uint32_t bits;
    __builtin_memcpy(&bits, &x, sizeof bits);
#endif
    return int((bits >> 23) & 0xffu) - 127;
}

// Every ray enters the tree's frame here: the origin is scaled like the tree (2^frame_exp)
// and the direction by its own power of two (largest component to [1, 2)), so that
// Moller-Trumbore's products stay in range for any mesh size and any direction length. Both
// maps are exact; t scales by a power of two 2^kt: tmin and tmax are mapped into the frame and
// the hit's t back with t_back = 2^-kt (u, v are unchanged). False for a ray that misses by
// definition (invalid, or its mapped origin overflows). tmax is capped at the largest float
// (kMaxT): a hit's t must come back finite, and t' 2^-kt overflows past it (a direction of
// 1e-39 puts the icosahedron at t = 4e39).
BBH_HD bool ray_to_frame(int32_t frame_exp, Vec3 o, Vec3 d, float tmin, float tmax, Ray& ray, float& t_back) {
    if (!ray_is_valid(o, d, tmin, tmax)) return false;
    tmax = min_f(tmax, kMaxT);
    const float ax = d.x < 0.0f ? -d.x : d.x, ay = d.y < 0.0f ? -d.y : d.y, az = d.z < 0.0f ? -d.z : d.z;
    // o' = o 2^f, d' = d 2^(f - kt): o' + t' d' = (o + t d) 2^f for t' = t 2^kt.
    int kt = frame_exp + exponent_of(max_f(ax, max_f(ay, az)));
    kt = kt < -126 ? -126 : (kt > 126 ? 126 : kt);
    o = o * pow2f(frame_exp);
    d = d * pow2f(frame_exp - kt);
    const float ts = pow2f(kt);
    tmin *= ts;
    tmax *= ts;
    if (!ray_is_valid(o, d, tmin, tmax)) return false;
    ray = make_ray(o, d, tmin, tmax);
    t_back = pow2f(-kt);
    return true;
}

// The fast hit h's t recomputed from its triangle (triangle.h: refined_t), found
// through Hit::slot in the layout traversal T reads.
template <Traversal T>
BBH_HD float refined_closest_t(const BBHView& bvh, const Ray& ray, const Hit& h) {
    if constexpr (T == Traversal::Wide) return refined_hit_t(bvh.wide_blocks, h.slot, ray, h.t);
    else if constexpr (T == Traversal::Wide8) return refined_hit_t(bvh.wide8_blocks, h.slot, ray, h.t);
    else {
        const Vec3* p = bvh.verts + 3 * size_t(h.slot);
        return refined_t(ray, p[0], p[1], p[2], h.t);
    }
}

// One ray in the tree's frame. Fast mode sends a ray whose origin lies outside the region it
// serves (frame.h: FastModeLimits) through the robust tests, and refines the t of its hits
// (closest and any-hit alike, so that an any-hit query's t is never below the closest hit's);
// robust mode's t is its test's own.
template <Traversal T, bool AnyHit, class Isect, class Counter>
BBH_HD Hit trace_in_frame(const BBHView& bvh, const Ray& ray, Counter& counter) {
    if constexpr (!Isect::is_robust) {
        if (!bvh.fast_limits.fast_origin(ray.o)) return trace_ray<T, AnyHit, RobustIntersector>(bvh, ray, counter);
        Hit h = trace_ray<T, AnyHit, Isect>(bvh, ray, counter);
        if (h.found()) h.t = refined_closest_t<T>(bvh, ray, h);
        return h;
    } else {
        return trace_ray<T, AnyHit, Isect>(bvh, ray, counter);
    }
}

template <Traversal T, bool AnyHit, class Isect, class Counter>
BBH_HD Hit trace_one(const BBHView& bvh, Vec3 o, Vec3 d, float tmin, float tmax, Counter& counter) {
    Ray ray;
    float t_back;
    if (!ray_to_frame(bvh.frame_exp, o, d, tmin, tmax, ray, t_back)) return Hit{};
    Hit h = trace_in_frame<T, AnyHit, Isect>(bvh, ray, counter);
    h.t *= t_back;  // exact; a miss keeps kInf
    return h;
}

template <Traversal T, bool AnyHit, class Isect, class Counter>
BBH_HD void trace_batch_item(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, int64_t i,
                             Counter& counter) {
    if (!rays.is_active(i)) {
        out.write_miss(i);
        return;
    }
    out.write(i, trace_one<T, AnyHit, Isect>(bvh, rays.origin(i), rays.direction(i), rays.t_min(i), rays.t_max(i),
                                             counter));
}

}  // namespace bbh
