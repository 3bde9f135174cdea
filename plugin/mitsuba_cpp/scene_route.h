// The scene route: rays of a scene whose only traced geometry is one bbh shape (a group, or a
// lone shape) go from Dr.Jit's ray-tracing call straight to that shape's BBH, past Embree's
// top level and Mitsuba's user-geometry callback.
//
// Mitsuba's llvm kernels trace a scene by calling the Embree entry point its EmbreeAccel holds
// (func_ptr, occlude_func_ptr: rtcIntersectW / rtcOccludedW for Dr.Jit's vector width W) with
// Embree's own arguments: the lanes' valid mask, the Embree scene, an intersect context and the
// rays in Embree's structure-of-arrays layout. In a scene where Embree's only geometry is one
// bbh shape's single user primitive, all that call does is test the ray against that
// primitive's box and call the shape back, whose BBH tests the same box again. The route puts
// its own entry points of the same signature in the scene's EmbreeAccel; they trace the shape's
// BBH on the lanes in place and write what the callback would have written (t, prim_uv in u and
// v, prim_index 0, the shape's index as geomID), so that everything after the trace, Mitsuba's
// decoding of the hit and the shape's compute_surface_interaction, is as before: the same hits,
// bit for bit (tests/test_scene_route.py).
//
// A scene is routed once, after its EmbreeAccel is built: Mitsuba asks every shape whether its
// parameters carry gradients as the last step of building a scene (the silhouette sampling
// table) and then again after each update; the traced shape takes the route then (TracedShape::
// take_scene_route). Rebuilds of the Embree scene keep the entry points (EmbreeAccel sets them
// once), and the shape's BBH follows its edits as it does under Embree, so the route stays valid
// for the scene's life. A scene with any other geometry (Mitsuba's own shapes, a second traced
// bbh shape, instances) keeps Embree: its top level is what joins them.
//
// Part of the bbh shape plugin: compiled with the wheel's ABI flags.
#pragma once
#include <algorithm>
#include <array>
#include <cmath>
#include <atomic>
#include <cstdint>
#include <limits>
#include <mutex>
#include <vector>

#include <drjit/packet.h>
#include <mitsuba/core/bbox.h>
#include <mitsuba/render/scene.h>

#include "mesh_accel.h"
#include "ray_lanes.h"

NAMESPACE_BEGIN(mitsuba)

// Scene::m_accel is protected and Scene final; an explicit instantiation may name a member
// regardless of access ([temp.explicit]), which gives a pointer to it without changing Scene.
template <typename Float, typename Spectrum> struct SceneAccelMember {
    using type = SceneAccel<Float, Spectrum> Scene<Float, Spectrum>::*;
    friend type scene_accel_member(SceneAccelMember);
};
template <typename Tag, typename Tag::type Member> struct SceneAccelMemberOf {
    friend typename Tag::type scene_accel_member(Tag) { return Member; }
};

