// The CPU batch loop of the 8-wide traversal in production mode (fast tests, closest hit, no
// counters): groups of eight rays that head the same way go through the packet traversal
// (wide8_packet.h), other rays one by one. Host code for the AVX2 and AVX-512 builds.
//
// Measured with the project's harness on one core (README: "CPU traversal"): camera rays
// (a pinhole grid) trace 1.5-1.7x faster as packets on the bunny, Suzanne and the
// icosahedron, while the article's incoherent rays trace 1.3x slower on the bunny and Suzanne,
// whose packets part ways below the root and lose each ray's own near-to-far order. Hence the
// test below: a shared direction octant (camera rays, rays toward one light), or a tree of a
// few nodes, which every ray of a packet visits anyway (the icosahedron: 1.3x faster).
#pragma once
#include "ray_batch.h"
#include "wide8_packet.h"

#if BBH_AVX2
namespace bbh {

// Trees of at most this many nodes are traced as packets whatever the rays.
constexpr uint32_t kPacketTreeNodes = 8;

inline void trace_wide8_batch(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, int64_t begin,
                              int64_t end, CounterTotals& totals) {
    using namespace detail;
    const Wide8View w = make_wide8_view(bvh.wide8_nodes, bvh.wide8_node_count, bvh.wide8_blocks);
    const bool small_tree = w.node_count <= kPacketTreeNodes;
    for (int64_t first = begin; first < end; first += kPacketLanes) {
        const int count = int(end - first < kPacketLanes ? end - first : kPacketLanes);
        Ray r[kPacketLanes];
        float t_back[kPacketLanes];
        uint32_t lanes = 0;
        alignas(32) float o[3][kPacketLanes], d[3][kPacketLanes], inv[3][kPacketLanes], tmin[kPacketLanes],
            tmax[kPacketLanes];
        for (int k = 0; k < kPacketLanes; ++k) {
            const int64_t i = first + k;
            const bool ok = k < count && rays.is_active(i) &&
                            ray_to_frame(bvh.frame_exp, rays.origin(i), rays.direction(i), rays.t_min(i),
                                         rays.t_max(i), r[k], t_back[k]);
            if (!ok) r[k] = make_ray({0.0f, 0.0f, 0.0f}, {1.0f, 0.0f, 0.0f}, 0.0f, -kInf);  // never tested
            lanes |= uint32_t(ok) << k;
            for (int a = 0; a < 3; ++a) { o[a][k] = r[k].o[a]; d[a][k] = r[k].d[a]; inv[a][k] = r[k].inv[a]; }
            tmin[k] = r[k].tmin;
            tmax[k] = r[k].tmax;
        }
        Packet8 p;
        for (int a = 0; a < 3; ++a) {
            p.o[a] = _mm256_load_ps(o[a]); p.d[a] = _mm256_load_ps(d[a]); p.inv[a] = _mm256_load_ps(inv[a]);
        }
        bool coherent = __builtin_popcount(lanes) >= kPacketMinRays;
        for (int a = 0; a < 3; ++a) {
            const uint32_t neg = uint32_t(_mm256_movemask_ps(p.d[a])) & lanes;
            coherent = coherent && (neg == 0 || neg == lanes);
        }
        alignas(32) float t[kPacketLanes], u[kPacketLanes], v[kPacketLanes];
        alignas(32) int32_t prim[kPacketLanes];
        if (coherent || (small_tree && lanes)) {
            p.tmin = _mm256_load_ps(tmin);
            p.t = _mm256_load_ps(tmax);
            p.u = p.v = _mm256_setzero_ps();
            p.prim = _mm256_set1_epi32(-1);
            traverse_wide8_packet(w, r, lanes, p);
            _mm256_store_ps(t, p.t); _mm256_store_ps(u, p.u); _mm256_store_ps(v, p.v);
            _mm256_store_si256(reinterpret_cast<__m256i*>(prim), p.prim);
        } else {
            for (int k = 0; k < kPacketLanes; ++k) {
                Hit h;
                if (lanes >> k & 1) {
                    ProductionMode c;
                    h = trace_ray<Traversal::Wide8, false, FastIntersector>(bvh, r[k], c);
                }
                t[k] = h.t; u[k] = h.u; v[k] = h.v; prim[k] = h.prim;
            }
        }
        for (int k = 0; k < count; ++k) {
            const int64_t i = first + k;
            const bool hit = (lanes >> k & 1) && prim[k] >= 0;
            out.t[i] = hit ? t[k] * t_back[k] : kInf;
            out.u[i] = hit ? u[k] : 0.0f;
            out.v[i] = hit ? v[k] : 0.0f;
            out.prim[i] = hit ? prim[k] : -1;
            ++totals.rays;
            totals.hits += hit;
        }
    }
}

}  // namespace bbh
#endif
