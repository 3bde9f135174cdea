// The CPU batch loop of the 8-wide traversal in production mode (fast or robust tests, no
// counters; closest or any hit): each group of eight rays is split into coherent groups
// (coherent_packets: a narrow cone of directions from nearby origins, as one pixel's camera
// rays or its shadow rays toward one light), each traced as a packet (in fast mode by the
// interval test of wide8_frustum.h, else wide8_packet.h), and the other rays one by one, or in
// fast mode on trees that outgrow the caches two at a time (wide8_walks.h). Host code for the
// AVX2 and AVX-512 builds.
//
// Packets pay where a group's rays visit the same nodes: coherent camera rays trace about twice
// as fast, and the icosahedron's one-node tree 1.6x for any rays, while for the article's
// incoherent rays on larger trees (the bunny, Suzanne) packets lose each ray's own near-to-far
// order below the root and were slower (python -m bbh.comparisons.packet_benchmark; README).
// Hence coherent groups, and on a tree of a few nodes, which every ray visits anyway, the
// whole group as one packet. A packet of shadow rays toward two lights (Mitsuba's `direct`
// picks a light per sample) is two coherent groups.
#pragma once
#include <type_traits>

#include "ray_batch.h"
#include "wide8_frustum.h"
#include "wide8_packet.h"
#include "wide8_walks.h"

#if BBH_AVX2
namespace bbh {

namespace detail {

inline __m256 pow2_lanes(__m256i k) {  // pow2f of each lane: 2^k built from its bits
    k = _mm256_min_epi32(_mm256_max_epi32(k, _mm256_set1_epi32(-126)), _mm256_set1_epi32(127));
    return _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_add_epi32(k, _mm256_set1_epi32(127)), 23));
}

// ray_is_valid on eight lanes.
inline __m256 valid_lanes(const __m256* o, const __m256* d, __m256 tmin, __m256 tmax) {
    const __m256 zero = _mm256_setzero_ps();
    __m256 ok = _mm256_and_ps(_mm256_and_ps(finite_lanes(o[0]), finite_lanes(o[1])), finite_lanes(o[2]));
    ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_and_ps(finite_lanes(d[0]), finite_lanes(d[1])), finite_lanes(d[2])));
    ok = _mm256_and_ps(ok, finite_lanes(tmin));
    const __m256 nonzero = _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(d[0], zero, _CMP_NEQ_OQ), _mm256_cmp_ps(d[1], zero, _CMP_NEQ_OQ)),
                                        _mm256_cmp_ps(d[2], zero, _CMP_NEQ_OQ));
    return _mm256_and_ps(_mm256_and_ps(ok, nonzero), _mm256_cmp_ps(tmin, tmax, _CMP_LT_OQ));
}

// Whether x, y, z are the columns of one (N, 3) float array (the Python API's rays).
inline bool xyz_rows(const StridedFloat& x, const StridedFloat& y, const StridedFloat& z) {
    return x.data && x.stride == 3 && y.stride == 3 && z.stride == 3 && y.data == x.data + 1 && z.data == x.data + 2;
}

// Eight rows x y z of an (N, 3) array from p as three columns: three pairs of 16-byte loads and
// five shuffles (a gather per column cost three times as much). Per 128-bit lane (rows 0-3,
// 4-7): a = x0 y0 z0 x1, b = y1 z1 x2 y2, c = z2 x3 y3 z3.
inline void load_xyz_rows(const float* p, __m256 xyz[3]) {
    auto halves = [](const float* lo, const float* hi) {
        return _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_loadu_ps(lo)), _mm_loadu_ps(hi), 1);
    };
    const __m256 a = halves(p, p + 12), b = halves(p + 4, p + 16), c = halves(p + 8, p + 20);
    const __m256 x2y2x3y3 = _mm256_shuffle_ps(b, c, _MM_SHUFFLE(2, 1, 3, 2));
    const __m256 y0z0y1z1 = _mm256_shuffle_ps(a, b, _MM_SHUFFLE(1, 0, 2, 1));
    xyz[0] = _mm256_shuffle_ps(a, x2y2x3y3, _MM_SHUFFLE(2, 0, 3, 0));
    xyz[1] = _mm256_shuffle_ps(y0z0y1z1, x2y2x3y3, _MM_SHUFFLE(3, 1, 2, 0));
    xyz[2] = _mm256_shuffle_ps(y0z0y1z1, c, _MM_SHUFFLE(3, 0, 3, 1));
}

