// The reference article's benchmark rays, generated from (seed, ray index) alone so that any
// thread, on the CPU or the GPU, produces the same ray without storing ten million of them.
#pragma once
#include <cmath>
#include "vec3.h"

namespace bbh {

BBH_HD uint64_t splitmix64(uint64_t& state) {
    uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

// Uniform float in [0, 1) with 24 random bits.
BBH_HD float uniform01(uint64_t& state) { return float(splitmix64(state) >> 40) * (1.0f / 16777216.0f); }

BBH_HD Vec3 uniform_sphere_sample(uint64_t& state) {
    const float z = 1.0f - 2.0f * uniform01(state);
    const float phi = 6.2831853071795864f * uniform01(state);
    const float r = sqrtf(max_f(0.0f, 1.0f - z * z));
    return {r * cosf(phi), r * sinf(phi), z};
}

// The article: dir0, dir1 uniform on the sphere; p0 = dir0 * r + c; p1 = (dir1 - dir0) * r + c;
// the ray starts at p0 and heads for p1 (normalized). r is the already-scaled radius.
BBH_HD void article_ray(uint64_t seed, uint64_t index, Vec3 center, float radius, Vec3& o, Vec3& d) {
    uint64_t state = seed * 0xD1B54A32D192ED03ull ^ (index + 1) * 0x9E3779B97F4A7C15ull;
    splitmix64(state);
    const Vec3 dir0 = uniform_sphere_sample(state);
    const Vec3 dir1 = uniform_sphere_sample(state);
    const Vec3 p0 = dir0 * radius + center;
    const Vec3 p1 = (dir1 - dir0) * radius + center;
    const Vec3 v = p1 - p0;
    const float inv_len = 1.0f / sqrtf(dot(v, v));
    o = p0;
    d = v * inv_len;
}

}  // namespace bbh
