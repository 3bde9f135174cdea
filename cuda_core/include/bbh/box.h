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

// Slab of one axis for the conservative test. A direction component of exactly 0 (or -0)
// is treated exactly: the slab is all of t if the origin lies in [lo, hi] (faces included)
// and empty otherwise. The safe inverse alone would make a ray that runs inside a box face
// (origin on the face, zero component) leave the box at t = 0.
BBH_HD void conservative_slab(float lo, float hi, float o, float d, float inv, float& t0, float& t1) {
    if (d == 0.0f) {
        const bool inside = o >= lo && o <= hi;
        t0 = inside ? -kInf : kInf;
        t1 = inside ? kInf : -kInf;
        return;
    }
    const float a = (lo - o) * inv, b = (hi - o) * inv;
    t0 = min_f(a, b);
    t1 = max_f(a, b);
}

// Entry distance of the ray into the box clipped to [ray.tmin, limit], or kInf on a miss.
// The safe inverse keeps every product finite or +-inf, never NaN, for finite boxes.
// Conservative = true widens the exit distance by the rounding bound and treats zero
// direction components exactly, so a box that the exact ray touches is never reported as
// missed (robust mode).
template <bool Conservative>
BBH_HD float box_entry(const Box& b, const Ray& r, float limit) {
    if (Conservative) {
        float x0, x1, y0, y1, z0, z1;
        conservative_slab(b.lo.x, b.hi.x, r.o.x, r.d.x, r.inv.x, x0, x1);
        conservative_slab(b.lo.y, b.hi.y, r.o.y, r.d.y, r.inv.y, y0, y1);
        conservative_slab(b.lo.z, b.hi.z, r.o.z, r.d.z, r.inv.z, z0, z1);
        const float tnear = max_f(max_f(x0, y0), max_f(z0, r.tmin));
        float tfar = min_f(min_f(x1, y1), z1);
        tfar = min_f(tfar, limit) * kSlabPad;  // also pads the cutoff limit: nearer ties are kept
        return tnear <= tfar ? tnear : kInf;
    }
    float tx0 = (b.lo.x - r.o.x) * r.inv.x, tx1 = (b.hi.x - r.o.x) * r.inv.x;
    float ty0 = (b.lo.y - r.o.y) * r.inv.y, ty1 = (b.hi.y - r.o.y) * r.inv.y;
    float tz0 = (b.lo.z - r.o.z) * r.inv.z, tz1 = (b.hi.z - r.o.z) * r.inv.z;
    float tnear = max_f(max_f(min_f(tx0, tx1), min_f(ty0, ty1)), max_f(min_f(tz0, tz1), r.tmin));
    float tfar = min_f(max_f(tx0, tx1), min_f(max_f(ty0, ty1), max_f(tz0, tz1)));
    tfar = min_f(tfar, limit);
    return tnear <= tfar ? tnear : kInf;
}

}  // namespace bbh
