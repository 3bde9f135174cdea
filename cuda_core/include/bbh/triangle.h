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
    if (!(det != 0.0f)) return false;  // parallel or degenerate (also rejects NaN)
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

// Per-ray constants of the watertight test: the axis permutation that makes z the dominant
// direction axis, and the shear that maps the ray onto +z.
template <typename Real>
struct WatertightRay {
    int kx, ky, kz;
    Real sx, sy, sz;
    Vec3T<Real> o;
    Real tmin;
};

template <typename Real>
BBH_HD WatertightRay<Real> make_watertight_ray(Vec3T<Real> o, Vec3T<Real> d, Real tmin) {
    Real ax = d.x < 0 ? -d.x : d.x, ay = d.y < 0 ? -d.y : d.y, az = d.z < 0 ? -d.z : d.z;
    int kz = (ax > ay) ? (ax > az ? 0 : 2) : (ay > az ? 1 : 2);
    int kx = kz == 2 ? 0 : kz + 1;
    int ky = kx == 2 ? 0 : kx + 1;
    if (d[kz] < 0) { int tmp = kx; kx = ky; ky = tmp; }  // keep the winding
    WatertightRay<Real> w;
    w.kx = kx; w.ky = ky; w.kz = kz;
    w.sx = d[kx] / d[kz]; w.sy = d[ky] / d[kz]; w.sz = Real(1) / d[kz];
    w.o = o; w.tmin = tmin;
    return w;
}

// 2D edge function of the sheared vertices; a and b are (x, y) pairs.
template <typename Real>
BBH_HD Real edge_function(Real ax, Real ay, Real bx, Real by) { return bx * ay - by * ax; }

// Watertight test: shared edges are evaluated with bitwise-identical edge functions (up to
// sign) by both triangles, so a ray can not slip between them. An edge function that is
// exactly zero in float is recomputed in double, as the paper recommends. Edges are
// inclusive: a ray through a shared edge hits (at least) one of the two triangles.
template <typename Real>
BBH_HD bool intersect_watertight(const WatertightRay<Real>& w, Vec3T<Real> p0, Vec3T<Real> p1,
                                 Vec3T<Real> p2, Real tmax, Real& t, Real& u, Real& v) {
    Vec3T<Real> a = p0 - w.o, b = p1 - w.o, c = p2 - w.o;
    Real ax = a[w.kx] - w.sx * a[w.kz], ay = a[w.ky] - w.sy * a[w.kz];
    Real bx = b[w.kx] - w.sx * b[w.kz], by = b[w.ky] - w.sy * b[w.kz];
    Real cx = c[w.kx] - w.sx * c[w.kz], cy = c[w.ky] - w.sy * c[w.kz];
    Real e0 = edge_function(bx, by, cx, cy);  // weight of p0
    Real e1 = edge_function(cx, cy, ax, ay);  // weight of p1
    Real e2 = edge_function(ax, ay, bx, by);  // weight of p2
    if (sizeof(Real) == sizeof(float) && (e0 == Real(0) || e1 == Real(0) || e2 == Real(0))) {
        e0 = Real(double(cx) * double(by) - double(cy) * double(bx));
        e1 = Real(double(ax) * double(cy) - double(ay) * double(cx));
        e2 = Real(double(bx) * double(ay) - double(by) * double(ax));
    }
    if ((e0 < 0 || e1 < 0 || e2 < 0) && (e0 > 0 || e1 > 0 || e2 > 0)) return false;
    Real det = e0 + e1 + e2;
    if (!(det != Real(0))) return false;  // degenerate, or the ray lies in the triangle's plane
    Real az = w.sz * a[w.kz], bz = w.sz * b[w.kz], cz = w.sz * c[w.kz];
    Real tscaled = e0 * az + e1 * bz + e2 * cz;
    // Compare t against the range without dividing (the sign of det decides the direction).
    // tmax = inf gives +-inf bounds, which compare correctly.
    if (det < 0 ? !(tscaled < w.tmin * det && tscaled > tmax * det)
                : !(tscaled > w.tmin * det && tscaled < tmax * det))
        return false;
    Real inv_det = Real(1) / det;
    t = tscaled * inv_det;
    u = e1 * inv_det;
    v = e2 * inv_det;
    return true;
}

}  // namespace bbh
