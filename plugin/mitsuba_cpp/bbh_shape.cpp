// The `bbh` Mitsuba shape: one triangle mesh traced through the project's BBH core.
//
// Embree, Mitsuba's own accelerator, sees this shape as one user-geometry primitive bounded by
// the mesh's box and calls back into it with packets of rays (llvm variants) or single rays
// (scalar variants); the BBH core answers them. Shading is the owned mesh's: the hit triangle
// travels back to Mitsuba inside prim_uv.x (Embree keeps only t and prim_uv of a user shape)
// and compute_surface_interaction rebuilds the barycentrics and asks the mesh, so normals, uv,
// dp_du/dp_dv and attributes are exactly what the mesh itself would give.
//
// This translation unit is compiled with the wheel's ABI flags (CMakeLists.txt); the core is
// reached only through mesh_accel.h, whose interface holds no Mitsuba or Dr.Jit types.
#include <mitsuba/core/plugin.h>
#include <mitsuba/core/properties.h>
#include <mitsuba/render/mesh.h>
#include <mitsuba/render/shape.h>

#include <algorithm>
#include <memory>
#include <stdexcept>
#include <vector>

#include "mesh_accel.h"

NAMESPACE_BEGIN(mitsuba)

template <typename Float, typename Spectrum>
class BBHShape final : public Shape<Float, Spectrum> {
public:
    MI_IMPORT_BASE(Shape, m_to_world, m_is_instance, m_bsdf, m_emitter, m_interior_medium,
                   m_exterior_medium, initialize)
    MI_IMPORT_TYPES(Mesh, BSDF, Medium)
    using typename Base::ScalarIndex;
    using typename Base::ScalarSize;

    BBHShape(const Properties &props) : Base(props) {
        m_mesh = nested_or_loaded_mesh(props);
        adopt_mesh_materials(props);

        bbh::MeshAccelParams p;
        p.builder = props.get<std::string>("builder", p.builder);
        p.traversal = props.get<std::string>("traversal", p.traversal);
        p.leaf_size = (int) props.get<int64_t>("leaf_size", p.leaf_size);
        p.robust = props.get<bool>("robust", p.robust);
        p.counters = props.get<bool>("counters", p.counters);
        m_params = p;
        build_accel();
        initialize();
    }

    // ------------------------------------------------------------------ geometry
    ScalarBoundingBox3f bbox() const override { return m_mesh->bbox(); }
    ScalarBoundingBox3f bbox(ScalarIndex) const override { return m_mesh->bbox(); }
    ScalarSize primitive_count() const override { return 1; }
    ScalarSize effective_primitive_count() const override { return m_mesh->face_count(); }
    Float surface_area() const override { return m_mesh->surface_area(); }

    // Area emitters sample the mesh's surface (the mesh keeps its own area distribution).
    PositionSample3f sample_position(Float time, const Point2f &sample, Mask active) const override {
        return m_mesh->sample_position(time, sample, active);
    }
    Float pdf_position(const PositionSample3f &ps, Mask active) const override {
        return m_mesh->pdf_position(ps, active);
    }

    // ------------------------------------------------------------------ ray tracing
    template <typename FloatP, typename Ray3fP>
    std::tuple<dr::mask_t<FloatP>, FloatP, Point<FloatP, 2>, dr::uint32_array_t<FloatP>, dr::uint32_array_t<FloatP>>
    ray_intersect_preliminary_impl(const Ray3fP &ray, ScalarIndex, dr::mask_t<FloatP> active) const {
        using UInt32P = dr::uint32_array_t<FloatP>;
        Lanes<FloatP> lanes(ray, active);
        float t[kLanes], u[kLanes], v[kLanes];
        int32_t prim[kLanes];
        for (size_t begin = 0; begin < lanes.size; begin += kLanes) {
            bbh::RayPacket packet = lanes.packet(begin);
            m_accel->intersect(packet, bbh::PacketHits{t, u, v, prim});  // inactive lanes: misses
            lanes.scatter_hits(begin, packet.count, t, prim);
        }
        FloatP t_out = lanes.template result<FloatP>(Lanes<FloatP>::T);
        FloatP prim_f = lanes.template result<FloatP>(Lanes<FloatP>::PRIM);
        dr::mask_t<FloatP> valid = active && (prim_f >= 0.f);
        return { valid, dr::select(valid, t_out, dr::Infinity<FloatP>),
                 Point<FloatP, 2>(dr::select(valid, prim_f, 0.f), 0.f), UInt32P((uint32_t) -1),
                 UInt32P(0) };
    }

