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
};

// Totals a batch adds up; 64-bit so that ten million rays do not overflow.
struct CounterTotals {
    uint64_t rays = 0, hits = 0, box_tests = 0, tri_tests = 0;
    BBH_HD CounterTotals& operator+=(const CounterTotals& o) {
        rays += o.rays; hits += o.hits; box_tests += o.box_tests; tri_tests += o.tri_tests;
        return *this;
    }
};

template <Traversal T, bool AnyHit, class Isect, class Counter>
BBH_HD Hit trace_one(const BBHView& bvh, Vec3 o, Vec3 d, float tmin, float tmax, Counter& counter) {
    if (!ray_is_valid(o, d, tmin, tmax)) return Hit{};
    return trace_ray<T, AnyHit, Isect>(bvh, make_ray(o, d, tmin, tmax), counter);
}

template <Traversal T, bool AnyHit, class Isect, class Counter>
BBH_HD void trace_batch_item(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, int64_t i,
                             Counter& counter) {
    if (!rays.is_active(i)) {
        out.t[i] = kInf; out.u[i] = 0.0f; out.v[i] = 0.0f; out.prim[i] = -1;
        return;
    }
    const Hit h = trace_one<T, AnyHit, Isect>(bvh, rays.origin(i), rays.direction(i), rays.t_min(i),
                                              rays.t_max(i), counter);
    out.t[i] = h.found() ? h.t : kInf;
    out.u[i] = h.u;
    out.v[i] = h.v;
    out.prim[i] = h.prim;
}

}  // namespace bbh
