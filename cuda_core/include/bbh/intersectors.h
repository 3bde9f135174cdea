// Intersection policies: which triangle test and which box test a traversal uses.
#pragma once
#include "box.h"
#include "triangle.h"

namespace bbh {

// Fast mode: Moller-Trumbore and the plain slab test.
// is_robust: the robust-mode switch of everything built on an intersector: conservative slab
// tests, the watertight triangle test, and no far-origin or refined-t steps (fast mode's).
struct FastIntersector {
    static constexpr bool is_robust = false;
    struct RayData {};
    BBH_HD static RayData prepare(const Ray&) { return {}; }
    BBH_HD static bool intersect(const RayData&, const Ray& r, const Vec3* tri, float tmax, Hit& h) {
        return intersect_moller_trumbore(r, tri[0], tri[1], tri[2], tmax, h.t, h.u, h.v);
    }
};

// Robust mode: watertight triangle test with error bounds and a double fallback (it decides
// hit or miss exactly as the float64 reference does) and conservative boxes; no leak through
// shared edges or vertices.
struct RobustIntersector {
    static constexpr bool is_robust = true;
    using RayData = WatertightRay<float>;
    BBH_HD static RayData prepare(const Ray& r) { return make_watertight_ray<float>(r.o, r.d, r.tmin); }
    BBH_HD static bool intersect(const RayData& w, const Ray&, const Vec3* tri, float tmax, Hit& h) {
        return intersect_watertight<float>(w, tri[0], tri[1], tri[2], tmax, h.t, h.u, h.v);
    }
};

}  // namespace bbh
