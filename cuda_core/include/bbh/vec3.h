// Minimal 3-vector used by every traversal; float for the tracer, double for the reference.
#pragma once
#include "config.h"

namespace bbh {

template <typename Real>
struct Vec3T {
    Real x, y, z;
    BBH_HD Real operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
};

using Vec3 = Vec3T<float>;
using Vec3d = Vec3T<double>;

template <typename R> BBH_HD Vec3T<R> operator+(Vec3T<R> a, Vec3T<R> b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
template <typename R> BBH_HD Vec3T<R> operator-(Vec3T<R> a, Vec3T<R> b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
template <typename R> BBH_HD Vec3T<R> operator*(Vec3T<R> a, R s) { return {a.x * s, a.y * s, a.z * s}; }
template <typename R> BBH_HD R dot(Vec3T<R> a, Vec3T<R> b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
template <typename R> BBH_HD Vec3T<R> cross(Vec3T<R> a, Vec3T<R> b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
BBH_HD Vec3 vmin(Vec3 a, Vec3 b) { return {min_f(a.x, b.x), min_f(a.y, b.y), min_f(a.z, b.z)}; }
BBH_HD Vec3 vmax(Vec3 a, Vec3 b) { return {max_f(a.x, b.x), max_f(a.y, b.y), max_f(a.z, b.z)}; }
BBH_HD Vec3d to_double(Vec3 a) { return {double(a.x), double(a.y), double(a.z)}; }

}  // namespace bbh
