// Closest-hit traversal of the 8-wide tree for a packet of eight rays at once (AVX2 and
// AVX-512 builds, host code only).
//
// The one-ray walk spends most of its time on dependent latencies and on branches that depend
// on the ray; near the root, where a packet's rays mostly visit the same nodes, it is cheaper
// to test one child box against all eight rays in one AVX step, and one triangle against all
// eight, with one branch per packet. Deeper down the rays part ways: a subtree that fewer than
// kPacketMinRays rays enter is finished by each ray's own walk (Wide8Walk), seeded with its
// best hit so far.
//
// Per ray, every slab and triangle test runs the operations of the one-ray code in the same
// order (the near plane of the one-ray test is the min of the two plane distances here, the
// far one the max: rounding is monotone), and a triangle replaces the best hit by
// nearer_by_prim, an order-independent rule: the packet returns bitwise the hits of the one-ray
// traversal. Robust mode (Isect = RobustIntersector) runs the same walk with the conservative
// slab test and intersect_packet_triangle_robust, and returns the robust one-ray walk's hits.
#pragma once
#include "wide8.h"

#if BBH_AVX2
namespace bbh {
namespace detail {

constexpr int kPacketLanes = 8;
constexpr int kPacketMinRays = 3;

struct Packet8 {
    __m256 o[3], d[3], inv[3], tmin;
    __m256 t, u, v;  // best hit so far (t = the ray's tmax while none)
    __m256i prim;    // -1 while none
    __m256i slot;    // Hit::slot of the best hit (fast mode)
};

// A packet's rays lane by lane, as the one-ray code reads them (finish_lane, a frustum leaf's
// per-ray tests, robust mode's double fallback, the batch loop's one-ray walks): the packet's
// lanes stored once, and a lane's Ray built only where one is asked for. Coherent packets
// rarely ask, and building all eight Rays up front was a fixed cost of every group (the
// plugin's short packets: the icosahedron's, a pixel's camera rays).
struct PacketRays {
    alignas(32) float o[3][kPacketLanes], d[3][kPacketLanes], inv[3][kPacketLanes];
    alignas(32) float tmin[kPacketLanes], tmax[kPacketLanes];

    BBH_INLINED explicit PacketRays(const Packet8& p) {
        for (int a = 0; a < 3; ++a) {
            _mm256_store_ps(o[a], p.o[a]); _mm256_store_ps(d[a], p.d[a]); _mm256_store_ps(inv[a], p.inv[a]);
        }
        _mm256_store_ps(tmin, p.tmin);
        _mm256_store_ps(tmax, p.t);
    }
    BBH_INLINED Ray operator[](int k) const {
        return Ray{{o[0][k], o[1][k], o[2][k]}, {d[0][k], d[1][k], d[2][k]}, {inv[0][k], inv[1][k], inv[2][k]},
                   tmin[k], tmax[k]};
    }
};

// The lanes whose bit is set, as a mask.
inline __m256 lane_mask(uint32_t bits) {
    const __m256i bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    return _mm256_castsi256_ps(
        _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(int(bits)), bit), bit));
}

// A packet's best hits lane by lane, as the one-ray code reads and writes them: stored from the
// packet's registers and loaded back, the one shuffle between the two views.
struct HitLanes {
    alignas(32) float t[kPacketLanes], u[kPacketLanes], v[kPacketLanes];
    alignas(32) int32_t prim[kPacketLanes], slot[kPacketLanes];

