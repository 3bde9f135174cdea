// The `bbh` Mitsuba shape: one triangle mesh traced through the project's BBH core, a drop-in
// for the mesh it wraps.
//
// Embree, Mitsuba's own accelerator, sees this shape as one user-geometry primitive bounded by
// the mesh's box and calls back into it with packets of rays (llvm variants) or single rays
// (scalar variants); the BBH core answers them. Everything else is the wrapped mesh's, asked
// through this shape: shading (normals, uv, dp_du/dp_dv, attributes), area-emitter sampling,
// its parameters under mi.traverse, and the silhouette machinery of the projective integrators.
//
// This translation unit is compiled with the wheel's ABI flags (plugin.cmake); the core is
// reached only through mesh_accel.h, whose interface holds no Mitsuba or Dr.Jit types.
#include <mitsuba/core/plugin.h>
#include <mitsuba/core/properties.h>
#include <mitsuba/render/mesh.h>
#include <mitsuba/render/shape.h>

#include <algorithm>
#include <atomic>
#include <memory>
#include <stdexcept>
#include <unordered_map>
#include <variant>
#include <vector>

#include <mutex>

#include "mesh_accel.h"
#include "mesh_parameters.h"
#include "traced_shape.h"

NAMESPACE_BEGIN(mitsuba)

/**!

.. _shape-bbh:

BBH-traced mesh (:monosp:`bbh`)
-------------------------------

.. pluginparameters::

 * - (nested mesh)
   - |shape|
   - The mesh to trace: a nested ``ply``, ``obj``, ``serialized``, ``rectangle``, ``cube`` ...
     shape. Several nested meshes are merged into one (they must share one BSDF object).
 * - filename
   - |string|
   - Instead of a nested mesh: a ``.ply``, ``.obj`` or ``.serialized`` file, loaded by Mitsuba's
     own loader with this shape's ``to_world``, ``face_normals`` and ``flip_normals``.
 * - builder
   - |string|
   - ``sah`` (binned surface-area heuristic), ``sbvh`` (binned SAH with spatial splits: for meshes
     whose long triangles cross many small ones) or ``median`` (the reference article's). (Default: ``sah``)
 * - traversal
   - |string|
   - ``wide8`` (8-wide nodes, AVX2/AVX-512), ``wide``, ``ordered``, ``dirheur``, ``cutoff`` or
     ``baseline``. (Default: ``wide8``)
 * - leaf_size
   - |int|
   - Largest leaf (sah) or split threshold (median), 1 to 1024. (Default: 8 for sah and sbvh, 1 for median)
 * - robust
   - |bool|
   - Watertight triangle test and conservative box tests. (Default: |false|)
 * - counters
   - |bool|
   - Count box and triangle tests; the totals are logged when the shape is destroyed. (Default: |false|)
 * - rebuild_threshold
   - |float|
   - After an edit of ``vertex_positions`` the tree is refitted (same structure, boxes recomputed
     bottom up); it is rebuilt instead when the refitted tree's SAH cost exceeds this multiple
     of its cost when built. Edits of ``faces`` always rebuild. (Default: 1.5)
 * - vertex_positions, faces, vertex_normals, vertex_texcoords, (mesh attributes)
   - |tensor|
   - The wrapped mesh's buffers, under this shape's id (``obj.vertex_positions`` for a shape with
     id ``obj``, as Mitsuba's mesh would list them).
   - |exposed|, |differentiable|, |discontinuous| (as for a mesh)
 * - silhouette_sampling_weight
   - |float|
   - Weight of this shape when sampling silhouettes in the scene. (Default: 1)
   - |exposed|
 * - group_member
   - |bool|
   - The shape is traced by a group (a ``bbh`` shape whose nested objects are ``bbh`` shapes,
     ``bbh_group.h``): one BBH over all its members' triangles, the only one Embree calls back.
     ``bbh render`` groups the meshes it wraps this way. A member builds a BBH of its own only
     if it is traced on its own. (Default: |false|)
 * - scene_route
   - |bool|
   - Where this shape is a scene's only traced geometry (one group over all its meshes, or a
     lone shape, and no other shape), llvm variants trace the scene's rays straight through its
     BBH instead of through Embree's top level and callback (``scene_route.h``); the hits are the
     same. Scenes with other shapes keep Embree. (Default: |true|)
 * - grouping
   - |string|
   - On a group: ``always`` traces its members through one BBH; ``auto`` does so only where a
     ray crossing the group's box would cross more than one member's box on average (the
     members' box surface areas summed, over the group box's), and otherwise leaves each member
     to trace itself. ``bbh render`` asks for ``auto`` where the scene holds other geometry and
     for ``always`` where the group is the scene's only traced shape (``scene_route``: no
     callback per member box to save). (Default: ``always``)

BSDF, area emitter and media are declared on the ``bbh`` shape (an emitter on the nested mesh is
refused: Mitsuba would never sample it). The nested mesh is not part of the scene: Embree sees
one user-geometry primitive per ``bbh`` shape.

Of the virtual functions of ``Shape`` that ``Mesh`` implements, these are forwarded to the
wrapped mesh: ``bbox``, ``surface_area``, ``sample_position``, ``pdf_position``,
``compute_surface_interaction`` (``RayFlags`` such as ``FollowShape`` and ``DetachShape`` act as on
the mesh), ``has_attribute``, ``eval_attribute``, ``eval_attribute_1``, ``eval_attribute_3``,
``eval_parameterization``, ``sample_silhouette``, ``invert_silhouette_sample``,
``differential_motion``, ``primitive_silhouette_projection``, ``precompute_silhouette``,
``sample_precomputed_silhouette``, ``has_flipped_normals``, ``remove_attribute``, ``set_bsdf`` (the
mesh keeps the shape's BSDF, whose flags its silhouette sampling reads), ``parameters_grad_enabled``,
``traverse`` and ``parameters_changed`` (then the tree is refitted or rebuilt). Silhouette samples
and surface interactions name this shape, not the mesh. Deliberately different: ``primitive_count``
is 1 (``effective_primitive_count`` is the triangle count) and ``describe`` is ``Shape``'s (a
custom bounding-box shape), since Embree must call the BBH back instead of tracing the triangles
itself. ``shape_type`` is ``Mesh`` so that the projective integrators project silhouettes as on a
mesh; ``is_mesh()`` is true, but the object is no ``mi.Mesh``.

Raw preliminary intersections: Embree keeps only ``t`` and ``prim_uv`` of a user shape, so
``scene.ray_intersect_preliminary`` reports ``prim_index`` 0 and carries the triangle in
``prim_uv.x`` with ``prim_uv.y`` = -1. On the scene route (``scene_route``) the hit names the
shape (a group's: the member) and its triangle in ``prim_index`` as well, ``prim_uv`` as before. ``compute_surface_interaction`` takes either that form or
Mitsuba's own (``prim_index`` the triangle, ``prim_uv`` its barycentrics), which the projective
integrators build themselves.

Only the scalar and llvm variants: Mitsuba's OptiX pipeline cannot call a custom shape, so cuda
variants render through the project's ``bbh_*`` integrators.
*/