// The lanes of eight active bytes (RayBatch's mask) that are on, as bits.
inline uint32_t active_lane_bits(const uint8_t* active) {
    const __m128i bytes = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(active));
    return ~uint32_t(_mm_movemask_epi8(_mm_cmpeq_epi8(bytes, _mm_setzero_si128()))) & 0xFFu;
}

// Rays [first, first + count) of the batch into the tree's frame as one packet: the operations
// of ray_to_frame and make_ray lane by lane (so each lane holds bitwise the Ray that the one-ray
// path builds), three divisions per packet instead of three per ray. Returns the lanes to trace
// (active, valid, in range); the others hold a harmless ray and t = -inf.
inline uint32_t load_packet(const BBHView& bvh, const RayBatch& rays, int64_t first, int count, Packet8& p,
                            float* t_back) {
    __m256 o[3], d[3], tmin, tmax;
    uint32_t active;
    auto gatherable = [](const StridedFloat& c) { return !c.data || (c.stride >= -(1 << 24) && c.stride <= (1 << 24)); };
    // A caller that marks its columns contiguous (the plugin) skips the per-column checks.
    if (count == kPacketLanes &&
        (rays.contiguous || (gatherable(rays.ox) && gatherable(rays.oy) && gatherable(rays.oz) && gatherable(rays.dx) &&
                             gatherable(rays.dy) && gatherable(rays.dz) && gatherable(rays.tmin) && gatherable(rays.tmax)))) {
        // A full group: each column in one load (contiguous) or one gather (strided, e.g. the
        // (N, 3) arrays of the Python API); lanes the mask turns off are replaced below.
        auto column = [&](const StridedFloat& c, float fallback) {
            if (!c.data) return _mm256_set1_ps(fallback);
            if (rays.contiguous || c.stride == 1) return _mm256_loadu_ps(c.data + first);
            const __m256i idx = _mm256_mullo_epi32(_mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
                                                   _mm256_set1_epi32(int32_t(c.stride)));
            return _mm256_i32gather_ps(c.data + first * c.stride, idx, 4);
        };
        if (!rays.contiguous && xyz_rows(rays.ox, rays.oy, rays.oz)) {
            load_xyz_rows(rays.ox.data + first * 3, o);
        } else {
            o[0] = column(rays.ox, 0.0f); o[1] = column(rays.oy, 0.0f); o[2] = column(rays.oz, 0.0f);
        }
        if (!rays.contiguous && xyz_rows(rays.dx, rays.dy, rays.dz)) {
            load_xyz_rows(rays.dx.data + first * 3, d);
        } else {
            d[0] = column(rays.dx, 1.0f); d[1] = column(rays.dy, 0.0f); d[2] = column(rays.dz, 0.0f);
        }
        tmin = column(rays.tmin, rays.tmin_default);
        tmax = column(rays.tmax, rays.tmax_default);
        active = rays.active ? active_lane_bits(rays.active + first) : 0xFFu;
    } else {
        alignas(32) float in[8][kPacketLanes];  // ox oy oz dx dy dz tmin tmax
        active = 0;
        for (int k = 0; k < kPacketLanes; ++k) {
            const int64_t i = first + k;
            const bool use = k < count && rays.is_active(i);
            const Vec3 ro = use ? rays.origin(i) : Vec3{0.0f, 0.0f, 0.0f};
            const Vec3 rd = use ? rays.direction(i) : Vec3{1.0f, 0.0f, 0.0f};
            in[0][k] = ro.x; in[1][k] = ro.y; in[2][k] = ro.z; in[3][k] = rd.x; in[4][k] = rd.y; in[5][k] = rd.z;
            in[6][k] = use ? rays.t_min(i) : 0.0f;
            in[7][k] = use ? rays.t_max(i) : -kInf;
            active |= uint32_t(use) << k;
        }
        for (int a = 0; a < 3; ++a) { o[a] = _mm256_load_ps(in[a]); d[a] = _mm256_load_ps(in[3 + a]); }
        tmin = _mm256_load_ps(in[6]);
        tmax = _mm256_load_ps(in[7]);
    }
    __m256 ok = valid_lanes(o, d, tmin, tmax);
    const __m256 sign = _mm256_set1_ps(-0.0f);
    const __m256 m = _mm256_max_ps(_mm256_andnot_ps(sign, d[0]),
                                   _mm256_max_ps(_mm256_andnot_ps(sign, d[1]), _mm256_andnot_ps(sign, d[2])));
    const __m256i exp_m = _mm256_sub_epi32(
        _mm256_and_si256(_mm256_srli_epi32(_mm256_castps_si256(m), 23), _mm256_set1_epi32(0xff)), _mm256_set1_epi32(127));
    __m256i kt = _mm256_add_epi32(_mm256_set1_epi32(bvh.frame_exp), exp_m);
    kt = _mm256_min_epi32(_mm256_max_epi32(kt, _mm256_set1_epi32(-126)), _mm256_set1_epi32(126));
    const __m256 so = _mm256_set1_ps(pow2f(bvh.frame_exp));
    const __m256 sd = pow2_lanes(_mm256_sub_epi32(_mm256_set1_epi32(bvh.frame_exp), kt));
    const __m256 ts = pow2_lanes(kt);
    for (int a = 0; a < 3; ++a) { o[a] = _mm256_mul_ps(o[a], so); d[a] = _mm256_mul_ps(d[a], sd); }
    tmin = _mm256_mul_ps(tmin, ts);
    tmax = _mm256_mul_ps(_mm256_min_ps(tmax, _mm256_set1_ps(kMaxT)), ts);  // ray_to_frame's cap
    ok = _mm256_and_ps(ok, valid_lanes(o, d, tmin, tmax));
    _mm256_storeu_ps(t_back, pow2_lanes(_mm256_sub_epi32(_mm256_setzero_si256(), kt)));
    const uint32_t lanes = active & uint32_t(_mm256_movemask_ps(ok));
    // Lanes not traced get the placeholder ray (their inputs may be NaN or inf).
    const __m256 use = lane_mask(lanes);
    const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f);
    const __m256 tiny = _mm256_set1_ps(1.17549435e-38f);
    for (int a = 0; a < 3; ++a) {
        p.o[a] = _mm256_blendv_ps(zero, o[a], use);
        p.d[a] = _mm256_blendv_ps(a == 0 ? one : zero, d[a], use);
        // safe_inverse: |x| < tiny becomes +-tiny (sign kept), then 1/x
        const __m256 x = p.d[a];
        const __m256 small = _mm256_cmp_ps(_mm256_andnot_ps(sign, x), tiny, _CMP_LT_OQ);
        const __m256 safe = _mm256_blendv_ps(x, _mm256_or_ps(tiny, _mm256_and_ps(sign, x)), small);
        p.inv[a] = _mm256_div_ps(one, safe);
    }
    p.tmin = _mm256_blendv_ps(zero, tmin, use);
    p.t = _mm256_blendv_ps(_mm256_set1_ps(-kInf), tmax, use);
    p.u = p.v = zero;
    p.prim = p.slot = _mm256_set1_epi32(-1);
    return lanes;
}