    BBH_INLINED void store(const Packet8& p) {
        _mm256_store_ps(t, p.t); _mm256_store_ps(u, p.u); _mm256_store_ps(v, p.v);
        _mm256_store_si256(reinterpret_cast<__m256i*>(prim), p.prim);
        _mm256_store_si256(reinterpret_cast<__m256i*>(slot), p.slot);
    }
    BBH_INLINED void load(Packet8& p) const {
        p.t = _mm256_load_ps(t); p.u = _mm256_load_ps(u); p.v = _mm256_load_ps(v);
        p.prim = _mm256_load_si256(reinterpret_cast<const __m256i*>(prim));
        p.slot = _mm256_load_si256(reinterpret_cast<const __m256i*>(slot));
    }
    BBH_INLINED Hit hit(int k) const { return Hit{t[k], u[k], v[k], prim[k], slot[k]}; }
    BBH_INLINED void set(int k, const Hit& h) { t[k] = h.t; u[k] = h.u; v[k] = h.v; prim[k] = h.prim; slot[k] = h.slot; }
    // Rays first..first+7 of out as HitBatch::write writes them: lanes in `found` their hit
    // (t times t_back: back in the caller's units), the others a miss.
    BBH_INLINED void write(const HitBatch& out, int64_t first, uint32_t found, const float* t_back) const {
        const __m256 use = lane_mask(found);
        _mm256_storeu_ps(out.t + first, _mm256_blendv_ps(_mm256_set1_ps(kInf),
                                                         _mm256_mul_ps(_mm256_load_ps(t), _mm256_loadu_ps(t_back)), use));
        _mm256_storeu_ps(out.u + first, _mm256_and_ps(_mm256_load_ps(u), use));
        _mm256_storeu_ps(out.v + first, _mm256_and_ps(_mm256_load_ps(v), use));
        _mm256_storeu_ps(reinterpret_cast<float*>(out.prim + first),
                         _mm256_blendv_ps(_mm256_castsi256_ps(_mm256_set1_epi32(-1)),
                                          _mm256_load_ps(reinterpret_cast<const float*>(prim)), use));
    }
};

// Lane k of p becomes hit h, in registers. (Writing the lane into a HitLanes and loading the
// vectors back would stall: a vector load of bytes just written by scalar stores waits for
// them to retire instead of being forwarded, and the leaves' per-ray tests did that on every
// visit: the frustum traversal's hottest line in a profile of bunny_direct.)
BBH_INLINED void set_lane(Packet8& p, int k, const Hit& h) {
    const __m256 m = lane_mask(1u << k);
    p.t = _mm256_blendv_ps(p.t, _mm256_set1_ps(h.t), m);
    p.u = _mm256_blendv_ps(p.u, _mm256_set1_ps(h.u), m);
    p.v = _mm256_blendv_ps(p.v, _mm256_set1_ps(h.v), m);
    p.prim = _mm256_castps_si256(_mm256_blendv_ps(_mm256_castsi256_ps(p.prim), _mm256_castsi256_ps(_mm256_set1_epi32(h.prim)), m));
    p.slot = _mm256_castps_si256(_mm256_blendv_ps(_mm256_castsi256_ps(p.slot), _mm256_castsi256_ps(_mm256_set1_epi32(h.slot)), m));
}

// Whether a lane's walk or leaf test changed its best hit (a nearer one, or one as near with a
// lower triangle index: nearer_by_prim).
BBH_INLINED bool hit_changed(const Hit& before, const Hit& after) {
    return after.prim != before.prim || after.t != before.t;
}

struct PacketEntry {
    __m256 tnear;  // entry distance per ray; NaN for rays that missed the box
    int32_t child;
    uint32_t tris;
};

inline uint32_t lanes_le(__m256 a, __m256 b) { return uint32_t(_mm256_movemask_ps(_mm256_cmp_ps(a, b, _CMP_LE_OQ))); }

inline float hmin(__m256 x) {
    __m128 m = _mm_min_ps(_mm256_castps256_ps128(x), _mm256_extractf128_ps(x, 1));
    m = _mm_min_ps(m, _mm_movehl_ps(m, m));
    m = _mm_min_ss(m, _mm_shuffle_ps(m, m, 1));
    return _mm_cvtss_f32(m);
}
inline float hmax(__m256 x) { return -hmin(_mm256_xor_ps(x, _mm256_set1_ps(-0.0f))); }

// nearer_by_prim on each lane: t below the lane's best, or equal to it with a lower triangle index.
inline __m256 nearer_by_prim_lanes(__m256 t, __m256i prim, const Packet8& p) {
    const __m256 tie = _mm256_and_ps(_mm256_cmp_ps(t, p.t, _CMP_EQ_OQ),
                                     _mm256_castsi256_ps(_mm256_cmpgt_epi32(p.prim, prim)));
    return _mm256_or_ps(_mm256_cmp_ps(t, p.t, _CMP_LT_OQ), tie);
}