template <typename Float, typename Spectrum> class BBHGroup;

template <typename Float, typename Spectrum>
class BBHShape final : public TracedShape<Float, Spectrum> {
public:
    MI_IMPORT_BASE(TracedShape, m_to_world, m_is_instance, m_bsdf, m_emitter, m_interior_medium, m_exterior_medium,
                   m_shape_type, m_discontinuity_types, initialize, mark_dirty, is_tagged, hit_triangle, m_on_route)
    MI_IMPORT_TYPES(Mesh, BSDF, Medium)
    using typename Base::ScalarIndex;
    using typename Base::ScalarSize;
    using Index = typename Base::Index;
    using Group = BBHGroup<Float, Spectrum>;
    friend Group;

    BBHShape(const Properties &props) : Base(props) {
        m_mesh = nested_or_loaded_mesh(props);
        adopt_mesh_materials(props);
        m_params = accel_params(props);
        // As on the mesh: the projective integrators dispatch on the type and sample the
        // discontinuities it declares (its perimeter).
        m_shape_type = ShapeType::Mesh;
        m_discontinuity_types = m_mesh->silhouette_discontinuity_types();
        record_attribute_sizes();
        // A member of a group (bbh_group.h) is traced by the group's BBH: its own is built only
        // if it is traced on its own.
        if (!props.get<bool>("group_member", false))
            accel();
        else
            check_mesh_for_the_core();
        initialize();
    }

    // ------------------------------------------------------------------ geometry
    ScalarBoundingBox3f bbox() const override { return m_mesh->bbox(); }
    ScalarBoundingBox3f bbox(ScalarIndex) const override { return m_mesh->bbox(); }
    // A group's member offers Embree nothing to call back: the group traces its triangles.
    ScalarSize primitive_count() const override { return m_group ? 0 : 1; }
    ScalarSize effective_primitive_count() const override { return m_mesh->face_count(); }
    Float surface_area() const override { return m_mesh->surface_area(); }
    bool has_flipped_normals() const override { return m_mesh->has_flipped_normals(); }

