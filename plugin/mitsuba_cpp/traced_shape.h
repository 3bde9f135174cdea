// What Embree calls back in a bbh shape: a BBH (bbh::MeshAccel) answering packets of rays
// (llvm variants) or single rays (scalar variants), and, for direct calls outside Embree, whole
// wavefronts. Shared by the bbh shape over one mesh and the group over several (bbh_group.h).
// Part of the bbh shape plugin: compiled with the wheel's ABI flags.
#pragma once
#include <algorithm>
#include <stdexcept>
#include <string>

#include <mitsuba/render/shape.h>

#include "mesh_accel.h"
#include "ray_lanes.h"
#include "scene_route.h"

NAMESPACE_BEGIN(mitsuba)

template <typename Float, typename Spectrum>
class TracedShape : public Shape<Float, Spectrum> {
public:
    MI_IMPORT_BASE(Shape)
    MI_IMPORT_TYPES()
    using typename Base::ScalarIndex;

    // A hit travels back through Embree in prim_uv (Embree keeps only t and prim_uv of a user
    // shape): the triangle in prim_uv.x, and in prim_uv.y a tag that no barycentric takes,
    // -1 - k for member k of a group (bbh_group.h), -1 for a shape over one mesh.
    static constexpr float kTriangleInUvTag = -1.f;
    // ... and the triangle as a float, exact below 2^24: one BBH traces at most that many.
    static constexpr size_t kMaxTriangles = size_t(1) << 24;
    static void check_triangle_count(size_t count) {
        if (count >= kMaxTriangles)
            throw std::invalid_argument(std::to_string(count) + " triangles, more than one bbh shape traces (at most " +
                                        std::to_string(kMaxTriangles - 1) + ": a hit carries its triangle as a float)");
    }

    template <typename FloatP, typename Ray3fP>
    std::tuple<dr::mask_t<FloatP>, FloatP, Point<FloatP, 2>, dr::uint32_array_t<FloatP>, dr::uint32_array_t<FloatP>>
    ray_intersect_preliminary_impl(const Ray3fP &ray, ScalarIndex, dr::mask_t<FloatP> active) const {
        using UInt32P = dr::uint32_array_t<FloatP>;
        const bbh::MeshAccel &bvh = accel();
        RayLanes<FloatP> lanes(ray, active);
        float t[kLanes], u[kLanes], v[kLanes];
        int32_t prim[kLanes];
        FloatP t_out, prim_f, tag;
        if constexpr (RayLanes<FloatP>::Jit) {
            for (size_t begin = 0; begin < lanes.size; begin += kLanes) {
                bbh::RayPacket packet = lanes.packet(begin);
                bvh.intersect(packet, bbh::PacketHits{t, u, v, prim});  // inactive lanes: misses
                lanes.scatter_hits(begin, packet.count, t, prim, m_hit_member, m_hit_local);
            }
            t_out = lanes.template result<FloatP>(RayLanes<FloatP>::T);
            prim_f = lanes.template result<FloatP>(RayLanes<FloatP>::PRIM);
            tag = lanes.template result<FloatP>(RayLanes<FloatP>::TAG);
        } else {  // an Embree packet (at most kLanes) or one ray: one call, its hits in registers
            bvh.intersect(lanes.packet(0), bbh::PacketHits{t, u, v, prim});
            std::tie(t_out, prim_f, tag) = RayLanes<FloatP>::hit_lanes(t, prim, m_hit_member, m_hit_local);
        }
        dr::mask_t<FloatP> valid = active && (prim_f >= 0.f);
        FloatP tri = dr::select(valid, prim_f, 0.f);
        return { valid, dr::select(valid, t_out, dr::Infinity<FloatP>), Point<FloatP, 2>(tri, tag),
                 UInt32P((uint32_t) -1), UInt32P(tri) };
    }

    template <typename FloatP, typename Ray3fP>
    dr::mask_t<FloatP> ray_test_impl(const Ray3fP &ray, ScalarIndex, dr::mask_t<FloatP> active) const {
        const bbh::MeshAccel &bvh = accel();
        RayLanes<FloatP> lanes(ray, active);
        int32_t prim[kLanes];
        if constexpr (RayLanes<FloatP>::Jit) {
            for (size_t begin = 0; begin < lanes.size; begin += kLanes) {
                bbh::RayPacket packet = lanes.packet(begin);
                bvh.occluded(packet, prim);
                for (int i = 0; i < packet.count; ++i)
                    lanes.col[RayLanes<FloatP>::T][begin + i] = prim[i] >= 0 ? 1.f : 0.f;
            }
            return active && (lanes.template result<FloatP>(RayLanes<FloatP>::T) > 0.f);
        } else {  // an Embree packet (at most kLanes) or one ray: one call
            bvh.occluded(lanes.packet(0), prim);
            return active && (FloatP(RayLanes<FloatP>::template load_lanes<dr::int32_array_t<FloatP>>(prim)) >= 0.f);
        }
    }

    MI_SHAPE_DEFINE_RAY_INTERSECT_METHODS()

    // What the scene route (scene_route.h) traces: the BBH and a group's hit tables.
    const bbh::MeshAccel &traced_accel() const { return accel(); }
    const uint32_t *hit_member_table() const { return m_hit_member; }
    const uint32_t *hit_local_table() const { return m_hit_local; }

