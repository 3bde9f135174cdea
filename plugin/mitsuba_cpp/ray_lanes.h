// The rays of one call into the bbh shape as host arrays the core reads (bbh::RayPacket): an
// Embree packet's lanes or one scalar ray, on the stack (Embree calls back for every packet),
// or, for direct JIT calls outside Embree, a whole evaluated wavefront copied to the host and
// back. Part of the bbh shape plugin: compiled with the wheel's ABI flags.
#pragma once
#include <algorithm>
#include <vector>

#include <drjit/array.h>
#include <drjit/jit.h>

#include "mesh_accel.h"

namespace mitsuba {

template <typename FloatP> struct RayLanes {
    static constexpr int kLanes = bbh::RayPacket::kMaxLanes;
    static constexpr bool Jit = dr::is_jit_v<FloatP>;
    static constexpr size_t Fixed = Jit ? 1 : (dr::is_array_v<FloatP> ? dr::size_v<FloatP> : 1);
    static_assert(Fixed <= size_t(kLanes), "an Embree packet wider than the core's RayPacket");
    enum Column { OX, OY, OZ, DX, DY, DZ, TMAX, T, PRIM, TAG, ACTIVE, kColumns };
    size_t size = 0;
    float fixed[kColumns][Fixed];
    std::vector<float> heap;
    float *col[kColumns];
    uint8_t active_lane[kLanes];

    template <typename Ray3fP> RayLanes(const Ray3fP &ray, const dr::mask_t<FloatP> &mask) {
        if constexpr (Jit) {
            size = std::max({ dr::width(ray.o.x()), dr::width(ray.d.x()), dr::width(mask) });
            dr::eval(ray, mask);
            heap.assign(kColumns * size, 0.f);
            for (int c = 0; c < kColumns; ++c) col[c] = heap.data() + c * size;
        } else {
            size = Fixed;
            for (int c = 0; c < kColumns; ++c) col[c] = fixed[c];
        }
        copy(OX, ray.o.x()); copy(OY, ray.o.y()); copy(OZ, ray.o.z());
        copy(DX, ray.d.x()); copy(DY, ray.d.y()); copy(DZ, ray.d.z());
        copy(TMAX, ray.maxt);
        if constexpr (Jit) {
            copy(ACTIVE, dr::select(mask, FloatP(1.f), FloatP(0.f)));
        } else {  // an Embree packet (at most kLanes): its mask straight into the core's bytes
            for (size_t i = 0; i < Fixed; ++i) active_lane[i] = mask_lane(mask, i) ? 1 : 0;
        }
        // T, PRIM and TAG need no initial values: every lane is written (misses included).
    }

    template <typename V> void copy(Column c, const V &src) {
        float *dst = col[c];
        if constexpr (dr::is_jit_v<V>) {
            if (dr::width(src) == size) dr::store(dst, dr::detach(src));
            else std::fill(dst, dst + size, dr::slice(dr::detach(src), 0));  // a broadcast literal
        } else if constexpr (dr::is_array_v<V>) {
            dr::store(dst, src);  // one vector store per column of an Embree packet
        } else {
            dst[0] = src;
        }
    }

    bbh::RayPacket packet(size_t begin) {
        bbh::RayPacket p;
        p.count = int(std::min<size_t>(kLanes, size - begin));
        p.ox = col[OX] + begin; p.oy = col[OY] + begin; p.oz = col[OZ] + begin;
        p.dx = col[DX] + begin; p.dy = col[DY] + begin; p.dz = col[DZ] + begin;
        p.tmax = col[TMAX] + begin;
        if constexpr (Jit)
            for (int i = 0; i < p.count; ++i) active_lane[i] = col[ACTIVE][begin + i] != 0.f ? 1 : 0;
        p.active = active_lane;
        return p;
    }

    template <typename M> static bool mask_lane(const M &mask, size_t i) {
        if constexpr (dr::is_array_v<M>) return mask.entry(i);
        else return mask;
    }

    // Hits as prim_uv carries them back to Mitsuba: the triangle (-1 on a miss), and a tag of
    // -1 - member (traced_shape.h). member_of / local_of: a group's tables from its combined
    // triangle index to the member and the member's own index; null for one mesh (member 0).
    void scatter_hits(size_t begin, int count, const float *hit_t, const int32_t *hit_prim,
                      const uint32_t *member_of, const uint32_t *local_of) {
        for (int i = 0; i < count; ++i) {
            const int32_t p = hit_prim[i];
            const bool grouped = member_of && p >= 0;
            col[T][begin + i] = hit_t[i];
            col[PRIM][begin + i] = grouped ? float(local_of[p]) : float(p);
            col[TAG][begin + i] = grouped ? -1.f - float(member_of[p]) : -1.f;
        }
    }

    template <typename Out> Out result(Column c) const {
        const float *values = col[c];
        if constexpr (dr::is_jit_v<Out>)
            return dr::load<Out>(values, size);
        else if constexpr (dr::is_array_v<Out>)
            return dr::load<Out>(values);
        else
            return values[0];
    }
};

}  // namespace mitsuba