    // Area emitters sample the mesh's surface (the mesh keeps its own area distribution).
    PositionSample3f sample_position(Float time, const Point2f &sample, Mask active) const override {
        return m_mesh->sample_position(time, sample, active);
    }
    Float pdf_position(const PositionSample3f &ps, Mask active) const override {
        return m_mesh->pdf_position(ps, active);
    }
    // Spatially varying area emitters map their texture's uv onto the surface.
    SurfaceInteraction3f eval_parameterization(const Point2f &uv, uint32_t ray_flags, Mask active) const override {
        SurfaceInteraction3f si = m_mesh->eval_parameterization(uv, ray_flags, active);
        si.shape = this;
        return si;
    }

    // ------------------------------------------------------------------ ray tracing
    SurfaceInteraction3f compute_surface_interaction(const Ray3f &ray, const PreliminaryIntersection3f &pi,
                                                     uint32_t ray_flags, uint32_t recursion_depth,
                                                     Mask active) const override {
        MI_MASK_ARGUMENT(active);
        // A group hands its hits on one level down; instances may too.
        if (!m_is_instance && recursion_depth > (m_group ? 1u : 0u))
            return dr::zeros<SurfaceInteraction3f>();

        // Ours (through Embree): the triangle in prim_uv.x, its barycentrics rebuilt from the
        // ray (Moller-Trumbore's u, v without the range tests: the hit is already decided),
        // detached as Embree's are for a mesh: the mesh itself re-intersects the triangle where
        // the geometry or the ray carry gradients. Mitsuba's form (the projective integrators
        // build it): the triangle in prim_index, barycentrics in prim_uv.
        Mask tagged = is_tagged(pi);
        UInt32 tri = hit_triangle(pi, tagged);
        Vector3u fi = m_mesh->face_indices(tri, active);
        Point3f p0 = dr::detach(m_mesh->vertex_position(fi[0], active)),
                p1 = dr::detach(m_mesh->vertex_position(fi[1], active)),
                p2 = dr::detach(m_mesh->vertex_position(fi[2], active));
        Vector3f d = dr::detach(ray.d);
        Vector3f e1 = p1 - p0, e2 = p2 - p0, pv = dr::cross(d, e2), tv = dr::detach(ray.o) - p0,
                 qv = dr::cross(tv, e1);
        Float inv_det = dr::rcp(dr::dot(e1, pv));

        PreliminaryIntersection3f mesh_pi = pi;
        mesh_pi.prim_index = tri;
        mesh_pi.prim_uv = dr::select(tagged, Point2f(dr::dot(tv, pv) * inv_det, dr::dot(d, qv) * inv_det), pi.prim_uv);
        mesh_pi.shape = m_mesh.get();
        SurfaceInteraction3f si = m_mesh->compute_surface_interaction(ray, mesh_pi, ray_flags, 0, active);
        si.shape = this;  // BSDF, emitter and media are this shape's
        return si;
    }

    // ------------------------------------------------------------------ attributes
    // The mesh's attributes (vertex colours, ...) are the mesh's; textures declared on this
    // shape are this shape's.
    Mask has_attribute(std::string_view name, Mask active) const override {
        return is_mesh_attribute(name) ? m_mesh->has_attribute(name, active) : Base::has_attribute(name, active);
    }
    UnpolarizedSpectrum eval_attribute(std::string_view name, const SurfaceInteraction3f &si,
                                       Mask active) const override {
        return is_mesh_attribute(name) ? m_mesh->eval_attribute(name, si, active)
                                       : Base::eval_attribute(name, si, active);
    }
    Float eval_attribute_1(std::string_view name, const SurfaceInteraction3f &si, Mask active) const override {
        return is_mesh_attribute(name) ? m_mesh->eval_attribute_1(name, si, active)
                                       : Base::eval_attribute_1(name, si, active);
    }
    Color3f eval_attribute_3(std::string_view name, const SurfaceInteraction3f &si, Mask active) const override {
        return is_mesh_attribute(name) ? m_mesh->eval_attribute_3(name, si, active)
                                       : Base::eval_attribute_3(name, si, active);
    }
    void remove_attribute(std::string_view name) override {
        if (is_mesh_attribute(name)) {
            m_mesh->remove_attribute(name);
            m_attribute_sizes.erase(std::string(name));
        } else {
            Base::remove_attribute(name);
        }
    }