// ray_to_frame (ray_batch.h) of ray i in SSE registers: the same checks and the same exact
// operations in the same order (products by powers of two, safe_inverse's select and division),
// so bitwise the same Ray and t_back. For the rays of sparse packets (an Embree call with one or
// two lanes on), which the scalar version took as long to set up as a short walk.
inline bool ray_to_frame_sse(int32_t frame_exp, const RayBatch& rays, int64_t i, Ray& ray, float& t_back) {
    const float tmin = rays.t_min(i);
    float tmax = rays.t_max(i);
    const __m128 o = _mm_setr_ps(rays.ox[i], rays.oy[i], rays.oz[i], tmin);  // tmin rides in lane 3
    const __m128 d = _mm_setr_ps(rays.dx[i], rays.dy[i], rays.dz[i], 0.0f);
    const __m128 zero = _mm_setzero_ps(), sign = _mm_set1_ps(-0.0f);
    // ray_is_valid: every component finite (is_finite: x - x == 0), d not zero, tmin < tmax
    auto valid = [&](__m128 oo, __m128 dd, float lo, float hi) {
        const __m128 finite = _mm_and_ps(_mm_cmpeq_ps(_mm_sub_ps(oo, oo), zero), _mm_cmpeq_ps(_mm_sub_ps(dd, dd), zero));
        return _mm_movemask_ps(finite) == 0xF && (_mm_movemask_ps(_mm_cmpneq_ps(dd, zero)) & 7) != 0 && lo < hi;
    };
    if (!valid(o, d, tmin, tmax)) return false;
    tmax = min_f(tmax, kMaxT);
    const __m128 a = _mm_andnot_ps(sign, d);  // |d| (a -0 component only matters when all are zero)
    const float ax = _mm_cvtss_f32(a), ay = _mm_cvtss_f32(_mm_shuffle_ps(a, a, 1)),
                az = _mm_cvtss_f32(_mm_shuffle_ps(a, a, 2));
    int kt = frame_exp + exponent_of(max_f(ax, max_f(ay, az)));
    kt = kt < -126 ? -126 : (kt > 126 ? 126 : kt);
    const float so = pow2f(frame_exp), ts = pow2f(kt);
    const __m128 o2 = _mm_mul_ps(o, _mm_setr_ps(so, so, so, ts));
    const __m128 d2 = _mm_mul_ps(d, _mm_set1_ps(pow2f(frame_exp - kt)));
    const float tmin2 = _mm_cvtss_f32(_mm_shuffle_ps(o2, o2, 3)), tmax2 = tmax * ts;
    if (!valid(o2, d2, tmin2, tmax2)) return false;
    // make_ray: safe_inverse of each component (lane 3's zero becomes 1/tiny, unused)
    const __m128 tiny = _mm_set1_ps(1.17549435e-38f);
    const __m128 small = _mm_cmplt_ps(_mm_andnot_ps(sign, d2), tiny);
    const __m128 inv = _mm_div_ps(_mm_set1_ps(1.0f), _mm_blendv_ps(d2, _mm_or_ps(tiny, _mm_and_ps(sign, d2)), small));
    alignas(16) float ob[4], db[4], ib[4];
    _mm_store_ps(ob, o2); _mm_store_ps(db, d2); _mm_store_ps(ib, inv);
    ray = Ray{{ob[0], ob[1], ob[2]}, {db[0], db[1], db[2]}, {ib[0], ib[1], ib[2]}, tmin2, tmax2};
    t_back = pow2f(-kt);
    return true;
}

