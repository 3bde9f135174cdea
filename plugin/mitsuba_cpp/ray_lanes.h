// The rays of one call into the bbh shape as host arrays the core reads (bbh::RayPacket): an
// Embree packet's lanes or one scalar ray, read where the caller holds them (Embree calls back
// for every packet: a copy per column was a fixed cost of every call), or, for direct JIT calls
// outside Embree, a whole evaluated wavefront copied to the host and back. Part of the bbh shape
// plugin: compiled with the wheel's ABI flags.
#pragma once
#include <algorithm>
#include <cstring>
#include <type_traits>
#include <utility>
#include <tuple>
#include <vector>

#include <drjit/array.h>
#include <drjit/jit.h>
#if defined(__BMI2__)
#include <immintrin.h>
#endif

#include "mesh_accel.h"

namespace mitsuba {

template <typename FloatP> struct RayLanes {
    static constexpr int kLanes = bbh::RayPacket::kMaxLanes;
    static constexpr bool Jit = dr::is_jit_v<FloatP>;
    static constexpr size_t Fixed = Jit ? 1 : (dr::is_array_v<FloatP> ? dr::size_v<FloatP> : 1);
    static_assert(Fixed <= size_t(kLanes), "an Embree packet wider than the core's RayPacket");
    enum Column { OX, OY, OZ, DX, DY, DZ, TMAX, T, PRIM, TAG, ACTIVE, kColumns };
    static constexpr int kInputs = TMAX + 1;  // the ray's columns, OX .. TMAX
    size_t size = 0;
    std::vector<float> heap;
    float *col[kColumns] = {};  // JIT calls: the columns on the host (an Embree packet's need none)
    const float *in[kInputs];  // the ray's columns as the core reads them
    uint8_t active_lane[kLanes];

    template <typename Ray3fP> RayLanes(const Ray3fP &ray, const dr::mask_t<FloatP> &mask) {
        if constexpr (Jit) {
            size = std::max({ dr::width(ray.o.x()), dr::width(ray.d.x()), dr::width(mask) });
            dr::eval(ray, mask);
            heap.assign(kColumns * size, 0.f);
            for (int c = 0; c < kColumns; ++c) col[c] = heap.data() + c * size;
            copy(OX, ray.o.x()); copy(OY, ray.o.y()); copy(OZ, ray.o.z());
            copy(DX, ray.d.x()); copy(DY, ray.d.y()); copy(DZ, ray.d.z());
            copy(TMAX, ray.maxt);
            copy(ACTIVE, dr::select(mask, FloatP(1.f), FloatP(0.f)));
            for (int c = 0; c < kInputs; ++c) in[c] = col[c];
            // T, PRIM and TAG need no initial values: every lane is written (misses included).
        } else {  // an Embree packet (at most kLanes) or one ray: read in place
            size = Fixed;
            const float *place[kInputs] = { lanes_of(ray.o.x()), lanes_of(ray.o.y()), lanes_of(ray.o.z()),
                                            lanes_of(ray.d.x()), lanes_of(ray.d.y()), lanes_of(ray.d.z()),
                                            lanes_of(ray.maxt) };
            for (int c = 0; c < kInputs; ++c) in[c] = place[c];
            // its mask straight into the core's bytes
            lane_bytes<Fixed>(mask_bits(mask), active_lane);
        }
    }

    // Mask bits (lane i in bit i) as the core's lane bytes (RayPacket::active), n lanes.
    template <size_t N> static void lane_bytes(uint32_t bits, uint8_t *bytes) {
#if defined(__BMI2__)
        if constexpr (N == 8) {  // one deposit of the eight bits into eight bytes
            const uint64_t deposited = _pdep_u64(bits, 0x0101010101010101ull);
            std::memcpy(bytes, &deposited, sizeof(deposited));
            return;
        }
#endif
        for (size_t i = 0; i < N; ++i) bytes[i] = uint8_t(bits >> i & 1u);
    }

    // The lanes of one column of an Embree packet (or the one value of a scalar ray), where
    // the caller holds them.
    template <typename V> static const float *lanes_of(const V &v) {
        if constexpr (dr::is_array_v<V>) return v.data();
        else return &v;
    }
    template <typename V> static const float *lanes_of(const V &&) = delete;  // a temporary's would dangle

    template <typename V> void copy(Column c, const V &src) {  // a JIT column to the host
        float *dst = col[c];
        if (dr::width(src) == size) dr::store(dst, dr::detach(src));
        else std::fill(dst, dst + size, dr::slice(dr::detach(src), 0));  // a broadcast literal
    }

    bbh::RayPacket packet(size_t begin) {
        bbh::RayPacket p;
        p.count = int(std::min<size_t>(kLanes, size - begin));
        p.ox = in[OX] + begin; p.oy = in[OY] + begin; p.oz = in[OZ] + begin;
        p.dx = in[DX] + begin; p.dy = in[DY] + begin; p.dz = in[DZ] + begin;
        p.tmax = in[TMAX] + begin;
        if constexpr (Jit)
            for (int i = 0; i < p.count; ++i) active_lane[i] = col[ACTIVE][begin + i] != 0.f ? 1 : 0;
        p.active = active_lane;
        return p;
    }

    // A packet's mask as bits (lane i in bit i): one movemask where Dr.Jit's packet has one.
    template <typename M, typename = void> struct HasBitmask : std::false_type {};
    template <typename M>
    struct HasBitmask<M, std::void_t<decltype(std::declval<const M &>().bitmask_())>> : std::true_type {};
    template <typename M> static uint32_t mask_bits(const M &mask) {
        if constexpr (HasBitmask<M>::value) {
            return uint32_t(mask.bitmask_());
        } else if constexpr (dr::is_array_v<M>) {
            uint32_t bits = 0;
            for (size_t i = 0; i < Fixed; ++i) bits |= uint32_t(bool(mask.entry(i))) << i;
            return bits;
        } else {
            return mask ? 1u : 0u;
        }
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

    // scatter_hits' values for an Embree packet or one ray, straight from the core's hit arrays
    // (Fixed lanes): t, the triangle and the tag.
    static std::tuple<FloatP, FloatP, FloatP> hit_lanes(const float *hit_t, const int32_t *hit_prim,
                                                        const uint32_t *member_of, const uint32_t *local_of) {
        using Int32P = dr::int32_array_t<FloatP>;
        using UInt32P = dr::uint32_array_t<FloatP>;
        const FloatP t = load_lanes<FloatP>(hit_t);
        const Int32P prim = load_lanes<Int32P>(hit_prim);
        const FloatP prim_f(prim);
        if (!member_of) return { t, prim_f, FloatP(-1.f) };
        const dr::mask_t<UInt32P> hit = prim >= 0;
        const UInt32P index(dr::select(hit, prim, 0));
        const FloatP local(dr::gather<UInt32P>(local_of, index, hit)),
                     member(dr::gather<UInt32P>(member_of, index, hit));
        const dr::mask_t<FloatP> grouped = prim_f >= 0.f;
        return { t, dr::select(grouped, local, prim_f), dr::select(grouped, -1.f - member, FloatP(-1.f)) };
    }

    template <typename V> static V load_lanes(const void *values) {
        if constexpr (dr::is_array_v<V>) return dr::load<V>(values);
        else return *static_cast<const V *>(values);
    }

    template <typename Out> Out result(Column c) const {  // a JIT column back from the host
        return dr::load<Out>(col[c], size);
    }
};

}  // namespace mitsuba