    // ------------------------------------------------------------------ silhouettes
    // The projective integrators sample and project the mesh's silhouette; every sample names
    // this shape, whose BSDF, emitter and sampling weight the integrators then read.
    SilhouetteSample3f sample_silhouette(const Point3f &sample, uint32_t flags, Mask active) const override {
        return ours(m_mesh->sample_silhouette(sample, flags, active));
    }
    Point3f invert_silhouette_sample(const SilhouetteSample3f &ss, Mask active) const override {
        return m_mesh->invert_silhouette_sample(ss, active);
    }
    Point3f differential_motion(const SurfaceInteraction3f &si, Mask active) const override {
        return m_mesh->differential_motion(si, active);
    }
    SilhouetteSample3f primitive_silhouette_projection(const Point3f &viewpoint, const SurfaceInteraction3f &si,
                                                       uint32_t flags, Float sample, Mask active) const override {
        return ours(m_mesh->primitive_silhouette_projection(viewpoint, si, flags, sample, active));
    }
    std::tuple<DynamicBuffer<UInt32>, DynamicBuffer<Float>>
    precompute_silhouette(const ScalarPoint3f &viewpoint) const override {
        return m_mesh->precompute_silhouette(viewpoint);
    }
    SilhouetteSample3f sample_precomputed_silhouette(const Point3f &viewpoint, Index sample1, Float sample2,
                                                     Mask active) const override {
        return ours(m_mesh->sample_precomputed_silhouette(viewpoint, sample1, sample2, active));
    }
    bool parameters_grad_enabled() const override {
        Base::take_scene_route();  // asked once the scene is built (scene_route.h)
        return m_mesh->parameters_grad_enabled();
    }

    // The mesh's silhouette sampling reads its BSDF's flags: it keeps this shape's BSDF.
    void set_bsdf(BSDF *bsdf) override {
        Base::set_bsdf(bsdf);
        m_mesh->set_bsdf(bsdf);
    }

    // ------------------------------------------------------------------ parameters
    void traverse(TraversalCallback *cb) override {
        Base::traverse(cb);
        MeshParameters forward(cb);
        m_mesh->traverse(&forward);
    }

    // Edits of the mesh's keys go to the mesh (its box, normals, area distribution, silhouette
    // tables; a rectangle's to_world moves its vertices), then the tree follows the geometry:
    // refitted for new positions, rebuilt for new faces (or when the refit's cost grew past
    // rebuild_threshold). Marked dirty, the shape is then given to Embree again by the scene,
    // with its new box. Sizes and face indices are checked first: the mesh would read past its
    // buffers.
    void parameters_changed(const std::vector<std::string> &keys = {}) override {
        const std::vector<std::string> names = mesh_parameter_names();
        std::vector<std::string> mesh_keys;
        for (const std::string &key : keys)
            if (std::find(names.begin(), names.end(), key) != names.end())
                mesh_keys.push_back(key);
        if (keys.empty() || !mesh_keys.empty()) {
            auto edited = [&](std::string_view name) {
                return keys.empty() || std::find(mesh_keys.begin(), mesh_keys.end(), name) != mesh_keys.end();
            };
            // Any key but the shading buffers may move vertices (to_world of a rectangle, ...).
            std::string geometry_key;
            for (const std::string &key : keys.empty() ? names : mesh_keys)
                if (key != "vertex_normals" && key != "vertex_texcoords" && !is_mesh_attribute(key) &&
                    (geometry_key.empty() || key == "vertex_positions"))
                    geometry_key = key;
            check_buffer_sizes(keys.empty() ? names : mesh_keys);
            if (edited("faces")) {
                const HostMesh host = host_mesh();
                checked("faces", [&] {
                    Base::check_triangle_count(host.face_count());
                    bbh::check_faces(host.faces.data(), host.face_count(), host.vertex_count());
                });
            }
            m_mesh->parameters_changed(mesh_keys);
            if (!geometry_key.empty()) {
                const HostMesh host = host_mesh();
                checked(geometry_key, [&] {
                    if (m_accel)
                        m_last_update = m_accel->update(host.vertices.data(), host.vertex_count(), host.faces.data(),
                                                        host.face_count(), edited("faces"));
                    else
                        bbh::check_vertices(host.vertices.data(), host.vertex_count());
                });
                if (m_group)
                    m_group->member_changed(edited("faces"));
                mark_dirty();
            }
            record_attribute_sizes();
        }
        Base::parameters_changed(keys);
    }