// trace_batch_item (ray_batch.h) of the 8-wide traversal in production mode, ray i entering the
// frame through ray_to_frame_sse: bitwise the same hit.
template <bool AnyHit, class Isect>
BBH_INLINED void trace_lane(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, int64_t i) {
    Ray ray;
    float t_back;
    if (!rays.is_active(i) || !ray_to_frame_sse(bvh.frame_exp, rays, i, ray, t_back)) {
        out.write_miss(i);
        return;
    }
    ProductionMode c;
    Hit h = trace_in_frame<Traversal::Wide8, AnyHit, Isect>(bvh, ray, c);
    h.t *= t_back;  // exact; a miss keeps kInf
    out.write(i, h);
}

// Rays first..first+7 of out written as misses (HitBatch::write_miss) in four vector stores.
inline void write_misses8(const HitBatch& out, int64_t first) {
    _mm256_storeu_ps(out.t + first, _mm256_set1_ps(kInf));
    _mm256_storeu_ps(out.u + first, _mm256_setzero_ps());
    _mm256_storeu_ps(out.v + first, _mm256_setzero_ps());
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out.prim + first), _mm256_set1_epi32(-1));
}

// Lanes whose origin (in the frame) lies outside the region fast mode serves (frame.h).
inline uint32_t far_origin_lanes(const FastModeLimits& lim, const Packet8& p) {
    const float lo[3] = {lim.fast_origins.lo.x, lim.fast_origins.lo.y, lim.fast_origins.lo.z};
    const float hi[3] = {lim.fast_origins.hi.x, lim.fast_origins.hi.y, lim.fast_origins.hi.z};
    __m256 in = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
    for (int a = 0; a < 3; ++a)
        in = _mm256_and_ps(in, _mm256_and_ps(_mm256_cmp_ps(p.o[a], _mm256_set1_ps(lo[a]), _CMP_GE_OQ),
                                             _mm256_cmp_ps(p.o[a], _mm256_set1_ps(hi[a]), _CMP_LE_OQ)));
    return ~uint32_t(_mm256_movemask_ps(in)) & 0xFFu;
}

// The groups of lanes that a batch group traces by the interval test (wide8_frustum.h): rays
// that visit nearly the same nodes, which a narrow cone of directions and nearby origins
// suggest. Lane by lane, the first lane left leads a group of the lanes left whose direction
// lies within about 5.7 degrees of its own (cos^2 >= kConeCos2) and whose origin lies within
// `spread` of its own on every axis; groups of at least kPacketMinRays are kept. Camera rays
// of a pixel, and shadow rays toward one light from a pixel's hits, form one group each (a
// packet of shadow rays toward two lights is two groups); wider cones (a rough lobe's rays)
// widen the interval ray past what its nodes' rays enter. Returns the number of groups written.
constexpr float kConeCos2 = 0.99f;