// Moller-Trumbore of one triangle (lane k of block b, Hit::slot `slot`) against every ray of the
// packet, in the operations of intersect_block_pair_fast; rays in `lanes` that hit nearer take
// the hit. No
// early exit when no ray hits: that branch mispredicts on incoherent rays and cost more than
// the blends it skips (the icosahedron's packets: a third of their time).
inline void intersect_packet_triangle(const TriBlock& b, int k, int32_t slot, Packet8& p, __m256 lanes) {
    __m256 p0[3], e1[3], e2[3];
    for (int a = 0; a < 3; ++a) {
        p0[a] = _mm256_set1_ps(b.p[0][a][k]);
        e1[a] = _mm256_sub_ps(_mm256_set1_ps(b.p[1][a][k]), p0[a]);
        e2[a] = _mm256_sub_ps(_mm256_set1_ps(b.p[2][a][k]), p0[a]);
    }
    const MollerTrumbore8 m = moller_trumbore8(p0, e1, e2, p.d, p.o);
    const __m256 det = m.det, u = m.u, v = m.v, t = m.t;
    const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f);
    __m256 ok = _mm256_and_ps(lanes, _mm256_cmp_ps(det, zero, _CMP_NEQ_UQ));
    ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_cmp_ps(u, zero, _CMP_GE_OQ), _mm256_cmp_ps(u, one, _CMP_LE_OQ)));
    ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_cmp_ps(v, zero, _CMP_GE_OQ),
                                         _mm256_cmp_ps(_mm256_add_ps(u, v), one, _CMP_LE_OQ)));
    ok = _mm256_and_ps(ok, _mm256_cmp_ps(t, p.tmin, _CMP_GT_OQ));
    const __m256i prim = _mm256_set1_epi32(b.prim[k]);
    ok = _mm256_and_ps(ok, nearer_by_prim_lanes(t, prim, p));
    p.t = _mm256_blendv_ps(p.t, t, ok);
    p.u = _mm256_blendv_ps(p.u, u, ok);
    p.v = _mm256_blendv_ps(p.v, v, ok);
    p.prim = _mm256_castps_si256(_mm256_blendv_ps(_mm256_castsi256_ps(p.prim), _mm256_castsi256_ps(prim), ok));
    p.slot = _mm256_castps_si256(
        _mm256_blendv_ps(_mm256_castsi256_ps(p.slot), _mm256_castsi256_ps(_mm256_set1_epi32(slot)), ok));
}

// The watertight test's per-ray constants for a packet: shears and axis permutations as lanes
// (a permuted axis k is picked by two masks, k == 0 and k == 1), computed as
// make_watertight_ray computes them lane by lane (the same comparisons, the same divisions).
struct WatertightPacket {
    __m256 sx, sy, sz;
    __m256 kx_is[2], ky_is[2], kz_is[2];
};

// Component `is` (a permuted axis) of the lanes' vectors V.
inline __m256 permuted(const __m256 is[2], const __m256 V[3]) {
    return _mm256_blendv_ps(_mm256_blendv_ps(V[2], V[1], is[1]), V[0], is[0]);
}

inline WatertightPacket make_watertight_packet(const Packet8& p) {
    const __m256 sign = _mm256_set1_ps(-0.0f);
    const __m256 ax = _mm256_andnot_ps(sign, p.d[0]), ay = _mm256_andnot_ps(sign, p.d[1]),
                 az = _mm256_andnot_ps(sign, p.d[2]);
    const __m256 x_over_y = _mm256_cmp_ps(ax, ay, _CMP_GT_OQ);
    const __m256 kz0 = _mm256_and_ps(x_over_y, _mm256_cmp_ps(ax, az, _CMP_GT_OQ));
    const __m256 kz1 = _mm256_andnot_ps(x_over_y, _mm256_cmp_ps(ay, az, _CMP_GT_OQ));
    const __m256 kz2 = _mm256_andnot_ps(_mm256_or_ps(kz0, kz1), _mm256_castsi256_ps(_mm256_set1_epi32(-1)));
    WatertightPacket wp;
    wp.kz_is[0] = kz0;
    wp.kz_is[1] = kz1;
    const __m256 dz = permuted(wp.kz_is, p.d);
    // kz = 0, 1, 2 gives (kx, ky) = (1, 2), (2, 0), (0, 1); swapped where d[kz] < 0 (the winding)
    const __m256 neg = _mm256_cmp_ps(dz, _mm256_setzero_ps(), _CMP_LT_OQ);
    auto pick = [&](__m256 keep, __m256 swapped) { return _mm256_blendv_ps(keep, swapped, neg); };
    wp.kx_is[0] = pick(kz2, kz1);
    wp.kx_is[1] = pick(kz0, kz2);
    wp.ky_is[0] = pick(kz1, kz2);
    wp.ky_is[1] = pick(kz2, kz0);
    wp.sx = _mm256_div_ps(permuted(wp.kx_is, p.d), dz);
    wp.sy = _mm256_div_ps(permuted(wp.ky_is, p.d), dz);
    wp.sz = _mm256_div_ps(_mm256_set1_ps(1.0f), dz);
    return wp;
}

