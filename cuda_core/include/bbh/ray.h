// Ray with its precomputed safe inverse direction, and the hit record traversals return.
#pragma once
#include <cmath>
#include "vec3.h"

namespace bbh {

struct Ray {
    Vec3 o, d;
    Vec3 inv;     // 1/d with zero components replaced by a signed tiny value (see safe_inverse)
    float tmin, tmax;
};

struct Hit {
    float t = kInf;   // kInf on a miss
    float u = 0.0f;   // barycentrics as Embree and Mitsuba use them: p = (1-u-v) p0 + u p1 + v p2
    float v = 0.0f;
    int32_t prim = -1;
    // Where the hit triangle's vertices are stored (fast mode refines t from them once the
    // closest hit is known): its leaf-order index in a binary layout, 4 x block + lane in the
    // wide layouts' triangle blocks; -1 while there is no hit.
    int32_t slot = -1;
    BBH_HD bool found() const { return prim >= 0; }
};

// 1/x, but a zero (or -0) or subnormal component becomes +-1/FLT_MIN: finite, so a slab test
// never evaluates 0 * inf = NaN when the origin lies on a slab plane; the sign of -0 is kept.
// The threshold is the smallest normal float, not larger: rays are scaled into the tree's
// frame (a huge mesh scales a unit direction down to ~1e-30), and a larger threshold would
// replace small but genuine components there.
BBH_HD float safe_inverse(float x) {
    const float tiny = 1.17549435e-38f;
    x = fabsf(x) < tiny ? copysignf(tiny, x) : x;  // a select, not a branch: rays are random
    return 1.0f / x;
}

// A ray is traced only when every component is finite, the direction is not zero and
// tmin < tmax (tmax may be +inf). Anything else misses by definition and costs no box test:
// hits are accepted for tmin < t < tmax only, so tmin == tmax (the integrators' way of masking
// a lane: maxt = 0) or tmax = -inf can never hit and is the "no work" signal.
BBH_HD bool ray_is_valid(Vec3 o, Vec3 d, float tmin, float tmax) {
    bool finite = is_finite(o.x) && is_finite(o.y) && is_finite(o.z) && is_finite(d.x) &&
                  is_finite(d.y) && is_finite(d.z) && is_finite(tmin);
    bool nonzero = d.x != 0.0f || d.y != 0.0f || d.z != 0.0f;
    return finite && nonzero && tmin < tmax;  // NaN tmax fails the comparison
}

BBH_HD Ray make_ray(Vec3 o, Vec3 d, float tmin, float tmax) {
    return Ray{o, d, {safe_inverse(d.x), safe_inverse(d.y), safe_inverse(d.z)}, tmin, tmax};
}

}  // namespace bbh