// r: the lanes' Rays, as p holds them.
inline int coherent_packets(const Packet8& p, const PacketRays& r, uint32_t lanes, float spread, uint32_t groups[8]) {
    if (uint32_t(__builtin_popcount(lanes)) < uint32_t(kPacketMinRays)) return 0;
    const __m256 dd = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(p.d[0], p.d[0]), _mm256_mul_ps(p.d[1], p.d[1])),
                                    _mm256_mul_ps(p.d[2], p.d[2]));
    const __m256 sign = _mm256_set1_ps(-0.0f), limit = _mm256_set1_ps(spread);
    int n = 0;
    for (uint32_t left = lanes; uint32_t(__builtin_popcount(left)) >= uint32_t(kPacketMinRays);) {
        const int k = lowest_bit(left);
        const Ray rk = r[k];
        const __m256 dk = _mm256_set1_ps(dot(rk.d, rk.d));
        __m256 dot = _mm256_setzero_ps(), near = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
        for (int a = 0; a < 3; ++a) {
            dot = _mm256_add_ps(dot, _mm256_mul_ps(p.d[a], _mm256_set1_ps(rk.d[a])));
            const __m256 gap = _mm256_andnot_ps(sign, _mm256_sub_ps(p.o[a], _mm256_set1_ps(rk.o[a])));
            near = _mm256_and_ps(near, _mm256_cmp_ps(gap, limit, _CMP_LE_OQ));
        }
        const __m256 cone = _mm256_and_ps(
            _mm256_cmp_ps(dot, _mm256_setzero_ps(), _CMP_GT_OQ),
            _mm256_cmp_ps(_mm256_mul_ps(dot, dot), _mm256_mul_ps(_mm256_set1_ps(kConeCos2), _mm256_mul_ps(dd, dk)), _CMP_GE_OQ));
        const uint32_t same = (left & uint32_t(_mm256_movemask_ps(_mm256_and_ps(cone, near)))) | (1u << k);
        left &= ~same;
        if (uint32_t(__builtin_popcount(same)) >= uint32_t(kPacketMinRays)) groups[n++] = same;
    }
    return n;
}

// How far apart the origins of one packet may lie (coherent_packets): 1/64 of the mesh's
// largest extent, in the tree's frame (the fused planes' limit is four extents: frame.h).
inline float packet_origin_spread(const Wide8View& w) { return w.fused_origin_limit * (1.0f / (4.0f * 64.0f)); }

// Whether the rays in `lanes` head into one direction octant.
inline bool same_octant(const Packet8& p, uint32_t lanes) {
    for (int a = 0; a < 3; ++a) {
        const uint32_t neg = uint32_t(_mm256_movemask_ps(p.d[a])) & lanes;
        if (neg != 0 && neg != lanes) return false;
    }
    return true;
}

// refined_t (triangle.h) of the hits in `lanes` of a group: t[k] of lane k's hit on the
// triangle at Hit::slot slot[k], ray r[k]. The operations of refined_t in the same order, in
// AVX2 double four lanes at a time (IEEE operations: bitwise the scalar results). The
// vertices are gathered with 32-bit offsets:
// layouts of more than kMaxGatherBlocks blocks take the scalar calls.
constexpr int kBlockFloats = int(sizeof(TriBlock) / sizeof(float));  // p[3][3][4] first, then prim[4]
static_assert(sizeof(TriBlock) == 40 * sizeof(float), "TriBlock layout");
constexpr uint32_t kMaxGatherBlocks = uint32_t(INT32_MAX / kBlockFloats);
constexpr int kScalarRefineLanes = 2;  // refined_t_lanes: at most this many hits go lane by lane