// The packet's watertight constants as each lane's WatertightRay: bitwise make_watertight_ray's.
inline void watertight_rays(const WatertightPacket& wp, const PacketRays& r, WatertightRay<float>* out) {
    // a permuted axis from its masks (is[0]: axis 0, is[1]: axis 1, neither: axis 2)
    auto axis = [](const __m256 is[2]) {
        const __m256i m0 = _mm256_castps_si256(is[0]), m1 = _mm256_castps_si256(is[1]);
        return _mm256_add_epi32(_mm256_set1_epi32(2), _mm256_add_epi32(_mm256_add_epi32(m0, m0), m1));
    };
    alignas(32) int32_t kx[kPacketLanes], ky[kPacketLanes], kz[kPacketLanes];
    alignas(32) float sx[kPacketLanes], sy[kPacketLanes], sz[kPacketLanes];
    _mm256_store_si256(reinterpret_cast<__m256i*>(kx), axis(wp.kx_is));
    _mm256_store_si256(reinterpret_cast<__m256i*>(ky), axis(wp.ky_is));
    _mm256_store_si256(reinterpret_cast<__m256i*>(kz), axis(wp.kz_is));
    _mm256_store_ps(sx, wp.sx); _mm256_store_ps(sy, wp.sy); _mm256_store_ps(sz, wp.sz);
    for (int k = 0; k < kPacketLanes; ++k)
        out[k] = WatertightRay<float>{kx[k], ky[k], kz[k], sx[k], sy[k], sz[k], {r.o[0][k], r.o[1][k], r.o[2][k]},
                                      {r.d[0][k], r.d[1][k], r.d[2][k]}, r.tmin[k]};
}

BBH_INLINED void take_packet_hits_robust(const Watertight8& f, const TriBlock& b, int k,
                                                                 Packet8& p, __m256 lanes, __m256 limit,
                                                                 const PacketRays& rays);

// The range limit of a leaf's robust tests: each lane's tie_limit(best t) as the leaf is entered,
// not as each triangle is tested. It is the same test: a nearer hit found in the leaf lowers the
// best t, and a pair in range of the entry limit but not of the lowered one has t above the
// lowered best (tie_limit's slack is eight units in the last place, above t's rounding), which
// nearer_by_prim rejects anyway. Computed once, it keeps the limit's arithmetic out of the
// chain that runs from one triangle's hits to the next triangle's through the best t.
inline __m256 robust_leaf_limit(const Packet8& p) {
    const __m256 sign = _mm256_set1_ps(-0.0f);
    return _mm256_add_ps(p.t, _mm256_mul_ps(_mm256_andnot_ps(sign, p.t), _mm256_set1_ps(kTieSlack)));
}

// intersect_robust of one triangle (lane k of block b) against every ray of the packet: the
// float part in SIMD with its operations in the same order, pairs it cannot decide through
// intersect_robust itself (its double fallback), so each pair is decided as the one-ray
// robust walk decides it. Ties at equal t go to the lower triangle index (tie_limit,
// nearer_by_prim), as there. Branch-free but for the rare undecided pairs, as the fast test.
BBH_INLINED void intersect_packet_triangle_robust(const TriBlock& b, int k, Packet8& p,
                                                                          __m256 lanes, __m256 limit,
                                                                          const WatertightPacket& wp, const PacketRays& rays) {
    __m256 A[3], B[3], C[3];  // vertex - origin, per axis
    for (int a = 0; a < 3; ++a) {
        A[a] = _mm256_sub_ps(_mm256_set1_ps(b.p[0][a][k]), p.o[a]);
        B[a] = _mm256_sub_ps(_mm256_set1_ps(b.p[1][a][k]), p.o[a]);
        C[a] = _mm256_sub_ps(_mm256_set1_ps(b.p[2][a][k]), p.o[a]);
    }
    const __m256 Ap[3] = {permuted(wp.kx_is, A), permuted(wp.ky_is, A), permuted(wp.kz_is, A)};
    const __m256 Bp[3] = {permuted(wp.kx_is, B), permuted(wp.ky_is, B), permuted(wp.kz_is, B)};
    const __m256 Cp[3] = {permuted(wp.kx_is, C), permuted(wp.ky_is, C), permuted(wp.kz_is, C)};
    take_packet_hits_robust(watertight8(A, B, C, Ap, Bp, Cp, wp.sx, wp.sy, wp.sz), b, k, p, lanes, limit, rays);
}

