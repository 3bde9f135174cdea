#include "mesh_accel.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "cpu_batch.h"
#include "cpu_isa.h"
#include "refit.h"
#include "tree_layouts.h"

namespace bbh {

namespace {

// kDefaultLeafSizes' entry for a builder name that builder_from_name has accepted.
uint32_t default_leaf_size(const std::string& builder) {
    for (const BuilderLeafSize& d : kDefaultLeafSizes)
        if (builder == d.builder) return d.leaf_size;
    throw std::logic_error("no default leaf size for builder \"" + builder + "\"");
}

// "baseline, cutoff, ...": kTraversalNames for a message.
std::string traversal_list() {
    std::string out;
    for (const char* name : kTraversalNames) out += (out.empty() ? "" : ", ") + std::string(name);
    return out;
}

}  // namespace

void check_vertices(const float* vertices, size_t vertex_count) {
    for (size_t i = 0; i < 3 * vertex_count; ++i)
        if (!std::isfinite(vertices[i]))
            throw std::invalid_argument("vertex " + std::to_string(i / 3) + " is not finite (NaN or inf)");
}

void check_faces(const uint32_t* faces, size_t face_count, size_t vertex_count) {
    if (face_count >= (size_t(1) << 24))
        throw std::invalid_argument("meshes of 2^24 or more triangles are not supported, got " +
                                    std::to_string(face_count));
    for (size_t i = 0; i < 3 * face_count; ++i)
        if (faces[i] >= vertex_count)
            throw std::invalid_argument("face " + std::to_string(i / 3) + " refers to vertex " +
                                        std::to_string(faces[i]) + " of " + std::to_string(vertex_count));
}

int traversal_from_name(const std::string& name) {
    for (int i = 0; i < kTraversalCount; ++i)
        if (name == kTraversalNames[i]) return i;
    return -1;
}

namespace {

// The faces as the builder takes them, after the checks.
std::vector<int32_t> checked_faces(const float* vertices, size_t vertex_count, const uint32_t* faces,
                                   size_t face_count) {
    check_vertices(vertices, vertex_count);
    check_faces(faces, face_count, vertex_count);
    return std::vector<int32_t>(faces, faces + 3 * face_count);
}

double seconds_since(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

struct MeshAccel::Impl {
    TreeLayouts layouts;
    size_t node_count = 0;  // of the binary tree, before a wide layout replaced it
    BBHView view;
    TraceOptions options;
    BuildParams build_params;
    double rebuild_threshold = MeshAccelParams::kDefaultRebuildThreshold;
    double built_cost = 0.0;  // sah_cost right after the last build
    mutable std::atomic<uint64_t> rays{0}, box_tests{0}, tri_tests{0};

    void build(const float* vertices, size_t vertex_count, const int32_t* faces, size_t count) {
        TreeLayouts fresh;
        fresh.tree = build_tree(vertices, vertex_count, faces, count, build_params);
        fresh.prepare(options.traversal);
        node_count = fresh.tree.nodes.size();
        if (options.traversal == Traversal::Wide || options.traversal == Traversal::Wide8) {
            // The wide layouts hold their own boxes, triangles and ids: the binary arrays are not
            // read again (a refit rewrites the wide layout alone), and a shape keeps only what its
            // traversal needs.
            BuiltTree& t = fresh.tree;
            std::vector<Node>().swap(t.nodes);
            std::vector<Vec3>().swap(t.verts);
            std::vector<int32_t>().swap(t.prim_ids);
            t.clip.clear();
        }
        layouts = std::move(fresh);
        view = layouts.view();
        built_cost = bbh::sah_cost(layouts, options.traversal);
    }

    // One packet on the calling thread (Embree's), through the core's single-thread entry point:
    // the fastest instruction set the CPU has, inactive lanes skipped.
    void trace(const RayPacket& r, bool any_hit, const HitBatch& out) const {
        RayBatch batch;
        batch.ox = {r.ox, 1}; batch.oy = {r.oy, 1}; batch.oz = {r.oz, 1};
        batch.dx = {r.dx, 1}; batch.dy = {r.dy, 1}; batch.dz = {r.dz, 1};
        batch.tmax = {r.tmax, 1};
        batch.tmin_default = 0.0f;  // Mitsuba's rays start at their origin (spawn_ray offsets it)
        batch.active = r.active;
        batch.count = r.count;
        batch.contiguous = true;
        TraceOptions o = options;
        o.any_hit = any_hit;
        o.refine_t = !any_hit;  // occluded() reads only whether a ray hits
        if (options.traversal == Traversal::Wide8 && !options.counters) {  // the scenes' default
            trace_packet_serial(view, batch, out, o);
            return;
        }
        const CounterTotals totals = trace_serial(view, batch, out, o);
        if (options.counters) {
            rays.fetch_add(totals.rays, std::memory_order_relaxed);
            box_tests.fetch_add(totals.box_tests, std::memory_order_relaxed);
            tri_tests.fetch_add(totals.tri_tests, std::memory_order_relaxed);
        }
    }
};

MeshAccel::MeshAccel(const float* vertices, size_t vertex_count, const uint32_t* faces, size_t face_count,
                     const MeshAccelParams& params)
    : impl_(std::make_unique<Impl>()) {
    if (const char* problem = environment_problem(); *problem) throw std::invalid_argument(problem);
    const BuilderKind builder = builder_from_name(params.builder);  // throws naming the bad name
    const int traversal = traversal_from_name(params.traversal);
    if (traversal < 0)
        throw std::invalid_argument("traversal must be one of " + traversal_list() + "; got \"" + params.traversal + "\"");
    if (params.leaf_size != 0 && (params.leaf_size < 1 || params.leaf_size > MeshAccelParams::kMaxLeafSize))
        throw std::invalid_argument("leaf_size must be between 1 and " + std::to_string(MeshAccelParams::kMaxLeafSize) +
                                    ", got " + std::to_string(params.leaf_size));
    if (!(params.rebuild_threshold >= 1.0))
        throw std::invalid_argument("rebuild_threshold must be at least 1 (a refit is never cheaper than the build), "
                                    "got " + std::to_string(params.rebuild_threshold));
    const std::vector<int32_t> face_ids = checked_faces(vertices, vertex_count, faces, face_count);
    Impl& m = *impl_;
    m.build_params.builder = builder;
    m.build_params.leaf_size = params.leaf_size == 0 ? default_leaf_size(params.builder) : uint32_t(params.leaf_size);
    m.options = TraceOptions{Traversal(traversal), false, params.robust, params.counters};
    m.rebuild_threshold = params.rebuild_threshold;
    m.build(vertices, vertex_count, face_ids.data(), face_count);
}

MeshAccel::~MeshAccel() = default;

MeshAccelUpdate MeshAccel::update(const float* vertices, size_t vertex_count, const uint32_t* faces,
                                  size_t face_count, bool faces_changed) {
    const auto start = std::chrono::steady_clock::now();
    const std::vector<int32_t> face_ids = checked_faces(vertices, vertex_count, faces, face_count);
    Impl& m = *impl_;
    MeshAccelUpdate u;
    if (!faces_changed && face_count == m.layouts.tree.face_count && face_count > 0) {
        refit_layouts(m.layouts, vertices, face_ids.data(), face_count);
        m.view = m.layouts.view();
        u.built_cost = m.built_cost;
        u.cost = bbh::sah_cost(m.layouts, m.options.traversal);
        u.rebuilt = u.cost > m.rebuild_threshold * m.built_cost;
    } else {
        u.rebuilt = true;
    }
    if (u.rebuilt) {
        m.build(vertices, vertex_count, face_ids.data(), face_count);
        u.built_cost = u.cost = m.built_cost;
    }
    u.seconds = seconds_since(start);
    return u;
}

void MeshAccel::intersect(const RayPacket& rays, const PacketHits& out) const {
    impl_->trace(rays, false, HitBatch{out.t, out.u, out.v, out.prim});
}

void MeshAccel::occluded(const RayPacket& rays, int32_t* hit_prim) const {
    float t[RayPacket::kMaxLanes], u[RayPacket::kMaxLanes], v[RayPacket::kMaxLanes];
    impl_->trace(rays, true, HitBatch{t, u, v, hit_prim});
}

double MeshAccel::sah_cost() const { return bbh::sah_cost(impl_->layouts, impl_->options.traversal); }

size_t MeshAccel::memory_bytes() const { return impl_->layouts.memory_bytes(); }

uint32_t MeshAccel::depth() const { return impl_->layouts.tree.depth; }
size_t MeshAccel::node_count() const { return impl_->node_count; }

MeshAccelStats MeshAccel::stats() const {
    return MeshAccelStats{impl_->rays.load(), impl_->box_tests.load(), impl_->tri_tests.load()};
}

}  // namespace bbh