// o, d, tmin: the group's rays in the frame (Packet8's, as loaded); tmax their ranges' ends.
// Out of line, as the rare steps of trace_wide8_batch: that loop's own code is kept small, so
// that the compiler's size heuristics keep inlining the walks into it.
__attribute__((noinline)) void refined_t_lanes(const TriBlock* blocks, uint32_t block_count, const int32_t* slot,
                                               const __m256 o[3], const __m256 d[3], __m256 tmin, __m256 tmax,
                                               uint32_t lanes, float* t) {
    if (!lanes) return;
    // A few hits (Embree's packets often have one or two lanes on) cost less one by one than
    // nine gathers.
    if (block_count > kMaxGatherBlocks || __builtin_popcount(lanes) <= kScalarRefineLanes) {
        alignas(32) float ox[8], oy[8], oz[8], dx[8], dy[8], dz[8], lo[8], hi[8];
        _mm256_store_ps(ox, o[0]); _mm256_store_ps(oy, o[1]); _mm256_store_ps(oz, o[2]);
        _mm256_store_ps(dx, d[0]); _mm256_store_ps(dy, d[1]); _mm256_store_ps(dz, d[2]);
        _mm256_store_ps(lo, tmin); _mm256_store_ps(hi, tmax);
        for (; lanes; lanes &= lanes - 1) {
            const int k = lowest_bit(lanes);
            const Ray r{{ox[k], oy[k], oz[k]}, {dx[k], dy[k], dz[k]}, {0.0f, 0.0f, 0.0f}, lo[k], hi[k]};
            t[k] = refined_hit_t(blocks, slot[k], r, t[k]);
        }
        return;
    }
    const __m256 use = lane_mask(lanes);
    const __m256i s = _mm256_and_si256(_mm256_load_si256(reinterpret_cast<const __m256i*>(slot)),
                                       _mm256_castps_si256(use));  // lanes without a hit read slot 0
    // float offset of p[0][0][lane] in the blocks: block * kBlockFloats + lane
    const __m256i base = _mm256_add_epi32(_mm256_mullo_epi32(_mm256_srai_epi32(s, 2), _mm256_set1_epi32(kBlockFloats)),
                                          _mm256_and_si256(s, _mm256_set1_epi32(kWideWidth - 1)));
    const float* f = reinterpret_cast<const float*>(blocks);
    __m256 vert[3][3];  // [vertex][axis]
    for (int v = 0; v < 3; ++v)
        for (int a = 0; a < 3; ++a)
            vert[v][a] = _mm256_i32gather_ps(f, _mm256_add_epi32(base, _mm256_set1_epi32((3 * v + a) * kWideWidth)), 4);
    __m128 half_t[2];
    for (int h = 0; h < 2; ++h) {  // lanes 0-3, then 4-7
        auto wide = [h](__m256 x) { return _mm256_cvtps_pd(h ? _mm256_extractf128_ps(x, 1) : _mm256_castps256_ps128(x)); };
        const __m256d ax = wide(vert[0][0]), ay = wide(vert[0][1]), az = wide(vert[0][2]);
        const __m256d e1x = _mm256_sub_pd(wide(vert[1][0]), ax), e1y = _mm256_sub_pd(wide(vert[1][1]), ay),
                      e1z = _mm256_sub_pd(wide(vert[1][2]), az);
        const __m256d e2x = _mm256_sub_pd(wide(vert[2][0]), ax), e2y = _mm256_sub_pd(wide(vert[2][1]), ay),
                      e2z = _mm256_sub_pd(wide(vert[2][2]), az);
        // n = cross(e1, e2)
        const __m256d nx = _mm256_sub_pd(_mm256_mul_pd(e1y, e2z), _mm256_mul_pd(e1z, e2y));
        const __m256d ny = _mm256_sub_pd(_mm256_mul_pd(e1z, e2x), _mm256_mul_pd(e1x, e2z));
        const __m256d nz = _mm256_sub_pd(_mm256_mul_pd(e1x, e2y), _mm256_mul_pd(e1y, e2x));
        auto dot = [](__m256d x0, __m256d y0, __m256d z0, __m256d x1, __m256d y1, __m256d z1) {
            return _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(x0, x1), _mm256_mul_pd(y0, y1)), _mm256_mul_pd(z0, z1));
        };
        const __m256d num = dot(_mm256_sub_pd(ax, wide(o[0])), _mm256_sub_pd(ay, wide(o[1])),
                                _mm256_sub_pd(az, wide(o[2])), nx, ny, nz);
        const __m256d den = dot(wide(d[0]), wide(d[1]), wide(d[2]), nx, ny, nz);
        half_t[h] = _mm256_cvtpd_ps(_mm256_div_pd(num, den));
    }
    const __m256 tf = _mm256_insertf128_ps(_mm256_castps128_ps256(half_t[0]), half_t[1], 1);
    const __m256 in = _mm256_and_ps(_mm256_cmp_ps(tf, tmin, _CMP_GT_OQ), _mm256_cmp_ps(tf, tmax, _CMP_LT_OQ));
    _mm256_store_ps(t, _mm256_blendv_ps(_mm256_load_ps(t), tf, _mm256_and_ps(in, use)));
}