    std::string to_string() const override {
        std::ostringstream oss;
        oss << "BBHShape[" << std::endl
            << "  mesh = " << m_mesh->id() << " (" << m_mesh->face_count() << " triangles)," << std::endl
            << "  builder = \"" << m_params.builder << "\", traversal = \"" << m_params.traversal
            << "\", robust = " << (m_params.robust ? "true" : "false") << "," << std::endl
            << "  group = " << (m_group ? "yes (traced by the group's BBH)" : "no") << "," << std::endl;
        if (m_accel)
            oss << "  nodes = " << m_accel->node_count() << ", depth = " << m_accel->depth()
                << ", memory = " << m_accel->memory_bytes() << " bytes," << std::endl
                << "  last update = "
                << (m_last_update.seconds == 0.0 ? "none" : m_last_update.rebuilt ? "rebuilt" : "refitted")
                << ", SAH cost = " << m_accel->sah_cost() << "," << std::endl
                << "  scene route = " << (m_on_route ? "taken" : "not taken") << std::endl;
        else
            oss << "  own BBH = not built (never traced on its own)" << std::endl;
        if (m_group)
            oss << "  group's last update = " << m_group->last_update_kind() << std::endl;
        oss << "]";
        return oss.str();
    }

    ~BBHShape() {
        if (m_params.counters && m_accel) {
            bbh::MeshAccelStats s = m_accel->stats();
            if (s.rays)
                Log(Info, "bbh shape \"%s\": %llu rays, %.2f box tests and %.2f triangle tests per ray",
                    m_mesh->id(), (unsigned long long) s.rays, double(s.box_tests) / s.rays,
                    double(s.tri_tests) / s.rays);
        }
    }

    MI_DECLARE_CLASS(BBHShape)
    MI_TRAVERSE_CB(Base, m_mesh)

protected:
    // Its own BBH, built on first use (a group's member is traced by the group's).
    const bbh::MeshAccel &accel() const override {
        // Every Embree callback asks: once built, one atomic load (std::call_once costs a
        // thread-local lookup and a pthread_once per call, measurable on short packets).
        if (const bbh::MeshAccel *built = m_accel_built.load(std::memory_order_acquire))
            return *built;
        std::call_once(m_accel_once, [this] {
            const HostMesh host = host_mesh();
            try {
                Base::check_triangle_count(host.face_count());
                m_accel = std::make_unique<bbh::MeshAccel>(host.vertices.data(), host.vertex_count(), host.faces.data(),
                                                           host.face_count(), m_params);
                m_accel_built.store(m_accel.get(), std::memory_order_release);
            } catch (const std::invalid_argument &e) {
                Throw("bbh shape \"%s\": %s", m_mesh->id(), e.what());
            }
        });
        return *m_accel;
    }

private:
    // What accel() would refuse, refused when a member is loaded (its BBH may be built later,
    // inside Embree's callbacks, which must not throw).
    void check_mesh_for_the_core() const {
        const HostMesh host = host_mesh();
        try {
            Base::check_triangle_count(host.face_count());
            bbh::check_vertices(host.vertices.data(), host.vertex_count());
            bbh::check_faces(host.faces.data(), host.face_count(), host.vertex_count());
        } catch (const std::invalid_argument &e) {
            Throw("bbh shape \"%s\": %s", m_mesh->id(), e.what());
        }
    }

    // Called by the group that traces this shape's triangles (bbh_group.h).
    void join_group(Group *group) { m_group = group; }
    const Mesh *mesh() const { return m_mesh.get(); }

    SilhouetteSample3f ours(SilhouetteSample3f ss) const {
        ss.shape = this;
        return ss;
    }

    // The mesh's buffers in host memory, as the core takes them.
    struct HostMesh {
        std::vector<float> vertices;
        std::vector<uint32_t> faces;
        size_t vertex_count() const { return vertices.size() / 3; }
        size_t face_count() const { return faces.size() / 3; }
    };
    HostMesh host_mesh() const {
        HostMesh h;
        const auto &positions = m_mesh->vertex_positions_buffer();
        const auto &faces = m_mesh->faces_buffer();
        h.vertices.resize(dr::width(positions) / 3 * 3);
        h.faces.resize(dr::width(faces) / 3 * 3);
        if (!h.vertices.empty()) dr::store(h.vertices.data(), dr::detach(positions));
        if (!h.faces.empty()) dr::store(h.faces.data(), faces);
        return h;
    }

