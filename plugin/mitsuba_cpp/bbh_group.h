// A group of bbh shapes traced through one BBH over all their triangles.
//
// Embree calls a user shape back for every ray that enters its box; a scene of many meshes,
// each a bbh shape of its own, pays a callback and a traversal from a root for every box a ray
// enters, where Embree, over the same meshes, walks one tree. The group is the one tree: it is
// the only one of them that Embree sees (its members report no primitive), its hits name the
// member and the member's triangle, and the member turns them into its surface interaction, so
// that BSDF, emitter, media, shading, mi.traverse keys and silhouettes stay the member's.
// `bbh render` groups the meshes it wraps (scene_load.py); in XML a group is a bbh shape whose
// nested objects are bbh shapes with group_member = true.
//
// A group pays where rays cross several members' boxes. Where they do not, it costs: Embree
// calls a lone user geometry back for every ray, even one that enters no member's box, and each
// hit takes one more symbolic call. With grouping = "auto" (what `bbh render` asks for) the group
// is formed only if a ray crossing its box would, on average, cross more than one member box
// (boxes_per_ray); otherwise the members are traced on their own and the group is left empty.
// On the plugin benchmark's scenes this picked the faster layout of the two on every one, on
// two of them by less than the noise (README: "Grouping by overlap").
//
// Included by bbh_shape.cpp after BBHShape; part of the bbh shape plugin.
#pragma once
#include <limits>
#include <numeric>

NAMESPACE_BEGIN(mitsuba)

template <typename Float, typename Spectrum>
class BBHGroup final : public TracedShape<Float, Spectrum> {
public:
    MI_IMPORT_BASE(TracedShape, m_shape_type, m_is_instance, mark_dirty, initialize, is_tagged, hit_triangle,
                   m_hit_member, m_hit_local, m_on_route)
    MI_IMPORT_TYPES(ShapePtr)
    using typename Base::ScalarIndex;
    using typename Base::ScalarSize;
    using Member = BBHShape<Float, Spectrum>;

    BBHGroup(const Properties &props) : Base(props) {
        for (auto &prop : props.objects())
            if (Member *member = prop.template try_get<Member>())
                m_members.emplace_back(member);
        if (m_members.empty())
            Throw("bbh group: no member bbh shapes");
        m_params = Member::accel_params(props);
        const std::string grouping = props.get<std::string>("grouping", "always");
        if (grouping != "always" && grouping != "auto")
            Throw("bbh group: grouping must be \"always\" or \"auto\", got \"%s\"", grouping);
        m_boxes_per_ray = boxes_per_ray();
        if (grouping == "auto" && !(m_boxes_per_ray > 1.f)) {
            // Apart, Embree would call back less than once per ray that crosses the group's
            // box; together, once for every such ray (a lone user geometry is not culled by
            // its box), through the larger tree and one more symbolic call per hit.
            m_apart = m_members.size();
            for (auto &m : m_members)
                m->accel();  // built now, as a shape on its own is, not on its first ray
            m_members.clear();
        } else if (HostMeshes host = host_meshes(); host.faces.size() / 3 >= Base::kMaxTriangles) {
            // Hits carry the triangle as an exactly representable float: the members trace
            // themselves instead, each within that limit (checked when they load).
            Log(Warn, "bbh group: %zu triangles in all, too many for one BBH; its %zu members are traced one by one",
                host.faces.size() / 3, m_members.size());
            m_members.clear();
        } else {
            build(host);
            for (auto &m : m_members)
                m->join_group(this);
        }
        m_shape_type = ShapeType::Invalid;  // never si.shape: the members' interactions are
        initialize();
    }

    ScalarBoundingBox3f bbox() const override { return m_bbox; }
    ScalarBoundingBox3f bbox(ScalarIndex) const override { return m_bbox; }
    ScalarSize primitive_count() const override { return m_accel ? 1 : 0; }
    ScalarSize effective_primitive_count() const override { return 0; }  // the members count theirs

