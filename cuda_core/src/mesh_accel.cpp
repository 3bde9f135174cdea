#include "mesh_accel.h"

#include <atomic>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "bbh/dispatch.h"
#include "bbh/ray_batch.h"
#include "builder.h"
#include "wide_builder.h"

namespace bbh {

namespace {

constexpr const char* kTraversalNames[kTraversalCount] = {"baseline", "cutoff", "dirheur", "ordered", "wide"};

// The same defaults as the Python API (core.py: DEFAULT_LEAF_SIZE).
uint32_t default_leaf_size(BuilderKind builder) { return builder == BuilderKind::Median ? 1u : 8u; }

}  // namespace

int traversal_from_name(const std::string& name) {
    for (int i = 0; i < kTraversalCount; ++i)
        if (name == kTraversalNames[i]) return i;
    return -1;
}

struct MeshAccel::Impl {
    BuiltTree tree;
    WideTree wide;
    BBHView view;
    TraceOptions options;
    mutable std::atomic<uint64_t> rays{0}, box_tests{0}, tri_tests{0};

    // Traces the active lanes of a packet one by one with the policies chosen at build time.
    template <bool AnyHit, class Emit>
    void trace_lanes(const RayPacket& r, Emit&& emit) const {
        TraceOptions o = options;
        o.any_hit = AnyHit;
        dispatch_options(o, [&](auto T, auto A, auto R, auto C) {
            using Isect = IntersectorFor<decltype(R)::value>;
            using Counter = CounterFor<decltype(C)::value>;
            uint64_t n = 0, boxes = 0, tris = 0;
            for (int i = 0; i < r.count; ++i) {
                if (!r.active[i]) continue;
                Counter c;
                const Hit h = trace_one<decltype(T)::value, decltype(A)::value, Isect>(
                    view, Vec3{r.ox[i], r.oy[i], r.oz[i]}, Vec3{r.dx[i], r.dy[i], r.dz[i]}, 0.0f, r.tmax[i], c);
                emit(i, h);
                if constexpr (Counter::enabled) { ++n; boxes += c.box_tests; tris += c.tri_tests; }
            }
            if constexpr (Counter::enabled) {
                rays.fetch_add(n, std::memory_order_relaxed);
                box_tests.fetch_add(boxes, std::memory_order_relaxed);
                tri_tests.fetch_add(tris, std::memory_order_relaxed);
            }
        });
    }
};

MeshAccel::MeshAccel(const float* vertices, size_t vertex_count, const uint32_t* faces, size_t face_count,
                     const MeshAccelParams& params)
    : impl_(std::make_unique<Impl>()) {
    const BuilderKind builder = builder_from_name(params.builder);  // throws naming the bad name
    const int traversal = traversal_from_name(params.traversal);
    if (traversal < 0)
        throw std::invalid_argument("traversal must be one of baseline, cutoff, dirheur, ordered, wide; got \"" +
                                    params.traversal + "\"");
    if (params.leaf_size != -1 && (params.leaf_size < 1 || params.leaf_size > 1024))
        throw std::invalid_argument("leaf_size must be between 1 and 1024, got " + std::to_string(params.leaf_size));
    // The triangle index travels back to Mitsuba as an exactly representable float.
    if (face_count >= (size_t(1) << 24))
        throw std::invalid_argument("meshes of 2^24 or more triangles are not supported, got " +
                                    std::to_string(face_count));
    for (size_t i = 0; i < 3 * vertex_count; ++i)
        if (!std::isfinite(vertices[i]))
            throw std::invalid_argument("vertex " + std::to_string(i / 3) + " is not finite (NaN or inf)");
    std::vector<int32_t> face_ids(3 * face_count);
    for (size_t i = 0; i < 3 * face_count; ++i) {
        if (faces[i] >= vertex_count)
            throw std::invalid_argument("face " + std::to_string(i / 3) + " refers to vertex " +
                                        std::to_string(faces[i]) + " of " + std::to_string(vertex_count));
        face_ids[i] = int32_t(faces[i]);
    }

    BuildParams bp;
    bp.builder = builder;
    bp.leaf_size = params.leaf_size == -1 ? default_leaf_size(builder) : uint32_t(params.leaf_size);
    Impl& m = *impl_;
    m.tree = build_tree(vertices, vertex_count, face_ids.data(), face_count, bp);
    if (traversal == int(Traversal::Wide)) m.wide = collapse_to_wide(m.tree);
    m.view = m.tree.view();
    m.view.wide_nodes = m.wide.nodes.data();
    m.view.wide_node_count = uint32_t(m.wide.nodes.size());
    m.view.wide_blocks = m.wide.blocks.data();
    m.view.wide_block_count = uint32_t(m.wide.blocks.size());
    m.options = TraceOptions{Traversal(traversal), false, params.robust, params.counters};
}

MeshAccel::~MeshAccel() = default;

void MeshAccel::intersect(const RayPacket& rays, const PacketHits& out) const {
    impl_->trace_lanes<false>(rays, [&](int i, const Hit& h) {
        out.t[i] = h.found() ? h.t : kInf;
        out.u[i] = h.u;
        out.v[i] = h.v;
        out.prim[i] = h.prim;
    });
}

void MeshAccel::occluded(const RayPacket& rays, bool* hit) const {
    impl_->trace_lanes<true>(rays, [&](int i, const Hit& h) { hit[i] = h.found(); });
}

size_t MeshAccel::memory_bytes() const {
    const BuiltTree& t = impl_->tree;
    return t.nodes.size() * sizeof(Node) + t.verts.size() * sizeof(Vec3) + t.prim_ids.size() * sizeof(int32_t) +
           impl_->wide.memory_bytes();
}

uint32_t MeshAccel::depth() const { return impl_->tree.depth; }
size_t MeshAccel::node_count() const { return impl_->tree.nodes.size(); }

MeshAccelStats MeshAccel::stats() const {
    return MeshAccelStats{impl_->rays.load(), impl_->box_tests.load(), impl_->tri_tests.load()};
}

}  // namespace bbh