    // Runs f, giving a core error (a bad vertex or face) the key the user edited.
    template <typename F> void checked(std::string_view key, F &&f) const {
        try {
            f();
        } catch (const std::invalid_argument &e) {
            Throw("%s: %s", key_name(key), e.what());
        }
    }

    // The key as mi.traverse lists it: the shape's id, a dot, the mesh's parameter.
    std::string key_name(std::string_view name) const {
        const std::string id(this->id());
        return id.empty() ? std::string(name) : id + "." + std::string(name);
    }

    // Every name Mesh::traverse puts (MeshParameters without a callback only lists them).
    std::vector<std::string> mesh_parameter_names() const {
        MeshParameters names;
        const_cast<Mesh *>(m_mesh.get())->traverse(&names);
        return names.names();
    }
    static bool is_standard_buffer(std::string_view name) {
        return name == "faces" || name == "vertex_positions" || name == "vertex_normals" || name == "vertex_texcoords";
    }
    bool is_mesh_attribute(std::string_view name) const { return m_attribute_sizes.count(std::string(name)) != 0; }

    // Values per vertex (or per face) of each mesh attribute (vertex_* and face_* buffers beside
    // the standard ones), to check the length of an edit.
    void record_attribute_sizes() {
        m_attribute_sizes.clear();
        for (const std::string &name : mesh_parameter_names()) {
            const bool attribute = name.rfind("vertex_", 0) == 0 || name.rfind("face_", 0) == 0;
            if (!attribute || is_standard_buffer(name)) continue;
            const bool per_face = name.rfind("face_", 0) == 0;
            const size_t count = per_face ? m_mesh->face_count() : m_mesh->vertex_count();
            const size_t size = dr::width(m_mesh->attribute_buffer(name));
            m_attribute_sizes[name] = { count ? size / count : 0, per_face };
        }
    }

    // A wrong length would make the mesh read past its buffers, or reset them silently.
    void check_buffer_sizes(const std::vector<std::string> &keys) {
        const size_t positions = dr::width(m_mesh->vertex_positions_buffer()), vertices = positions / 3;
        for (const std::string &key : keys) {
            size_t size = 0, per = 0, count = vertices;
            bool may_be_empty = false;
            if (key == "vertex_positions") {
                size = positions; per = 3; count = 0;
            } else if (key == "faces") {
                size = dr::width(m_mesh->faces_buffer()); per = 3; count = 0;
            } else if (key == "vertex_normals") {
                size = dr::width(m_mesh->vertex_normals_buffer()); per = 3; may_be_empty = true;
            } else if (key == "vertex_texcoords") {
                size = dr::width(m_mesh->vertex_texcoords_buffer()); per = 2; may_be_empty = true;
            } else if (auto it = m_attribute_sizes.find(key); it != m_attribute_sizes.end()) {
                size = dr::width(m_mesh->attribute_buffer(key));
                per = it->second.per_element;
                if (it->second.per_face) count = dr::width(m_mesh->faces_buffer()) / 3;
            } else {
                continue;
            }
            if (count == 0) {  // positions and faces: whole records
                if (size % per != 0)
                    Throw("%s: %zu values, not a multiple of %zu", key_name(key), size, per);
            } else if (!(may_be_empty && size == 0) && size != per * count) {
                const bool per_vertex = count == vertices;
                Throw("%s: %zu values, expected %zu (%zu per %s, %zu %s)", key_name(key), size, per * count, per,
                      per_vertex ? "vertex" : "face", count, per_vertex ? "vertices" : "faces");
            }
        }
    }

    // The shape's parameters, as the table of them (bbh::kMeshAccelParams, mesh_accel.h) names
    // them; one the scene leaves out keeps MeshAccelParams' default.
    static bbh::MeshAccelParams accel_params(const Properties &props) {
        bbh::MeshAccelParams p;
        for (const bbh::MeshAccelParam &param : bbh::kMeshAccelParams)
            std::visit([&](auto field) { read_param(props, param.name, p.*field); }, param.field);
        return p;
    }