    ~TracedShape() { scene_route::remove_shape(this); }

protected:
    explicit TracedShape(const Properties &props)
        : Base(props), m_scene_route(props.get<bool>("scene_route", true)) {}

    // Puts the scenes whose only traced geometry is this shape on the scene route
    // (scene_route.h), once their EmbreeAccel is built; called where Mitsuba asks the shape
    // whether its parameters carry gradients (the last step of building a scene, and of each
    // update). Scenes already on it, or with other geometry, are left as they are.
    void take_scene_route() const {
        if constexpr (dr::is_llvm_v<Float>) {
            if (!m_scene_route || this->primitive_count() == 0)
                return;
            using SceneT = Scene<Float, Spectrum>;
            const uint32_t bound = jit_registry_id_bound(SceneT::Variant, SceneT::Domain);
            std::vector<void *> scenes(bound, nullptr);
            if (bound)
                jit_registry_get_pointers(SceneT::Variant, SceneT::Domain, scenes.data());
            for (void *p : scenes)
                if (p)
                    route_scene(static_cast<SceneT *>(static_cast<JitObject<SceneT> *>(p)));
        }
    }

    // The BBH these rays go to.
    virtual const bbh::MeshAccel &accel() const = 0;
    // A group's members, in the order of its hit tables (none for a shape over one mesh).
    virtual std::vector<const Base *> traced_members() const { return {}; }

    // Whether a preliminary intersection is in our form (tagged) rather than Mitsuba's (the
    // triangle in prim_index, barycentrics in prim_uv), which the projective integrators build.
    static Mask is_tagged(const PreliminaryIntersection3f &pi) { return pi.prim_uv.y() <= kTriangleInUvTag; }
    // The triangle of a preliminary intersection in either form.
    static UInt32 hit_triangle(const PreliminaryIntersection3f &pi, Mask tagged) {
        return dr::select(tagged, UInt32(dr::detach(pi.prim_uv.x())), pi.prim_index);
    }

    static constexpr int kLanes = bbh::RayPacket::kMaxLanes;
    bool m_scene_route;  // the "scene_route" parameter
    mutable bool m_on_route = false;  // a scene's rays come straight to this shape (to_string says so)
    // A group's tables from its combined triangle index to the member and the member's own
    // triangle index (null for a shape over one mesh).
    const uint32_t *m_hit_member = nullptr, *m_hit_local = nullptr;

private:
    template <typename SceneT> void route_scene(SceneT *scene) const {
        const auto &shapes = scene->shapes();
        size_t index = shapes.size();
        for (size_t i = 0; i < shapes.size(); ++i) {
            const Base *shape = shapes[i].get();
            if (shape == this)
                index = i;
            else if (shape->primitive_count() > 0 || !dynamic_cast<const TracedShape *>(shape))
                return;  // other geometry: Embree's top level joins it with ours
        }
        if (index == shapes.size() || !scene->shapegroups().empty())
            return;
        auto &embree = scene->*scene_accel_member(SceneAccelMember<Float, Spectrum>{});
        if (!embree.accel || !embree.func_ptr || !embree.occlude_func_ptr || !embree.accel_handle.index() ||
            embree.geometries.size() != shapes.size())
            return;  // not built yet
        scene_route::EntryPoint intersect, occluded;
        const uint32_t width = jit_llvm_vector_width();
        switch (width) {
            case 4: intersect = &scene_route::intersect<TracedShape, 4>; occluded = &scene_route::occluded<TracedShape, 4>; break;
            case 8: intersect = &scene_route::intersect<TracedShape, 8>; occluded = &scene_route::occluded<TracedShape, 8>; break;
            case 16: intersect = &scene_route::intersect<TracedShape, 16>; occluded = &scene_route::occluded<TracedShape, 16>; break;
            default: return;  // Embree's one-ray and 32-lane entry points take other arguments
        }
        if (embree.func_ptr == (void *) intersect)
            return;  // on the route already
        std::vector<uint32_t> member_geom;  // a group's hits name the member (scene_route.h)
        for (const Base *member : traced_members()) {
            auto at = std::find_if(shapes.begin(), shapes.end(), [&](const auto &s) { return s.get() == member; });
            if (at == shapes.end())
                return;  // a member outside the scene: its hits could not name it
            member_geom.push_back(uint32_t(embree.geometries[size_t(at - shapes.begin())]));
        }
        if (!scene_route::add(embree.accel, this, uint32_t(embree.geometries[index]), std::move(member_geom))) {
            Log(Warn, "bbh: %d scenes on the scene route already; this one is traced through Embree",
                scene_route::kMaxRoutes);
            return;
        }
        scene_route::EntryPoint none = nullptr;
        scene_route::g_embree_intersect[width].compare_exchange_strong(none, (scene_route::EntryPoint) embree.func_ptr);
        none = nullptr;
        scene_route::g_embree_occluded[width].compare_exchange_strong(none, (scene_route::EntryPoint) embree.occlude_func_ptr);
        embree.func_ptr = (void *) intersect;
        embree.occlude_func_ptr = (void *) occluded;
        m_on_route = true;
    }
};

NAMESPACE_END(mitsuba)
