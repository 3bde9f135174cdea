// Axis-aligned box and the slab test.
#pragma once
#include "ray.h"

namespace bbh {

struct Box {
    Vec3 lo{kInf, kInf, kInf};
    Vec3 hi{-kInf, -kInf, -kInf};
    BBH_HD void grow(Vec3 p) { lo = vmin(lo, p); hi = vmax(hi, p); }
    BBH_HD void grow(const Box& b) { lo = vmin(lo, b.lo); hi = vmax(hi, b.hi); }
    BBH_HD Vec3 extent() const { return hi - lo; }
    BBH_HD float half_area() const {
        Vec3 e = extent();
        return e.x * e.y + e.y * e.z + e.z * e.x;
    }
};

// pbrt's gamma(3): relative bound on the rounding of the three-operation slab distance.
constexpr float kSlabPad = 1.0f + 2.0f * (3.0f * 5.9604645e-8f) / (1.0f - 3.0f * 5.9604645e-8f);

// Entry distance of the ray into the box clipped to [ray.tmin, limit], or kInf on a miss.
// The safe inverse keeps every product finite or +-inf, never NaN, for finite boxes.
// Conservative = true widens the exit distance by the rounding bound, so a box that the
// exact ray touches is never reported as missed (robust mode).
template <bool Conservative>
BBH_HD float box_entry(const Box& b, const Ray& r, float limit) {
    float tx0 = (b.lo.x - r.o.x) * r.inv.x, tx1 = (b.hi.x - r.o.x) * r.inv.x;
    float ty0 = (b.lo.y - r.o.y) * r.inv.y, ty1 = (b.hi.y - r.o.y) * r.inv.y;
    float tz0 = (b.lo.z - r.o.z) * r.inv.z, tz1 = (b.hi.z - r.o.z) * r.inv.z;
    float tnear = max_f(max_f(min_f(tx0, tx1), min_f(ty0, ty1)), max_f(min_f(tz0, tz1), r.tmin));
    float tfar = min_f(max_f(tx0, tx1), min_f(max_f(ty0, ty1), max_f(tz0, tz1)));
    tfar = min_f(tfar, limit);
    if (Conservative) tfar *= kSlabPad;  // also pads the cutoff limit: nearer ties are kept
    return tnear <= tfar ? tnear : kInf;
}

}  // namespace bbh
