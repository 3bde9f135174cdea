// References for tests and error measurement: every ray against every triangle.
#pragma once
#include "frame.h"
#include "intersectors.h"

namespace bbh {

// float32, with the same intersector as the traversal. In the caller's coordinates this is
// the plain float32 answer (bbh.brute_force(frame=False)); brute_force_in_frame below is
// the traversals' own arithmetic, with which their results must agree exactly.
template <bool AnyHit, class Isect>
BBH_HD Hit brute_force_ray(const Vec3* verts, uint32_t tri_count, const Ray& ray) {
    Hit best;
    best.t = ray.tmax;
    const typename Isect::RayData rd = Isect::prepare(ray);
    for (uint32_t k = 0; k < tri_count; ++k) {
        Hit h;
        if (Isect::intersect(rd, ray, verts + 3 * k, best.t, h)) {
            h.prim = h.slot = int32_t(k);
            best = h;
            if (AnyHit) break;
        }
    }
    return best.found() ? best : Hit{};
}

// The traversals' float32 arithmetic (ray_batch.h: trace_in_frame) on every triangle: the
// triangles and the ray in the tree's frame; in fast mode an origin outside the region it
// serves takes the robust test, and a hit's t is refined.
template <bool AnyHit, class Isect>
BBH_HD Hit brute_force_in_frame(const Vec3* verts, uint32_t tri_count, const FastModeLimits& limits, const Ray& ray) {
    if constexpr (!Isect::is_robust) {
        if (!limits.fast_origin(ray.o)) return brute_force_ray<AnyHit, RobustIntersector>(verts, tri_count, ray);
        Hit h = brute_force_ray<AnyHit, Isect>(verts, tri_count, ray);
        if (h.found()) h.t = refined_t(ray, verts[3 * h.slot], verts[3 * h.slot + 1], verts[3 * h.slot + 2], h.t);
        return h;
    } else {
        return brute_force_ray<AnyHit, Isect>(verts, tri_count, ray);
    }
}

struct HitD {
    double t = kInf, u = 0, v = 0;
    int32_t prim = -1;
};

// float64 watertight reference: the float32 inputs are taken as exact and intersected in
// double precision, the yardstick for t error, leaks and false hits.
BBH_HD HitD brute_force_ray_f64(const Vec3* verts, uint32_t tri_count, Vec3 o, Vec3 d,
                                float tmin, float tmax) {
    HitD best;
    best.t = double(tmax);
    const WatertightRay<double> w = make_watertight_ray<double>(to_double(o), to_double(d), double(tmin));
    for (uint32_t k = 0; k < tri_count; ++k) {
        double t, u, v;
        const Vec3* tri = verts + 3 * k;
        if (intersect_watertight<double>(w, to_double(tri[0]), to_double(tri[1]), to_double(tri[2]),
                                         best.t, t, u, v)) {
            best.t = t; best.u = u; best.v = v; best.prim = int32_t(k);
        }
    }
    return best.prim >= 0 ? best : HitD{};
}

}  // namespace bbh