    // One reader per kind of field in bbh::kMeshAccelParams.
    static void read_param(const Properties &props, const char *name, std::string &value) {
        value = props.get<std::string>(name, value);
    }
    static void read_param(const Properties &props, const char *name, bool &value) {
        value = props.get<bool>(name, value);
    }
    static void read_param(const Properties &props, const char *name, double &value) {
        value = props.get<ScalarFloat>(name, (ScalarFloat) value);
    }
    // The one integer, leaf_size: checked here so that the message names the shape (the core
    // reads 0 as the builder's default, which a scene gets by leaving the parameter out).
    static void read_param(const Properties &props, const char *name, int64_t &value) {
        if (!props.has_property(name))
            return;
        const int64_t given = props.get<int64_t>(name);
        if (given < 1 || given > bbh::MeshAccelParams::kMaxLeafSize)
            Throw("bbh shape: %s must be between 1 and %lld, got %lld", name,
                  (long long) bbh::MeshAccelParams::kMaxLeafSize, (long long) given);
        value = given;
    }

    // The mesh: a nested mesh child, or `filename` loaded by Mitsuba's own loaders with this
    // shape's to_world, face_normals and flip_normals.
    // Several nested meshes are merged into one (Mesh::merge, as Mitsuba's own `merge` does for
    // meshes sharing a BSDF), so one BBH serves them all.
    ref<Mesh> nested_or_loaded_mesh(const Properties &props) {
        ref<Mesh> nested;
        for (auto &prop : props.objects()) {
            if (Mesh *mesh = prop.template try_get<Mesh>()) {
                if (mesh->emitter())
                    Throw("bbh shape: declare the area emitter on the bbh shape, not on its nested mesh "
                          "\"%s\" (an emitter attached to the nested mesh would never be sampled)", mesh->id());
                if (!nested) {
                    nested = mesh;
                    continue;
                }
                try {
                    nested = nested->merge(mesh);
                } catch (const std::exception &) {
                    Throw("bbh shape: cannot merge nested mesh \"%s\" with \"%s\": meshes in one bbh shape "
                          "must share one BSDF object (a <ref>) and have the same vertex attributes",
                          mesh->id(), nested->id());
                }
                if (nested.get() != mesh)
                    nested->recompute_bbox();  // merge() keeps the first part's box
            }
        }
        const bool has_file = props.has_property("filename");
        if (nested && has_file)
            Throw("bbh shape: give either a nested mesh or \"filename\", not both");
        if (nested) {
            for (const char *name : { "to_world", "face_normals", "flip_normals" })
                if (props.has_property(name))
                    Throw("bbh shape: \"%s\" belongs on the nested mesh when the bbh shape wraps one", name);
            return nested;
        }
        if (!has_file)
            Throw("bbh shape: needs a nested mesh (ply, obj, serialized, ...) or a \"filename\"");

        const std::string filename = props.get<std::string>("filename");
        std::string ext = filename.substr(std::min(filename.size(), filename.find_last_of('.') + 1));
        std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return (char) std::tolower(c); });
        if (ext != "ply" && ext != "obj" && ext != "serialized")
            Throw("bbh shape: \"filename\" must name a .ply, .obj or .serialized file, got \"%s\"", filename);
        Properties mesh_props(ext);
        mesh_props.set("filename", filename);
        mesh_props.set("to_world", m_to_world.scalar());
        if (props.has_property("face_normals"))
            mesh_props.set("face_normals", props.get<bool>("face_normals"));
        if (props.has_property("flip_normals"))
            mesh_props.set("flip_normals", props.get<bool>("flip_normals"));
        mesh_props.set_id(props.id().empty() ? filename : std::string(props.id()));
        return PluginManager::instance()->create_object<Mesh>(mesh_props);
    }

    // A BSDF or medium declared on the nested mesh serves this shape unless it has its own. An
    // emitting bbh shape keeps its own default BSDF: Mitsuba makes that one black for emitters,
    // while the nested mesh (not emitting) got a grey one.
    void adopt_mesh_materials(const Properties &props) {
        bool own_bsdf = false;
        for (auto &prop : props.objects())
            own_bsdf |= prop.template try_get<BSDF>() != nullptr;
        if (!own_bsdf && !m_emitter && m_mesh->bsdf())
            m_bsdf = m_mesh->bsdf();
        // Shape's medium getters are const; the mesh is ours, so taking a reference is fine.
        if (!m_interior_medium && m_mesh->interior_medium())
            m_interior_medium = const_cast<Medium *>(m_mesh->interior_medium());
        if (!m_exterior_medium && m_mesh->exterior_medium())
            m_exterior_medium = const_cast<Medium *>(m_mesh->exterior_medium());
        m_mesh->set_bsdf(m_bsdf.get());  // its silhouette tables read the BSDF's flags
    }

    struct AttributeSize {
        size_t per_element;
        bool per_face;
    };

    ref<Mesh> m_mesh;
    bbh::MeshAccelParams m_params;
    mutable std::unique_ptr<bbh::MeshAccel> m_accel;
    mutable std::once_flag m_accel_once;
    mutable std::atomic<const bbh::MeshAccel *> m_accel_built{nullptr};  // m_accel once built
    Group *m_group = nullptr;
    bbh::MeshAccelUpdate m_last_update;
    std::unordered_map<std::string, AttributeSize> m_attribute_sizes;  // the mesh's attributes
};