// The rest of intersect_packet_triangle_robust once the float part f of triangle (b, k) is
// known for every ray: decided hits are taken in SIMD, undecided pairs go to intersect_robust.
// The masks of f need only their sign bits. Both are BBH_INLINED (config.h), so that f stays in
// registers from watertight8 to here.
BBH_INLINED void take_packet_hits_robust(const Watertight8& f, const TriBlock& b, int k,
                                                                 Packet8& p, __m256 lanes, __m256 limit,
                                                                 const PacketRays& rays) {
    const __m256 todo = _mm256_andnot_ps(f.miss, lanes);  // not proven misses
    const __m256 inv_det = _mm256_div_ps(_mm256_set1_ps(1.0f), f.det);
    const __m256 t_hit = _mm256_mul_ps(f.tscaled, inv_det);
    const __m256i prim = _mm256_set1_epi32(b.prim[k]);
    const __m256 take = _mm256_and_ps(_mm256_and_ps(todo, f.decided), _mm256_and_ps(watertight_in_range(f, p.tmin, limit),
                                                                                  nearer_by_prim_lanes(t_hit, prim, p)));
    p.t = _mm256_blendv_ps(p.t, t_hit, take);
    p.u = _mm256_blendv_ps(p.u, _mm256_mul_ps(f.e1, inv_det), take);
    p.v = _mm256_blendv_ps(p.v, _mm256_mul_ps(f.e2, inv_det), take);
    p.prim = _mm256_castps_si256(_mm256_blendv_ps(_mm256_castsi256_ps(p.prim), _mm256_castsi256_ps(prim), take));
    uint32_t undecided = uint32_t(_mm256_movemask_ps(_mm256_andnot_ps(f.decided, todo)));
    if (!undecided) return;
    HitLanes h;
    h.store(p);
    const Vec3 q0{b.p[0][0][k], b.p[0][1][k], b.p[0][2][k]};
    const Vec3 q1{b.p[1][0][k], b.p[1][1][k], b.p[1][2][k]};
    const Vec3 q2{b.p[2][0][k], b.p[2][1][k], b.p[2][2][k]};
    for (; undecided; undecided &= undecided - 1) {
        const int i = lowest_bit(undecided);
        float ti, ui, vi;
        if (!intersect_robust(RobustIntersector::prepare(rays[i]), q0, q1, q2, tie_limit(h.t[i]), ti, ui, vi) ||
            !nearer_by_prim(ti, b.prim[k], h.hit(i)))
            continue;
        set_lane(p, i, Hit{ti, ui, vi, b.prim[k], h.slot[i]});
    }
}

// A shared-leaf group's vertices and edges as seen by the packet's rays (bbh/shared_leaf.h),
// by watertight8's own steps (watertight_vertex8, watertight_edge8). Per vertex its
// WatertightVertex8 and scaled z; per edge its function both ways round, whether it is decided, and the
// decided signs as sign bits (positive, negative, positive again, so that a reversed edge finds
// its own one slot on).
struct SharedGroupLanes {
    int32_t group = -1;  // the group held; -1: none yet
    __m256 slot[shared_slot::kCount];