// The groups of a batch group traced as packets (hits into p). In fast mode the first
// `interval` of them (coherent_packets' groups) through the interval test (wide8_frustum.h)
// where it applies; the others through the packet traversal (wide8_packet.h).
template <bool AnyHit, class Isect>
BBH_INLINED void trace_groups(const Wide8View& w, const PacketRays& r, const uint32_t* groups, int count, int interval,
                              Packet8& p) {
    int g = 0;
    if constexpr (!Isect::is_robust) {
        if (interval > 0) {
            __m256 o_inv[3];
            const __m256 fused = fused_lanes(p, w.fused_origin_limit, o_inv);
            for (; g < interval; ++g) {
                FrustumRay f;
                if (make_frustum_ray(p, groups[g], fused, f)) traverse_wide8_frustum<AnyHit>(w, r, groups[g], f, o_inv, p);
                else traverse_wide8_packet<AnyHit, Isect>(w, r, groups[g], p);
            }
        }
    }
    for (; g < count; ++g) traverse_wide8_packet<AnyHit, Isect>(w, r, groups[g], p);
}

// Fast mode's rays from origins too far for the fast tests: the robust one-ray walk. Out of
// line, so that its code does not crowd the fast loops' (see refined_t_lanes).
template <bool AnyHit>
__attribute__((noinline)) Hit robust_wide8_walk(const Wide8View& w, const Ray& ray) {
    Hit h;
    h.t = ray.tmax;
    ProductionMode c;
    traverse_wide8<AnyHit, RobustIntersector>(w, ray, RobustIntersector::prepare(ray), h, c);
    return h;
}

}  // namespace detail