NAMESPACE_END(mitsuba)

#include "bbh_group.h"

NAMESPACE_BEGIN(mitsuba)

// Registered for the CPU variants only. Mitsuba's OptiX pipeline builds hit programs for its
// own shape types alone, so a cuda variant gets an error that points at the route that works.
template <typename Float, typename Spectrum>
ref<Object> make_bbh_shape(void *, const Properties &props) {
    // A bbh shape whose nested objects are bbh shapes is a group of them (bbh_group.h).
    for (auto &prop : props.objects())
        if (prop.template try_get<BBHShape<Float, Spectrum>>())
            return new BBHGroup<Float, Spectrum>(props);
    return new BBHShape<Float, Spectrum>(props);
}

ref<Object> refuse_cuda(void *, const Properties &) {
    Throw("the bbh shape runs in the scalar_* and llvm_* variants only: Mitsuba's OptiX pipeline "
          "cannot call a custom shape. On cuda variants render through the bbh_* integrators "
          "(`bbh render --variant cuda_ad_rgb ...` uses them).");
}

using LLVMFloat = dr::DiffArray<JitBackend::LLVM, float>;

// The scene route's access to Scene::m_accel (scene_route.h), for the llvm variants.
template struct SceneAccelMemberOf<SceneAccelMember<LLVMFloat, Color<LLVMFloat, 3>>,
                                   &Scene<LLVMFloat, Color<LLVMFloat, 3>>::m_accel>;
template struct SceneAccelMemberOf<SceneAccelMember<LLVMFloat, Color<LLVMFloat, 1>>,
                                   &Scene<LLVMFloat, Color<LLVMFloat, 1>>::m_accel>;
template struct SceneAccelMemberOf<SceneAccelMember<LLVMFloat, MuellerMatrix<Color<LLVMFloat, 1>>>,
                                   &Scene<LLVMFloat, MuellerMatrix<Color<LLVMFloat, 1>>>::m_accel>;
template struct SceneAccelMemberOf<SceneAccelMember<LLVMFloat, Spectrum<LLVMFloat, 4>>,
                                   &Scene<LLVMFloat, Spectrum<LLVMFloat, 4>>::m_accel>;
template struct SceneAccelMemberOf<SceneAccelMember<LLVMFloat, MuellerMatrix<Spectrum<LLVMFloat, 4>>>,
                                   &Scene<LLVMFloat, MuellerMatrix<Spectrum<LLVMFloat, 4>>>::m_accel>;

extern "C" MI_EXPORT void init_plugin(std::string_view name, PluginRegisterFn fn) {
    const ObjectType type = ObjectType::Shape;
    fn(name, "scalar_rgb", type, &make_bbh_shape<float, Color<float, 3>>);
    fn(name, "scalar_spectral", type, &make_bbh_shape<float, Spectrum<float, 4>>);
    fn(name, "scalar_spectral_polarized", type, &make_bbh_shape<float, MuellerMatrix<Spectrum<float, 4>>>);
    fn(name, "llvm_ad_rgb", type, &make_bbh_shape<LLVMFloat, Color<LLVMFloat, 3>>);
    fn(name, "llvm_ad_mono", type, &make_bbh_shape<LLVMFloat, Color<LLVMFloat, 1>>);
    fn(name, "llvm_ad_mono_polarized", type, &make_bbh_shape<LLVMFloat, MuellerMatrix<Color<LLVMFloat, 1>>>);
    fn(name, "llvm_ad_spectral", type, &make_bbh_shape<LLVMFloat, Spectrum<LLVMFloat, 4>>);
    fn(name, "llvm_ad_spectral_polarized", type, &make_bbh_shape<LLVMFloat, MuellerMatrix<Spectrum<LLVMFloat, 4>>>);
    for (const char *variant : { "cuda_ad_rgb", "cuda_ad_mono", "cuda_ad_mono_polarized", "cuda_ad_spectral",
                                 "cuda_ad_spectral_polarized" })
        fn(name, variant, type, &refuse_cuda);
}

NAMESPACE_END(mitsuba)