    // The member's interaction for the member's triangle (a second-level call, as Mitsuba's
    // shape groups make one). Inside a shapegroup (a group written into one; `bbh render` leaves
    // a shapegroup's meshes ungrouped: on Mitsuba's instancing scene that measured 5-9 % faster
    // than grouping them) the shapegroup makes the first call, so the group answers one level
    // down.
    SurfaceInteraction3f compute_surface_interaction(const Ray3f &ray, const PreliminaryIntersection3f &pi,
                                                     uint32_t ray_flags, uint32_t recursion_depth,
                                                     Mask active) const override {
        MI_MASK_ARGUMENT(active);
        // No hit names a group whose members trace themselves, but symbolic calls trace every
        // shape's code: its empty tables must not be read.
        if (recursion_depth != (m_is_instance ? 1u : 0u) || m_members.empty())
            return dr::zeros<SurfaceInteraction3f>();
        Mask tagged = is_tagged(pi);
        // Our hits name the member in the tag; Mitsuba's form (a triangle of the group as a
        // whole) is looked up in the tables.
        UInt32 combined = hit_triangle(pi, tagged);
        UInt32 member = dr::select(tagged, UInt32(-1.f - dr::detach(pi.prim_uv.y())),
                                   dr::gather<UInt32>(m_member_of_dr, combined, active && !tagged));
        UInt32 local = dr::select(tagged, combined, dr::gather<UInt32>(m_local_of_dr, combined, active && !tagged));
        PreliminaryIntersection3f member_pi = pi;
        member_pi.prim_uv = Point2f(Float(local), Base::kTriangleInUvTag);
        member_pi.prim_index = local;
        const uint32_t member_depth = recursion_depth + 1;
        if constexpr (dr::is_jit_v<Float>) {
            if (m_is_instance) {
                // Under an instance this would be a third nested symbolic call (the scene's over
                // instances, the shapegroup's, this one), and Dr.Jit 1.5.0 recorded none of its
                // targets: every instanced hit came back empty. Each member is called directly
                // instead, masked to its own hits.
                SurfaceInteraction3f si = dr::zeros<SurfaceInteraction3f>();
                for (uint32_t k = 0; k < m_members.size(); ++k) {
                    Mask mine = active && dr::eq(member, k);
                    member_pi.shape = m_members[k].get();
                    si = dr::select(mine, m_members[k]->compute_surface_interaction(ray, member_pi, ray_flags,
                                                                                      member_depth, mine),
                                    si);
                }
                return si;
            }
            member_pi.shape = dr::gather<ShapePtr>(m_members_dr, member, active);
            return member_pi.shape->compute_surface_interaction(ray, member_pi, ray_flags, member_depth, active);
        } else {
            if (!active)
                return dr::zeros<SurfaceInteraction3f>();
            member_pi.shape = m_members[member];
            return m_members[member]->compute_surface_interaction(ray, member_pi, ray_flags, member_depth, active);
        }
    }

    // No keys of its own: the members list theirs.
    void traverse(TraversalCallback *) override {}

    bool parameters_grad_enabled() const override {
        Base::take_scene_route();  // asked once the scene is built (scene_route.h)
        return false;  // the members' silhouettes are sampled
    }

    // A member moved or changed its faces: the combined tree follows (refit or rebuild, as a
    // shape over one mesh does), with the new box.
    void member_changed(bool faces_changed) {
        HostMeshes host = host_meshes();
        if (faces_changed || host.faces.size() != m_member_of.size() * 3) {
            build(host);
            m_last_update = bbh::MeshAccelUpdate{};
            m_last_update.rebuilt = true;
        } else {
            m_last_update = m_accel->update(host.vertices.data(), host.vertices.size() / 3, host.faces.data(),
                                            host.faces.size() / 3, false);
        }
        update_bbox();
        mark_dirty();
    }

    const char *last_update_kind() const {
        return m_last_update.seconds == 0.0 && !m_last_update.rebuilt ? "none"
               : m_last_update.rebuilt                                 ? "rebuilt"
                                                                       : "refitted";
    }

    std::string to_string() const override {
        std::ostringstream oss;
        if (m_apart)
            return tfm::format("BBHGroup[\n  %zu members, each traced on its own (grouping = \"auto\": a ray "
                               "crossing the group's box would cross %.2f of their boxes on average, not more "
                               "than one; decided when the group was built)\n]",
                               m_apart, m_boxes_per_ray);
        oss << "BBHGroup[" << std::endl << "  members = " << m_members.size() << ", triangles = " << m_member_of.size()
            << "," << std::endl << "  builder = \"" << m_params.builder << "\", traversal = \"" << m_params.traversal
            << "\", robust = " << (m_params.robust ? "true" : "false");
        if (m_accel)
            oss << "," << std::endl
                << "  nodes = " << m_accel->node_count() << ", depth = " << m_accel->depth()
                << ", memory = " << m_accel->memory_bytes() << " bytes," << std::endl
                << "  last update = " << last_update_kind() << ", SAH cost = " << m_accel->sah_cost() << ","
                << std::endl << "  scene route = " << (m_on_route ? "taken" : "not taken");
        oss << std::endl << "]";
        return oss.str();
    }