template <bool AnyHit, class Isect>
void trace_wide8_batch(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, int64_t begin, int64_t end,
                       CounterTotals& totals, bool refine_t = true, bool interval = true) {
    using namespace detail;
    Wide8View w = make_wide8_view(bvh);
    w.shared = bvh.wide8_shared;
    constexpr bool kFast = !Isect::is_robust;
    const bool small_tree = w.node_count <= kPacketTreeNodes;
    const float spread = packet_origin_spread(w);
    // Incoherent groups: their fast rays on trees that outgrow the caches go through two
    // interleaved walks (wide8_walks.h), the others one by one. A batch of one group (an Embree
    // packet: two or three rays walked per call on average in the Cornell box) walks its rays
    // one by one: queueing and refilling cost more there than the overlap of two walks returns.
    const bool interleave = !Isect::is_robust && w.prefetch && end - begin > kPacketLanes;
    struct NoWalks {  // robust mode's: two walks of its rays spill registers (measured slower)
        void add(const PacketRays&, int, int64_t, float) {}
        void run(const Wide8View&, const HitBatch&, CounterTotals&, bool) {}
        bool refine_t = true;
    };
    std::conditional_t<Isect::is_robust, NoWalks, InterleavedWalks<AnyHit, Isect>> walks;
    walks.refine_t = refine_t;
    for (int64_t first = begin; first < end; first += kPacketLanes) {
        const int count = int(end - first < kPacketLanes ? end - first : kPacketLanes);
        // A full group with an active mask (Embree's packets, which often have few lanes on):
        // the lanes on as bits.
        const bool masked = rays.active && count == kPacketLanes;
        const uint32_t on_bits = masked ? active_lane_bits(rays.active + first) : 0u;
        const int on = masked ? __builtin_popcount(on_bits) : count;  // the lanes to trace, at most
        // Fewer rays than a packet (Embree's one-ray calls, and its packets with none, one or two
        // lanes on, half of all calls in a volpath scene): no packet to gain, and the one-ray
        // path skips the packet's set-up.
        if (on < kPacketMinRays) {
            if (masked) {  // the lanes off as misses in four stores, only the lanes on traced
                write_misses8(out, first);
                for (uint32_t m = on_bits; m; m &= m - 1) {
                    const int64_t i = first + lowest_bit(m);
                    trace_lane<AnyHit, Isect>(bvh, rays, out, i);
                    totals.hits += uint64_t(out.prim[i] >= 0);
                }
                totals.rays += uint64_t(kPacketLanes);
                continue;
            }
            for (int64_t i = first; i < first + count; ++i) {
                trace_lane<AnyHit, Isect>(bvh, rays, out, i);
                totals.add_ray(out.prim[i] >= 0);
            }
            continue;
        }
        Packet8 p;
        float t_back[kPacketLanes];
        const uint32_t traced = load_packet(bvh, rays, first, count, p, t_back);
        const uint32_t far = kFast ? traced & far_origin_lanes(bvh.fast_limits, p) : 0u;
        const uint32_t lanes = traced & ~far;  // the lanes the fast (or robust) walks below trace
        // The one-ray walks (incoherent groups, and the packet's own fallback) read Rays.
        const PacketRays r(p);
        // The lanes traced as packets: each coherent group (coherent_packets), then the rest
        // below; the others one by one.
        uint32_t groups[8];
        // (On a tree of a few nodes every ray visits them all: the lanes go as one packet below.)
        int group_count = small_tree ? 0 : coherent_packets(p, r, lanes, spread, groups);
        // The interval test pays on trees that outgrow the caches (the bunny's); on cached ones
        // (Suzanne's, the icosahedron's) the packet traversal measured faster (packet_benchmark).
        const int interval_groups = interval && w.prefetch ? group_count : 0;
        uint32_t single_lanes = lanes;
        for (int g = 0; g < group_count; ++g) single_lanes &= ~groups[g];
        // The rest as one packet of wide8_packet.h where they share a direction octant, or on a
        // tree of a few nodes (which every ray visits anyway) whatever their directions.
        if ((small_tree || same_octant(p, single_lanes)) && __builtin_popcount(single_lanes) >= kPacketMinRays) {
            groups[group_count++] = single_lanes;
            single_lanes = 0;
        }
        HitLanes group_hits;  // the group's hits lane by lane
        auto &t = group_hits.t, &u = group_hits.u, &v = group_hits.v;
        auto &prim = group_hits.prim, &slot = group_hits.slot;
        // Fast mode's lanes from too far (rare): each through the robust walk.
        auto trace_far = [&] {
            for (uint32_t m = far; m; m &= m - 1) {
                const int k = lowest_bit(m);
                group_hits.set(k, robust_wide8_walk<AnyHit>(w, r[k]));
            }
        };
        trace_groups<AnyHit, Isect>(w, r, groups, group_count, interval_groups, p);
        group_hits.store(p);  // lanes not traced as packets: tmax (or -inf), no hit
        // The other lanes: in the interleaved walks (which write their own hits), or one by one.
        const uint32_t walked = interleave ? single_lanes : 0u;
        for (uint32_t m = walked; m; m &= m - 1) {
            const int k = lowest_bit(m);
            walks.add(r, k, first + k, t_back[k]);
        }
        if (single_lanes && !interleave) {
            typename Isect::RayData rd[kPacketLanes];
            if constexpr (Isect::is_robust) {
                watertight_rays(make_watertight_packet(p), r, rd);  // three divisions per ray, as a packet
            } else {
                for (uint32_t m = single_lanes; m; m &= m - 1) rd[lowest_bit(m)] = Isect::prepare(r[lowest_bit(m)]);
            }
            for (uint32_t m = single_lanes; m; m &= m - 1) {
                const int k = lowest_bit(m);
                Hit h;
                h.t = r[k].tmax;
                ProductionMode c;
                traverse_wide8<AnyHit, Isect>(w, r[k], rd[k], h, c);
                group_hits.set(k, h);
            }
        }
        if constexpr (kFast) {  // the fast hits' t, refined (triangle.h: refined_t)
            const uint32_t found = lanes & ~walked & ~uint32_t(_mm256_movemask_ps(_mm256_castsi256_ps(
                                                _mm256_load_si256(reinterpret_cast<const __m256i*>(prim)))));
            if (refine_t)
                refined_t_lanes(w.blocks, bvh.wide8_block_count, slot, p.o, p.d, p.tmin, _mm256_load_ps(r.tmax), found, t);
            if (far) trace_far();
        }
        if (count == kPacketLanes) {
            // The group's hits in four vector stores; walked lanes get theirs when their walk
            // ends (after these stores: walks.run below).
            const uint32_t found = traced & ~walked &
                                   ~uint32_t(_mm256_movemask_ps(_mm256_load_ps(reinterpret_cast<const float*>(prim))));
            group_hits.write(out, first, found, t_back);
            totals.rays += uint64_t(kPacketLanes - __builtin_popcount(walked));
            totals.hits += uint64_t(__builtin_popcount(found));
        } else {
            for (int k = 0; k < count; ++k) {
                if (walked >> k & 1) continue;
                const int64_t i = first + k;
                const bool hit = (traced >> k & 1) && prim[k] >= 0;
                out.write(i, hit, t[k] * t_back[k], u[k], v[k], prim[k]);
                totals.add_ray(hit);
            }
        }
        if (walked) walks.run(w, out, totals, false);
    }
    if (interleave) walks.run(w, out, totals, true);
}

}  // namespace bbh
#endif