    template <typename FloatP, typename Ray3fP>
    dr::mask_t<FloatP> ray_test_impl(const Ray3fP &ray, ScalarIndex, dr::mask_t<FloatP> active) const {
        Lanes<FloatP> lanes(ray, active);
        bool hit[kLanes];
        for (size_t begin = 0; begin < lanes.size; begin += kLanes) {
            bbh::RayPacket packet = lanes.packet(begin);
            m_accel->occluded(packet, hit);
            for (int i = 0; i < packet.count; ++i)
                lanes.col[Lanes<FloatP>::T][begin + i] = hit[i] ? 1.f : 0.f;
        }
        return active && (lanes.template result<FloatP>(Lanes<FloatP>::T) > 0.f);
    }

    MI_SHAPE_DEFINE_RAY_INTERSECT_METHODS()

    SurfaceInteraction3f compute_surface_interaction(const Ray3f &ray, const PreliminaryIntersection3f &pi,
                                                     uint32_t ray_flags, uint32_t recursion_depth,
                                                     Mask active) const override {
        MI_MASK_ARGUMENT(active);
        if (!m_is_instance && recursion_depth > 0)
            return dr::zeros<SurfaceInteraction3f>();

        // The hit triangle came back as an exact float; its barycentrics are rebuilt from the
        // ray (Moller-Trumbore's u, v without the range tests: the hit is already decided).
        UInt32 tri = UInt32(pi.prim_uv.x());
        Vector3u fi = m_mesh->face_indices(tri, active);
        Point3f p0 = m_mesh->vertex_position(fi[0], active), p1 = m_mesh->vertex_position(fi[1], active),
                p2 = m_mesh->vertex_position(fi[2], active);
        Vector3f e1 = p1 - p0, e2 = p2 - p0, pv = dr::cross(ray.d, e2), tv = ray.o - p0,
                 qv = dr::cross(tv, e1);
        Float inv_det = dr::rcp(dr::dot(e1, pv));

        PreliminaryIntersection3f mesh_pi = pi;
        mesh_pi.prim_index = tri;
        mesh_pi.prim_uv = Point2f(dr::dot(tv, pv) * inv_det, dr::dot(ray.d, qv) * inv_det);
        mesh_pi.shape = m_mesh.get();
        SurfaceInteraction3f si = m_mesh->compute_surface_interaction(ray, mesh_pi, ray_flags, 0, active);
        si.shape = this;  // BSDF, emitter and media are this shape's
        return si;
    }

    // Mesh attributes (vertex colours, ...) are the mesh's.
    Mask has_attribute(std::string_view name, Mask active) const override {
        return m_mesh->has_attribute(name, active);
    }
    UnpolarizedSpectrum eval_attribute(std::string_view name, const SurfaceInteraction3f &si,
                                       Mask active) const override {
        return m_mesh->eval_attribute(name, si, active);
    }
    Float eval_attribute_1(std::string_view name, const SurfaceInteraction3f &si, Mask active) const override {
        return m_mesh->eval_attribute_1(name, si, active);
    }
    Color3f eval_attribute_3(std::string_view name, const SurfaceInteraction3f &si, Mask active) const override {
        return m_mesh->eval_attribute_3(name, si, active);
    }