namespace scene_route {

// Embree 3's ray layout for W lanes (RTCRayHitW; RTCRayW is its first 12 columns): each field a
// column of W 4-byte values.
enum Column { OrgX, OrgY, OrgZ, TNear, DirX, DirY, DirZ, Time, TFar, RayMask, RayId, Flags,
              NgX, NgY, NgZ, U, V, PrimId, GeomId, InstId };
constexpr uint32_t kInvalidGeometry = uint32_t(-1);

// Embree's entry point: valid mask, scene, context, rays (the signature Dr.Jit calls).
using EntryPoint = void (*)(const int *, void *, void *, void *);

// The scenes on the route: their Embree scene (what the entry point receives) to the traced
// shape and its index in the scene. Lock-free reads from the tracing threads; writes (a scene
// routed, a shape destroyed) under a mutex, while no kernel traces those scenes.
struct Route {
    std::atomic<const void *> key{nullptr};
    const void *shape = nullptr;
    uint32_t geom_id = 0;
    std::vector<uint32_t> member_geom;  // a group's: each member's index in the scene
};
constexpr int kMaxRoutes = 256;
inline std::array<Route, kMaxRoutes> g_routes;
inline std::atomic<int> g_route_end{0};  // one past the last slot ever used
inline std::mutex g_route_mutex;
// Embree's own entry points by width, for a key not (or no longer) on the route.
inline std::atomic<EntryPoint> g_embree_intersect[17], g_embree_occluded[17];

inline const Route *find(const void *key) {
    const int end = g_route_end.load(std::memory_order_acquire);
    for (int i = 0; i < end; ++i)
        if (g_routes[i].key.load(std::memory_order_acquire) == key)
            return &g_routes[i];
    return nullptr;
}

// Puts (or moves) a scene on the route. An Embree scene's address is reused only once that
// scene is gone: its old slot is taken over. False if every slot is taken.
inline bool add(const void *key, const void *shape, uint32_t geom_id, std::vector<uint32_t> member_geom) {
    std::lock_guard<std::mutex> guard(g_route_mutex);
    Route *slot = nullptr;
    const int end = g_route_end.load(std::memory_order_relaxed);
    for (int i = 0; i < end && !slot; ++i)
        if (g_routes[i].key.load(std::memory_order_relaxed) == key)
            slot = &g_routes[i];
    for (int i = 0; i < end && !slot; ++i)
        if (!g_routes[i].key.load(std::memory_order_relaxed))
            slot = &g_routes[i];
    if (!slot) {
        if (end == kMaxRoutes)
            return false;
        slot = &g_routes[end];
        g_route_end.store(end + 1, std::memory_order_release);
    }
    slot->key.store(nullptr, std::memory_order_relaxed);
    slot->shape = shape;
    slot->geom_id = geom_id;
    slot->member_geom = std::move(member_geom);
    slot->key.store(key, std::memory_order_release);
    return true;
}

// A traced shape is destroyed: its scenes leave the route (a scene holds its shapes, so it is
// being destroyed too; a call that still came would go to Embree's entry point).
inline void remove_shape(const void *shape) {
    std::lock_guard<std::mutex> guard(g_route_mutex);
    const int end = g_route_end.load(std::memory_order_relaxed);
    for (int i = 0; i < end; ++i)
        if (g_routes[i].key.load(std::memory_order_relaxed) && g_routes[i].shape == shape)
            g_routes[i].key.store(nullptr, std::memory_order_release);
}

// The lanes of an Embree call that may hit the shape: valid, and crossing its box within
// [0, tfar]. Embree tested the user primitive's box before calling the shape back; this test
// stands in for it and culls only lanes that miss by a margin (the box grown by 1e-5 of its
// size and of its distance from the origin, the ray's interval by 1e-5 of its length), so it
// never drops a lane the BBH would hit. A lane with a NaN (or infinite) origin or direction is
// kept and left to the BBH. (A direction component 0 in the grown box's plane gives a NaN
// distance there: such a ray runs outside the shape's box, and either outcome of min and max
// is right.)
template <int W> dr::mask_t<dr::Packet<float, W>> lanes_in_box(const int *valid, const float *rays,
                                                                 const BoundingBox<Point<float, 3>> &box) {
    using FloatP = dr::Packet<float, W>;
    float size = 0.f, far_corner = 0.f;
    for (int a = 0; a < 3; ++a) {
        size = std::max(size, box.max[a] - box.min[a]);
        far_corner = std::max({ far_corner, std::abs(box.min[a]), std::abs(box.max[a]) });
    }
    const float margin = 1e-5f * (size + far_corner);
    FloatP near(-std::numeric_limits<float>::infinity()), far(std::numeric_limits<float>::infinity()), sum(0.f);
    for (int a = 0; a < 3; ++a) {
        const FloatP o = dr::load<FloatP>(rays + (OrgX + a) * W), d = dr::load<FloatP>(rays + (DirX + a) * W);
        const FloatP inv = 1.f / d, t0 = (box.min[a] - margin - o) * inv, t1 = (box.max[a] + margin - o) * inv;
        sum += o + d;
        near = dr::maximum(near, dr::minimum(t0, t1));
        far = dr::minimum(far, dr::maximum(t0, t1));
    }
    const FloatP tfar = dr::load<FloatP>(rays + TFar * W);
    const FloatP slack = 1e-5f * dr::minimum(dr::maximum(dr::abs(near), dr::abs(far)), std::numeric_limits<float>::max());
    const auto misses = (near > far + slack) || (far < -slack) || (near > tfar + slack);
    const auto unsure = !dr::isfinite(sum);
    return dr::neq(dr::load<dr::Packet<int32_t, W>>(valid), 0) && (unsure || !misses);
}

// The rays of an Embree call as the core's packet, read in place; `active` the lanes to trace.
template <int W> bbh::RayPacket packet(const float *rays, const dr::mask_t<dr::Packet<float, W>> &lanes,
                                       uint8_t (&active)[W]) {
    using Lanes = RayLanes<dr::Packet<float, W>>;
    Lanes::template lane_bytes<W>(Lanes::mask_bits(lanes), active);
    bbh::RayPacket p;
    p.count = W;
    p.ox = rays + OrgX * W; p.oy = rays + OrgY * W; p.oz = rays + OrgZ * W;
    p.dx = rays + DirX * W; p.dy = rays + DirY * W; p.dz = rays + DirZ * W;
    p.tmax = rays + TFar * W;  // Mitsuba's rays start at tnear = 0
    p.active = active;
    return p;
}

// A column of the rays where `hit`, the old values elsewhere.
template <typename P> void store_where(void *rays, int column, const dr::mask_t<P> &hit, const P &value) {
    P *at = static_cast<P *>(rays) + column;
    dr::store(at, dr::select(hit, value, dr::load<P>(at)));
}

// What both entry points do first: find the scene's route (a scene off it goes to Embree's own
// entry point) and the lanes that may hit its shape.
template <typename Shape, int W> struct RoutedCall {
    const Route *route = nullptr;
    const Shape *shape = nullptr;
    const float *rays = nullptr;
    dr::mask_t<dr::Packet<float, W>> lanes;
    uint8_t active[W];

    // False: the call is done (Embree traced it, or no lane can hit the shape).
    bool begin(const std::atomic<EntryPoint> &embree, const int *valid, void *scene, void *context, void *ray_data) {
        route = find(scene);
        if (!route) {
            embree.load(std::memory_order_relaxed)(valid, scene, context, ray_data);
            return false;
        }
        shape = static_cast<const Shape *>(route->shape);
        rays = static_cast<const float *>(ray_data);
        lanes = lanes_in_box<W>(valid, rays, shape->bbox());
        return dr::any(lanes);
    }
    bbh::RayPacket packet() { return scene_route::packet<W>(rays, lanes, active); }
};

// rtcIntersectW's part on the route: closest hits in the form a bbh shape reads (traced_shape.h:
// the triangle in u, the tag -1 in v) and naming it as Mitsuba names a mesh's hit: geomID the
// shape's index in the scene and primID its triangle. A group's hit names the member and the
// member's triangle, so Mitsuba calls the member's compute_surface_interaction directly (under
// Embree it called the group's, which called the member's: one symbolic call less per hit).
// Misses and inactive lanes keep the fields Dr.Jit set (geomID invalid).
template <typename Shape, int W> void intersect(const int *valid, void *scene, void *context, void *rayhit) {
    using FloatP = dr::Packet<float, W>;
    using Int32P = dr::Packet<int32_t, W>;
    using UInt32P = dr::Packet<uint32_t, W>;
    RoutedCall<Shape, W> call;
    if (!call.begin(g_embree_intersect[W], valid, scene, context, rayhit))
        return;
    const Route *route = call.route;
    const Shape *shape = call.shape;
    alignas(64) float t[W], u[W], v[W];
    alignas(64) int32_t prim[W];
    shape->traced_accel().intersect(call.packet(), bbh::PacketHits{ t, u, v, prim });
    const Int32P k = dr::load<Int32P>(prim);
    const dr::mask_t<Int32P> hit_i = k >= 0;
    const dr::mask_t<FloatP> hit = dr::reinterpret_array<dr::mask_t<FloatP>>(hit_i);
    const dr::mask_t<UInt32P> hit_u = dr::reinterpret_array<dr::mask_t<UInt32P>>(hit_i);
    UInt32P tri(k), geom(route->geom_id);
    if (const uint32_t *member_of = shape->hit_member_table()) {
        const UInt32P index(dr::select(hit_i, k, 0));
        tri = dr::gather<UInt32P>(shape->hit_local_table(), index, hit_u);
        geom = dr::gather<UInt32P>(route->member_geom.data(), dr::gather<UInt32P>(member_of, index, hit_u), hit_u);
    }
    store_where(rayhit, TFar, hit, dr::load<FloatP>(t));
    store_where(rayhit, U, hit, FloatP(tri));
    store_where(rayhit, V, hit, FloatP(-1.f));
    store_where(rayhit, PrimId, hit_u, tri);
    store_where(rayhit, GeomId, hit_u, geom);
    store_where(rayhit, InstId, hit_u, UInt32P(kInvalidGeometry));
}

// rtcOccludedW's part: an occluded lane's tfar becomes -inf, as Embree marks it.
template <typename Shape, int W> void occluded(const int *valid, void *scene, void *context, void *ray) {
    using FloatP = dr::Packet<float, W>;
    using Int32P = dr::Packet<int32_t, W>;
    RoutedCall<Shape, W> call;
    if (!call.begin(g_embree_occluded[W], valid, scene, context, ray))
        return;
    alignas(64) int32_t prim[W];
    call.shape->traced_accel().occluded(call.packet(), prim);
    const dr::mask_t<FloatP> hit = dr::reinterpret_array<dr::mask_t<FloatP>>(dr::load<Int32P>(prim) >= 0);
    store_where(ray, TFar, hit, FloatP(-std::numeric_limits<float>::infinity()));
}

}  // namespace scene_route

NAMESPACE_END(mitsuba)