    void prepare(const SharedLeafTable& table, int32_t g, const Packet8& p, const WatertightPacket& wp) {
        using namespace shared_slot;
        group = g;
        const SharedGroup& grp = table.groups[g];
        const float* vert = table.vertices + 3 * size_t(grp.first_vertex);
        for (uint32_t i = 0; i < grp.vertex_count; ++i) {
            const __m256 A[3] = {_mm256_sub_ps(_mm256_set1_ps(vert[3 * i]), p.o[0]),
                                 _mm256_sub_ps(_mm256_set1_ps(vert[3 * i + 1]), p.o[1]),
                                 _mm256_sub_ps(_mm256_set1_ps(vert[3 * i + 2]), p.o[2])};
            const __m256 Ap[3] = {permuted(wp.kx_is, A), permuted(wp.ky_is, A), permuted(wp.kz_is, A)};
            const WatertightVertex8 v = watertight_vertex8(A, Ap, wp.sx, wp.sy);
            slot[kX + i] = v.x;
            slot[kY + i] = v.y;
            slot[kZ + i] = _mm256_mul_ps(wp.sz, Ap[2]);
            slot[kErr + i] = v.err;
            slot[kMag + i] = v.mag;
        }
        auto vertex = [&](int i) {
            return WatertightVertex8{slot[kX + i], slot[kY + i], slot[kErr + i], slot[kMag + i]};
        };
        const __m256 sign = _mm256_set1_ps(-0.0f);
        const SharedEdge* edge = table.edges + grp.first_edge;
        for (uint32_t i = 0; i < grp.edge_count; ++i) {
            const WatertightEdge8 e = watertight_edge8(vertex(edge[i].from), vertex(edge[i].to));
            slot[kValue + 2 * i] = e.value;
            slot[kValue + 2 * i + 1] = _mm256_xor_ps(e.value, sign);
            const __m256 positive = surely_positive(e);
            slot[kSigns + 3 * i] = positive;
            slot[kSigns + 3 * i + 1] = surely_negative(e);
            slot[kSigns + 3 * i + 2] = positive;
            slot[kSure + i] = e.decided;
        }
    }

    __m256 at(uint16_t byte_offset) const {
        return _mm256_load_ps(reinterpret_cast<const float*>(reinterpret_cast<const char*>(slot) + byte_offset));
    }
};

// intersect_packet_triangle_robust for every triangle of a leaf in the shared-leaf table, from
// its group's vertices and edges. A triangle that runs an edge the other way reads its exact
// negation (the products commute, and a - b = -(b - a) in IEEE arithmetic but for the sign of
// a zero difference, and a zero edge is never decided), so every pair is decided and rounded as
// there, in about half the operations.
inline void intersect_packet_leaf_shared(const SharedLeafTable& table, int32_t leaf_id, const TriBlock* b,
                                         uint32_t tris, Packet8& p, __m256 lanes, __m256 limit,
                                         const WatertightPacket& wp, const PacketRays& rays, SharedGroupLanes& g) {
    const SharedLeaf& leaf = table.leaves[leaf_id];
    if (g.group != int32_t(leaf.group)) g.prepare(table, int32_t(leaf.group), p, wp);
    const SharedTri* tri = table.tris + leaf.first_tri;
    constexpr uint16_t kNext = shared_slot::kBytes;  // the negative signs follow the positive
    for (uint32_t i = 0; i < tris; ++i) {
        const SharedTri& t = tri[i];
        const __m256 pos = _mm256_or_ps(_mm256_or_ps(g.at(t.signs[0]), g.at(t.signs[1])), g.at(t.signs[2]));
        const __m256 neg = _mm256_or_ps(_mm256_or_ps(g.at(t.signs[0] + kNext), g.at(t.signs[1] + kNext)),
                                        g.at(t.signs[2] + kNext));
        take_packet_hits_robust(
            watertight_triangle8(g.at(t.value[0]), g.at(t.value[1]), g.at(t.value[2]), g.at(t.sure[0]),
                                 g.at(t.sure[1]), g.at(t.sure[2]), _mm256_and_ps(pos, neg), g.at(t.z[0]),
                                 g.at(t.z[1]), g.at(t.z[2])),
            b[i / kWideWidth], int(i % kWideWidth), p, lanes, limit, rays);
    }
}

// Robust packets keep a shared-leaf group's lanes while they walk the tree; fast ones nothing.
struct NoSharedGroupLanes {};


// The lanes that take the fused slab planes (Box8Ray::fused, lane by lane), and o * inv
// (o_inv) per lane.
BBH_INLINED __m256 fused_lanes(const Packet8& p, float fused_origin_limit, __m256 o_inv[3]) {
    __m256 fused = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
    const __m256 fused_limit = _mm256_set1_ps(fused_origin_limit);
    for (int a = 0; a < 3; ++a) {
        o_inv[a] = _mm256_mul_ps(p.o[a], p.inv[a]);
        fused = _mm256_and_ps(fused, finite_lanes(o_inv[a]));
        fused = _mm256_and_ps(fused, _mm256_cmp_ps(_mm256_andnot_ps(_mm256_set1_ps(-0.0f), p.o[a]), fused_limit, _CMP_LE_OQ));
    }
    return fused;
}

