// Ray-triangle tests: Moller-Trumbore (fast) and a watertight test in the manner of
// Woop, Benthin and Wald 2013 (robust), templated on the precision for the float64 reference.
#pragma once
#include "ray.h"

namespace bbh {

// Fast test. Accepts tmin < t < tmax. Returns false for degenerate (zero-area) triangles.
BBH_HD bool intersect_moller_trumbore(const Ray& r, Vec3 p0, Vec3 p1, Vec3 p2, float tmax,
                                      float& t, float& u, float& v) {
    Vec3 e1 = p1 - p0, e2 = p2 - p0;
    Vec3 pv = cross(r.d, e2);
    float det = dot(e1, pv);
    if (!(det != 0.0f)) return false;  // parallel or degenerate (a NaN det passes; the u test rejects it)
    float inv_det = 1.0f / det;
    Vec3 tv = r.o - p0;
    float uu = dot(tv, pv) * inv_det;
    if (!(uu >= 0.0f && uu <= 1.0f)) return false;
    Vec3 qv = cross(tv, e1);
    float vv = dot(r.d, qv) * inv_det;
    if (!(vv >= 0.0f && uu + vv <= 1.0f)) return false;
    float tt = dot(e2, qv) * inv_det;
    if (!(tt > r.tmin && tt < tmax)) return false;
    t = tt; u = uu; v = vv;
    return true;
}

// Moller-Trumbore's t for the hit triangle p0 p1 p2, recomputed once the closest hit is known.
// Its own t divides two dot products that both cancel where the ray grazes the triangle (a
// relative error of about eps / cos, eps = 2^-24: the fast tail of issue 24), so here t is the
// distance to the triangle's plane in double: the differences of float coordinates are exact
// there, the edge products too, and t is float64's rounded once. A result outside the ray's
// (tmin, tmax) (within rounding of an end), or not finite, keeps the test's own t, which was
// inside. The same rays and triangles give the same t on every path, ISA and target.
BBH_HD float refined_t(const Ray& r, Vec3 p0, Vec3 p1, Vec3 p2, float t) {
    const Vec3d a = to_double(p0), e1 = to_double(p1) - a, e2 = to_double(p2) - a;
    const Vec3d n = cross(e1, e2);
    const double td = dot(a - to_double(r.o), n) / dot(to_double(r.d), n);
    const float tf = float(td);
    return tf > r.tmin && tf < r.tmax ? tf : t;  // NaN fails
}

// Per-ray constants of the watertight test: the axis permutation that makes z the dominant
// direction axis, and the shear that maps the ray onto +z.
template <typename Real>
struct WatertightRay {
    int kx, ky, kz;
    Real sx, sy, sz;
    Vec3T<Real> o;
    Vec3T<Real> d;  // kept for the float test's double fallback
    Real tmin;
};

// Branch-free: on incoherent rays every choice below is a coin flip, and as branches they
// mispredicted (a tenth of robust mode's time on Suzanne). The axes and the divisions are
// exactly those of the plain rule: kz the largest |d| component (ties to the later axis),
// (kx, ky) the next two cyclically, swapped where d[kz] < 0 to keep the winding. The axes come
// from small tables indexed by the comparisons: written as selects, the compiler turned them
// back into branches.
template <typename Real>
BBH_HD WatertightRay<Real> make_watertight_ray(Vec3T<Real> o, Vec3T<Real> d, Real tmin) {
    // kz by (|dx| > |dy|) + 2 (|dx| > |dz|) + 4 (|dy| > |dz|); (kx, ky) by 2 kz + swap
    constexpr int8_t kDominant[8] = {2, 2, 2, 0, 1, 2, 1, 0};
    constexpr int8_t kOthers[6][2] = {{1, 2}, {2, 1}, {2, 0}, {0, 2}, {0, 1}, {1, 0}};
    const Real ax = d.x < 0 ? -d.x : d.x, ay = d.y < 0 ? -d.y : d.y, az = d.z < 0 ? -d.z : d.z;
    const int kz = kDominant[int(ax > ay) | int(ax > az) << 1 | int(ay > az) << 2];
    const Real dv[3] = {d.x, d.y, d.z};
    const Real dz = dv[kz];
    const int8_t* others = kOthers[2 * kz + int(dz < 0)];
    WatertightRay<Real> w;
    w.kx = others[0];
    w.ky = others[1];
    w.kz = kz;
    w.sx = dv[w.kx] / dz; w.sy = dv[w.ky] / dz; w.sz = Real(1) / dz;
    w.o = o; w.d = d; w.tmin = tmin;
    return w;
}

// 2D edge function of the sheared vertices; a and b are (x, y) pairs. Written as one
// difference of two products so that the edge (b, a) of the neighbouring triangle gives
// exactly the negated value (IEEE products and sums commute; no FMA contraction: the CPU
// build passes -ffp-contract=off, its one FMA being the fast 8-wide slab test's explicit
// fused_slab, and the CUDA build is compiled with --fmad=false).
template <typename Real>
BBH_HD Real edge_function(Real ax, Real ay, Real bx, Real by) { return bx * ay - by * ax; }

// True when the float triangle has exactly zero area. The differences of float vertices and
// their products are exact in double (for vertices within 2^28 of each other in magnitude), so
// the cross product is exactly zero exactly for collinear or repeated vertices. Only called for
// candidate hits, so its cost does not matter.
BBH_HD bool is_degenerate(Vec3d p0, Vec3d p1, Vec3d p2) {
    const Vec3d n = cross(p1 - p0, p2 - p0);
    return n.x == 0.0 && n.y == 0.0 && n.z == 0.0;
}

// Watertight test: shared edges are evaluated with bitwise-identical edge functions (up to
// sign) by both triangles, so a ray can not slip between them. Edges are inclusive: a ray
// through a shared edge hits (at least) one of the two triangles. In double this is the
// float64 reference's test; the float tracer uses intersect_robust below, which falls back
// to it in double wherever float rounding could change the answer.
template <typename Real>
BBH_HD bool intersect_watertight_plain(const WatertightRay<Real>& w, Vec3T<Real> p0, Vec3T<Real> p1,
                                 Vec3T<Real> p2, Real tmax, Real& t, Real& u, Real& v) {
    Vec3T<Real> a = p0 - w.o, b = p1 - w.o, c = p2 - w.o;
    Real ax = a[w.kx] - w.sx * a[w.kz], ay = a[w.ky] - w.sy * a[w.kz];
    Real bx = b[w.kx] - w.sx * b[w.kz], by = b[w.ky] - w.sy * b[w.kz];
    Real cx = c[w.kx] - w.sx * c[w.kz], cy = c[w.ky] - w.sy * c[w.kz];
    Real e0 = edge_function(bx, by, cx, cy);  // weight of p0
    Real e1 = edge_function(cx, cy, ax, ay);  // weight of p1
    Real e2 = edge_function(ax, ay, bx, by);  // weight of p2
    if ((e0 < 0 || e1 < 0 || e2 < 0) && (e0 > 0 || e1 > 0 || e2 > 0)) return false;
    Real det = e0 + e1 + e2;
    if (!(det != Real(0))) return false;  // the ray lies in the triangle's plane (a NaN det passes: the range test rejects it)
    Real az = w.sz * a[w.kz], bz = w.sz * b[w.kz], cz = w.sz * c[w.kz];
    Real tscaled = e0 * az + e1 * bz + e2 * cz;
    // Compare t against the range without dividing (the sign of det decides the direction).
    // tmax = inf gives +-inf bounds, which compare correctly.
    if (det < 0 ? !(tscaled < w.tmin * det && tscaled > tmax * det)
                : !(tscaled > w.tmin * det && tscaled < tmax * det))
        return false;
    // Rounded sheared vertices of a zero-area triangle need not be collinear: never a hit.
    if (is_degenerate(Vec3d{double(p0.x), double(p0.y), double(p0.z)},
                      Vec3d{double(p1.x), double(p1.y), double(p1.z)},
                      Vec3d{double(p2.x), double(p2.y), double(p2.z)}))
        return false;
    Real inv_det = Real(1) / det;
    t = tscaled * inv_det;
    u = e1 * inv_det;
    v = e2 * inv_det;
    return true;
}

namespace detail {
BBH_HD float abs_f(float x) { return x < 0.0f ? -x : x; }

// Rounding-error constants of intersect_robust (u = 2^-24, the float unit roundoff), each
// with a margin over its derivation so that the float evaluation of the bounds themselves and
// the double reference's own (2^29 times smaller) error are covered:
//   sheared coordinate ax = fl(fl(p - o)[kx] - fl(sx * fl(p - o)[kz])), |sx| <= 1:
//     |ax - exact| <= gamma(5) (|a_kx| + |a_kz|)          -> kCoordErr = 8u per |a|_1
//   edge e = fl(fl(bx ay) - fl(by ax)) of the rounded coordinates:
//     |e - exact(rounded)| <= gamma(2) (|bx ay| + |by ax|)  -> kProductErr = 4u
//   plus the coordinates' own errors carried through the products: N_b eps_a + N_a eps_b,
//     N = |x| + |y| + eps.
// kEdgeFloor keeps the bound meaningful where the products underflow (subnormals); t's
// products are held to it too.
constexpr float kCoordErr = 8.0f * 5.9604645e-8f;
constexpr float kProductErr = 4.0f * 5.9604645e-8f;
constexpr float kEdgeFloor = 1e-30f;
}  // namespace detail

// The float test the robust tracer uses: the watertight test evaluated in float with a
// forward error bound on each edge function. An edge whose float value is farther from zero
// than its bound has the sign that the float64 reference computes; if every edge is decided
// that way, the float answer stands (this is nearly every test). Otherwise, or if t
// overflows, the whole test is rerun in double with the reference's own arithmetic. So robust
// mode classifies every ray-triangle pair exactly as the float64 reference does. The bound is
// symmetric in an edge's two vertices, so both triangles of a shared edge take the same
// branch for it and stay watertight.
BBH_HD bool intersect_robust(const WatertightRay<float>& w, Vec3 p0, Vec3 p1, Vec3 p2, float tmax, float& t,
                             float& u, float& v) {
    using detail::abs_f;
    const Vec3 a = p0 - w.o, b = p1 - w.o, c = p2 - w.o;
    const float ax = a[w.kx] - w.sx * a[w.kz], ay = a[w.ky] - w.sy * a[w.kz];
    const float bx = b[w.kx] - w.sx * b[w.kz], by = b[w.ky] - w.sy * b[w.kz];
    const float cx = c[w.kx] - w.sx * c[w.kz], cy = c[w.ky] - w.sy * c[w.kz];
    // Each edge as a difference of two products (the products also feed the bounds).
    const float p0l = cx * by, p0r = cy * bx;  // e0 = edge (b, c)
    const float p1l = ax * cy, p1r = ay * cx;  // e1 = edge (c, a)
    const float p2l = bx * ay, p2r = by * ax;  // e2 = edge (a, b)
    const float e0 = p0l - p0r, e1 = p1l - p1r, e2 = p2l - p2r;
    // Per-vertex coordinate error and magnitude.
    const float ea = detail::kCoordErr * (abs_f(a.x) + abs_f(a.y) + abs_f(a.z));
    const float eb = detail::kCoordErr * (abs_f(b.x) + abs_f(b.y) + abs_f(b.z));
    const float ec = detail::kCoordErr * (abs_f(c.x) + abs_f(c.y) + abs_f(c.z));
    const float na = abs_f(ax) + abs_f(ay) + ea, nb = abs_f(bx) + abs_f(by) + eb, nc = abs_f(cx) + abs_f(cy) + ec;
    const float b0 = detail::kProductErr * (abs_f(p0l) + abs_f(p0r)) + (nb * ec + nc * eb) + detail::kEdgeFloor;
    const float b1 = detail::kProductErr * (abs_f(p1l) + abs_f(p1r)) + (nc * ea + na * ec) + detail::kEdgeFloor;
    const float b2 = detail::kProductErr * (abs_f(p2l) + abs_f(p2r)) + (na * eb + nb * ea) + detail::kEdgeFloor;
    const bool sure0 = abs_f(e0) > b0, sure1 = abs_f(e1) > b1, sure2 = abs_f(e2) > b2;  // false for NaN/inf
    // A miss that decided edges prove: one surely positive and one surely negative.
    const bool pos = (sure0 && e0 > 0) || (sure1 && e1 > 0) || (sure2 && e2 > 0);
    const bool neg = (sure0 && e0 < 0) || (sure1 && e1 < 0) || (sure2 && e2 < 0);
    if (pos && neg) return false;
    if (sure0 && sure1 && sure2) {
        // All signs equal and nonzero: a proper crossing of a non-degenerate triangle.
        const float det = e0 + e1 + e2;
        const float az = w.sz * a[w.kz], bz = w.sz * b[w.kz], cz = w.sz * c[w.kz];
        const float ta = e0 * az, tb = e1 * bz, tc = e2 * cz;
        const float tscaled = ta + tb + tc;
        // Products below the float normal range (tiny meshes near the ray origin) would lose
        // t's relative precision, and overflowing ones (huge meshes) all of it: double then.
        if (is_finite(tscaled) && is_finite(det) && abs_f(ta) + abs_f(tb) + abs_f(tc) > detail::kEdgeFloor) {
            if (det < 0 ? !(tscaled < w.tmin * det && tscaled > tmax * det)
                        : !(tscaled > w.tmin * det && tscaled < tmax * det))
                return false;
            const float inv_det = 1.0f / det;
            t = tscaled * inv_det;
            u = e1 * inv_det;
            v = e2 * inv_det;
            return true;
        }
    }
    // Undecided (the ray passes within rounding of an edge or vertex) or overflow: double.
    const WatertightRay<double> wd = make_watertight_ray<double>(to_double(w.o), to_double(w.d), double(w.tmin));
    double td, ud, vd;
    if (!intersect_watertight_plain<double>(wd, to_double(p0), to_double(p1), to_double(p2), double(tmax), td, ud, vd))
        return false;
    const float tf = float(td);
    if (!(tf > w.tmin && tf < tmax)) return false;  // t within rounding of the range ends
    t = tf;
    u = float(ud);
    v = float(vd);
    return true;
}

// The watertight test at either precision: float takes the error-bounded test with its double
// fallback (every float caller, whatever its tree layout, gets the same decisions), double
// the plain test (the float64 reference).
template <typename Real>
BBH_HD bool intersect_watertight(const WatertightRay<Real>& w, Vec3T<Real> p0, Vec3T<Real> p1,
                                 Vec3T<Real> p2, Real tmax, Real& t, Real& u, Real& v) {
    if constexpr (sizeof(Real) == sizeof(float)) return intersect_robust(w, p0, p1, p2, tmax, t, u, v);
    else return intersect_watertight_plain<Real>(w, p0, p1, p2, tmax, t, u, v);
}

}  // namespace bbh