    std::string to_string() const override {
        std::ostringstream oss;
        oss << "BBHShape[" << std::endl
            << "  mesh = " << m_mesh->id() << " (" << m_mesh->face_count() << " triangles)," << std::endl
            << "  builder = \"" << m_params.builder << "\", traversal = \"" << m_params.traversal
            << "\", robust = " << (m_params.robust ? "true" : "false") << "," << std::endl
            << "  nodes = " << m_accel->node_count() << ", depth = " << m_accel->depth()
            << ", memory = " << m_accel->memory_bytes() << " bytes" << std::endl
            << "]";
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

private:
    static constexpr int kLanes = bbh::RayPacket::kMaxLanes;

    // Rays of one call as host arrays: a packet's lanes or one scalar ray (on the stack: Embree
    // calls this for every packet), or, for direct JIT calls outside Embree, a whole evaluated
    // wavefront copied to the host and back.
    template <typename FloatP> struct Lanes {
        static constexpr bool Jit = dr::is_jit_v<FloatP>;
        static constexpr size_t Fixed = Jit ? 1 : (dr::is_array_v<FloatP> ? dr::size_v<FloatP> : 1);
        enum Column { OX, OY, OZ, DX, DY, DZ, TMAX, T, PRIM, ACTIVE, kColumns };
        size_t size = 0;
        float fixed[kColumns][Fixed];
        std::vector<float> heap;
        float *col[kColumns];
        uint8_t active_lane[kLanes];

        template <typename Ray3fP> Lanes(const Ray3fP &ray, const dr::mask_t<FloatP> &mask) {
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
            copy(ACTIVE, dr::select(mask, FloatP(1.f), FloatP(0.f)));
            // T and PRIM need no initial values: every lane is written (misses included).
        }

        template <typename V> void copy(Column c, const V &src) {
            float *dst = col[c];
            if constexpr (dr::is_jit_v<V>) {
                if (dr::width(src) == size) dr::store(dst, src);
                else std::fill(dst, dst + size, dr::slice(src, 0));  // a broadcast literal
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
            for (int i = 0; i < p.count; ++i) active_lane[i] = col[ACTIVE][begin + i] != 0.f ? 1 : 0;
            p.active = active_lane;
            return p;
        }

        void scatter_hits(size_t begin, int count, const float *hit_t, const int32_t *hit_prim) {
            for (int i = 0; i < count; ++i) {
                col[T][begin + i] = hit_t[i];
                col[PRIM][begin + i] = float(hit_prim[i]);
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
    }

    void build_accel() {
        std::vector<float> vertices(3 * m_mesh->vertex_count());
        std::vector<uint32_t> faces(3 * m_mesh->face_count());
        if (!faces.empty()) {
            dr::store(vertices.data(), m_mesh->vertex_positions_buffer());
            dr::store(faces.data(), m_mesh->faces_buffer());
        }
        try {
            m_accel = std::make_unique<bbh::MeshAccel>(vertices.data(), m_mesh->vertex_count(), faces.data(),
                                                       m_mesh->face_count(), m_params);
        } catch (const std::invalid_argument &e) {
            Throw("bbh shape \"%s\": %s", m_mesh->id(), e.what());
        }
    }

    ref<Mesh> m_mesh;
    bbh::MeshAccelParams m_params;
    std::unique_ptr<bbh::MeshAccel> m_accel;
};

// Registered for the CPU variants only. Mitsuba's OptiX pipeline builds hit programs for its
// own shape types alone, so a cuda variant gets an error that points at the route that works.
template <typename Float, typename Spectrum>
ref<Object> make_bbh_shape(void *, const Properties &props) {
    return new BBHShape<Float, Spectrum>(props);
}

ref<Object> refuse_cuda(void *, const Properties &) {
    Throw("the bbh shape runs in the scalar_* and llvm_* variants only: Mitsuba's OptiX pipeline "
          "cannot call a custom shape. On cuda variants render through the bbh_* integrators "
          "(`bbh render --variant cuda_ad_rgb ...` uses them).");
}

using LLVMFloat = dr::DiffArray<JitBackend::LLVM, float>;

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