// The lanes of p that hold a hit.
BBH_INLINED uint32_t hit_lanes(const Packet8& p) {
    return uint32_t(_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(p.prim, _mm256_set1_epi32(-1)))));
}

// One ray's walk from (child, tris) to the end of that subtree, seeded with lane k's best hit.
template <bool AnyHit, class Isect>
inline void finish_lane(const Wide8View& w, const PacketRays& rays, int k, int32_t child, uint32_t tris, Packet8& p) {
    HitLanes h;
    h.store(p);
    Wide8Walk<AnyHit, Isect, ProductionMode> walk;
    const Ray ray = rays[k];
    walk.start(w, ray, Isect::prepare(ray));
    walk.best = h.hit(k);
    walk.child = child;
    walk.tris = tris;
    while (walk.step(w)) {}
    if (hit_changed(h.hit(k), walk.best)) set_lane(p, k, walk.best);
}

// Closest hits of the rays in `lanes` (bits of rays[0..7]; each already in the tree's frame).
// AnyHit (shadow rays): a ray leaves the packet at its first leaf with a hit; which of its hits
// it reports may then differ from the one-ray walk's, whether it hits does not.
template <bool AnyHit, class Isect>
inline void traverse_wide8_packet(const Wide8View& w, const PacketRays& rays, uint32_t lanes, Packet8& p) {
    if (w.node_count == 0 || lanes == 0) return;
    constexpr bool kRobust = Isect::is_robust;
    WatertightPacket wp;
    if constexpr (kRobust) wp = make_watertight_packet(p);
    std::conditional_t<kRobust, SharedGroupLanes, NoSharedGroupLanes> group_lanes;
    __m256 zero_axis[3];  // robust: lanes whose direction component is exactly 0
    for (int a = 0; a < 3; ++a) zero_axis[a] = _mm256_cmp_ps(p.d[a], _mm256_setzero_ps(), _CMP_EQ_OQ);
    const __m256 any_zero = _mm256_or_ps(_mm256_or_ps(zero_axis[0], zero_axis[1]), zero_axis[2]);
    const bool axis_parallel = kRobust && !_mm256_testz_ps(any_zero, any_zero);
    __m256 o_inv[3];
    const __m256 fused = fused_lanes(p, w.fused_origin_limit, o_inv);
    const bool all_fused = !kRobust && _mm256_movemask_ps(fused) == 0xFF;
    uint32_t done = 0;  // any-hit: rays that have their hit
    PacketEntry stack[kWide8Stack];
    int sp = 0;
    int32_t child = 0;
    uint32_t tris = 0;
    uint32_t active = lanes;
    for (;;) {
        if (uint32_t(__builtin_popcount(active)) < uint32_t(kPacketMinRays)) {
            for (uint32_t m = active; m; m &= m - 1) finish_lane<AnyHit, Isect>(w, rays, lowest_bit(m), child, tris, p);
            if constexpr (AnyHit) {  // a lane whose walk found a hit is done (its other entries can't matter)
                done |= active & hit_lanes(p);
                if (done == lanes) return;
            }
        } else if (tris == 0) {
            const Node8& n = w.nodes[child];
            const __m256 act = lane_mask(active);
            const __m256 inf = _mm256_set1_ps(kInf), nan = _mm256_set1_ps(__builtin_nanf(""));
            __m256 tnear[kWide8Width];
            uint32_t entered[kWide8Width];
            float key[kWide8Width];
            int order[kWide8Width];
            int hit_count = 0, nearest = 0;
            for (int k = 0; k < kWide8Width && n.child[k] >= 0; ++k) {
                __m256 lo_t[3], hi_t[3];
                for (int a = 0; a < 3; ++a) {
                    const __m256 lo = _mm256_set1_ps(n.lo[a][k]), hi = _mm256_set1_ps(n.hi[a][k]);
                    // fast mode: the one-ray walk's fused planes (Box8Ray) in the lanes that take them
                    __m256 t0, t1;
                    if (all_fused) {
                        t0 = slab_fused8(lo, p.inv[a], o_inv[a]);
                        t1 = slab_fused8(hi, p.inv[a], o_inv[a]);
                    } else {
                        t0 = slab_plain8(lo, p.o[a], p.inv[a]);
                        t1 = slab_plain8(hi, p.o[a], p.inv[a]);
                        if constexpr (!kRobust) {
                            t0 = _mm256_blendv_ps(t0, slab_fused8(lo, p.inv[a], o_inv[a]), fused);
                            t1 = _mm256_blendv_ps(t1, slab_fused8(hi, p.inv[a], o_inv[a]), fused);
                        }
                    }
                    // the one-ray test's near and far planes per lane (rounding is monotone)
                    lo_t[a] = _mm256_min_ps(t0, t1);
                    hi_t[a] = _mm256_max_ps(t0, t1);
                    if (axis_parallel) {  // box.h's conservative test: a zero component exactly
                        if (_mm256_testz_ps(zero_axis[a], zero_axis[a])) continue;
                        const Slab8 s = zero_axis_slab8(p.o[a], lo, hi);
                        lo_t[a] = _mm256_blendv_ps(lo_t[a], s.enter, zero_axis[a]);
                        hi_t[a] = _mm256_blendv_ps(hi_t[a], s.exit, zero_axis[a]);
                    }
                }
                __m256 tn;
                const __m256 in = _mm256_and_ps(act, slab_enter8<kRobust>(lo_t, hi_t, p.tmin, p.t, tn));
                if (_mm256_testz_ps(in, in)) continue;
                // Rays that missed get NaN, which no later "entry <= best" test passes (an
                // entry of +inf does, as in the one-ray walk, while the best is +inf too).
                tnear[hit_count] = _mm256_blendv_ps(nan, tn, in);
                entered[hit_count] = uint32_t(_mm256_movemask_ps(in));
                key[hit_count] = hmin(_mm256_blendv_ps(inf, tn, in));
                if (hit_count == 0 || key[hit_count] <= key[nearest]) nearest = hit_count;
                order[hit_count++] = k;
                if (w.prefetch) prefetch_child(w, n, k);
            }
            if (hit_count > 0) {
                // Push far-first (sorted by the packet's nearest entry), enter the nearest.
                int idx[kWide8Width];
                for (int i = 0; i < hit_count; ++i) {
                    int j = i;
                    while (j > 0 && key[idx[j - 1]] < key[i]) { idx[j] = idx[j - 1]; --j; }
                    idx[j] = i;
                }
                for (int i = 0; i + 1 < hit_count; ++i) {
                    const int h = idx[i];
                    stack[sp++] = PacketEntry{tnear[h], n.child[order[h]], n.leaf_tris[order[h]]};
                }
                // idx[hit_count - 1], tracked as the keys came (the last of equal ones, as the
                // sort leaves it), so that entering it does not wait for the sort
                const int h = nearest;
                child = n.child[order[h]];
                tris = n.leaf_tris[order[h]];
                active = entered[h];
                continue;
            }
        } else {
            const __m256 act = lane_mask(active);
            const TriBlock* b = w.blocks + child;
            if constexpr (kRobust) {
                const __m256 limit = robust_leaf_limit(p);
                const int32_t shared_leaf = w.shared.leaves ? w.shared.leaf_of_block[child] : -1;
                if (shared_leaf >= 0) {
                    intersect_packet_leaf_shared(w.shared, shared_leaf, b, tris, p, act, limit, wp, rays, group_lanes);
                } else {
                    for (uint32_t i = 0; i < tris; ++i)
                        intersect_packet_triangle_robust(b[i / kWideWidth], int(i % kWideWidth), p, act, limit, wp, rays);
                }
            } else {
                for (uint32_t i = 0; i < tris; ++i) {
                    intersect_packet_triangle(b[i / kWideWidth], int(i % kWideWidth), int32_t(uint32_t(child) * kWideWidth + i),
                                              p, act);
                    if (AnyHit && (hit_lanes(p) & active) == active) break;  // the leaf's other triangles can't matter
                }
            }
            if constexpr (AnyHit) {
                done |= active & hit_lanes(p);
                if (done == lanes) return;
            }
        }
        for (;;) {
            if (sp == 0) return;
            --sp;
            active = lanes_le(stack[sp].tnear, p.t) & ~done;
            if (active) break;
        }
        child = stack[sp].child;
        tris = stack[sp].tris;
    }
}

}  // namespace detail
}  // namespace bbh
#endif