    MI_DECLARE_CLASS(BBHGroup)
    MI_TRAVERSE_CB(Base, m_member_of_dr, m_local_of_dr, m_members_dr)

protected:
    const bbh::MeshAccel &accel() const override { return *m_accel; }
    std::vector<const typename Base::Base *> traced_members() const override {
        return std::vector<const typename Base::Base *>(m_members.begin(), m_members.end());
    }

private:
    // Every member's vertices and faces, one after the other (faces offset to the combined
    // vertex array), and each combined triangle's member and index within it.
    struct HostMeshes {
        std::vector<float> vertices;
        std::vector<uint32_t> faces, member_of, local_of;
    };
    HostMeshes host_meshes() const {
        HostMeshes h;
        for (uint32_t k = 0; k < m_members.size(); ++k) {
            const auto mesh = m_members[k]->host_mesh();
            const uint32_t base = uint32_t(h.vertices.size() / 3);
            h.vertices.insert(h.vertices.end(), mesh.vertices.begin(), mesh.vertices.end());
            for (uint32_t f : mesh.faces) h.faces.push_back(base + f);
            for (uint32_t t = 0; t < mesh.face_count(); ++t) {
                h.member_of.push_back(k);
                h.local_of.push_back(t);
            }
        }
        return h;
    }

    void build(const HostMeshes &host) {
        try {
            m_accel = std::make_unique<bbh::MeshAccel>(host.vertices.data(), host.vertices.size() / 3,
                                                       host.faces.data(), host.faces.size() / 3, m_params);
        } catch (const std::invalid_argument &e) {
            Throw("bbh group: %s", e.what());
        }
        m_member_of = host.member_of;
        m_local_of = host.local_of;
        m_hit_member = m_member_of.data();
        m_hit_local = m_local_of.data();
        m_member_of_dr = dr::load<DynamicBuffer<UInt32>>(m_member_of.data(), m_member_of.size());
        m_local_of_dr = dr::load<DynamicBuffer<UInt32>>(m_local_of.data(), m_local_of.size());
        if constexpr (dr::is_jit_v<Float>) {
            std::vector<const Base *> shapes;
            for (auto &m : m_members) shapes.push_back(m.get());
            m_members_dr = dr::load<DynamicBuffer<ShapePtr>>(shapes.data(), shapes.size());
        }
        update_bbox();
    }

    // The mean number of member boxes that a random line crossing the group's box crosses: by
    // Cauchy's formula a convex body's share of the lines through a body around it is the ratio
    // of their surface areas, so the members' areas summed over the group box's area. It is what
    // Embree would call back per such ray if the members stood apart (a group: one call).
    float boxes_per_ray() const {
        ScalarBoundingBox3f all;
        float apart = 0.f;
        for (auto &m : m_members) {
            const ScalarBoundingBox3f b = m->bbox();
            all.expand(b);
            apart += b.surface_area();
        }
        const float together = all.surface_area();
        return together > 0.f ? apart / together : std::numeric_limits<float>::infinity();
    }

    void update_bbox() {
        m_bbox = ScalarBoundingBox3f();
        for (auto &m : m_members)
            m_bbox.expand(m->bbox());
    }

    std::vector<ref<Member>> m_members;  // in the scene's shapes too
    bbh::MeshAccelParams m_params;
    std::unique_ptr<bbh::MeshAccel> m_accel;
    bbh::MeshAccelUpdate m_last_update;
    std::vector<uint32_t> m_member_of, m_local_of;
    DynamicBuffer<UInt32> m_member_of_dr, m_local_of_dr;
    DynamicBuffer<ShapePtr> m_members_dr;
    ScalarBoundingBox3f m_bbox;
    float m_boxes_per_ray = 0.f;  // boxes_per_ray() when built
    size_t m_apart = 0;           // grouping = "auto" found these members better traced apart
};

NAMESPACE_END(mitsuba)
