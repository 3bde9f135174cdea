// A BBH over one triangle mesh behind a plain interface (pointers, sizes, no Mitsuba or
// Dr.Jit types), so that code compiled with other flags (the Mitsuba shape plugin, built
// for the wheel's ABI) can use the core without including its headers.
#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <variant>

namespace bbh {

struct MeshAccelParams {
    std::string builder = "sah";    // "median", "sah" or "sbvh"
    std::string traversal = "wide8"; // any name of traversal_from_name()
    int64_t leaf_size = 0;          // 0: the builder's default; else 1 .. kMaxLeafSize
    bool robust = false;            // watertight triangle and conservative box tests
    bool counters = false;          // add up box and triangle tests (CountingMode)
    // A refitted tree whose SAH cost (refit.h: sah_cost) exceeds this multiple of the cost it
    // was built with is rebuilt instead (update()).
    double rebuild_threshold = kDefaultRebuildThreshold;

    static constexpr int64_t kMaxLeafSize = 1024;
    // Refitting keeps a tree whose boxes were chosen for other positions; past half again its
    // built cost, a rebuild (a few times a refit's time) pays for itself within a few renders.
    static constexpr double kDefaultRebuildThreshold = 1.5;
};

// The bbh shape's parameters: the fields of MeshAccelParams a scene sets, by the name it gives
// them. The plugin (bbh_shape.cpp: accel_params) reads each from the shape's properties, and
// Python lists them as bbh._core.bbh_shape_params (scene_load.BBH_SHAPE_PARAMS).
using MeshAccelField = std::variant<std::string MeshAccelParams::*, int64_t MeshAccelParams::*,
                                    bool MeshAccelParams::*, double MeshAccelParams::*>;
struct MeshAccelParam {
    const char* name;
    MeshAccelField field;
};
inline constexpr MeshAccelParam kMeshAccelParams[] = {
    {"builder", &MeshAccelParams::builder},
    {"traversal", &MeshAccelParams::traversal},
    {"leaf_size", &MeshAccelParams::leaf_size},
    {"robust", &MeshAccelParams::robust},
    {"counters", &MeshAccelParams::counters},
    {"rebuild_threshold", &MeshAccelParams::rebuild_threshold},
};

// Each builder's default leaf size, used where none is given: by MeshAccel (leaf_size 0) and by
// the Python API (bbh.core.DEFAULT_LEAF_SIZE, read from bbh._core.default_leaf_size). median 1:
// the article's baseline counts (bench --table). sah 8: the 8-wide traversal (the scenes'
// default) tests eight triangles, or a node's eight boxes, in one SIMD step; measured against
// 2, 4 and 12 (README, "Defaults"); sbvh as sah.
struct BuilderLeafSize {
    const char* builder;
    uint32_t leaf_size;
};
inline constexpr BuilderLeafSize kDefaultLeafSizes[] = {{"median", 1}, {"sah", 8}, {"sbvh", 8}};

// What MeshAccel::update did.
struct MeshAccelUpdate {
    bool rebuilt = false;     // false: refitted
    double built_cost = 0.0;  // SAH cost of the tree as last built
    double cost = 0.0;        // SAH cost after the update (after the refit, if it was rebuilt)
    double seconds = 0.0;
};

// Up to kMaxLanes rays of one packet, structure of arrays; inactive lanes are not traced and
// come back as misses.
struct RayPacket {
    static constexpr int kMaxLanes = 16;
    int count = 0;
    const float *ox, *oy, *oz, *dx, *dy, *dz, *tmax;
    const uint8_t* active;  // nonzero: trace the lane (RayBatch's mask layout, passed on as it is)
};

struct PacketHits {
    float* t;        // +inf on a miss
    float* u;
    float* v;
    int32_t* prim;   // -1 on a miss
};

struct MeshAccelStats {
    uint64_t rays = 0, box_tests = 0, tri_tests = 0;
};

// The checks every build and update makes, each throwing std::invalid_argument that names the
// first bad vertex or face: finite vertices; indices below vertex_count, and fewer than 2^24
// triangles (the index travels back to Mitsuba as an exactly representable float).
void check_vertices(const float* vertices, size_t vertex_count);
void check_faces(const uint32_t* faces, size_t face_count, size_t vertex_count);

class MeshAccel {
public:
    // vertices: vertex_count x 3 floats; faces: face_count x 3 indices. Throws
    // std::invalid_argument naming the first bad parameter, index or vertex.
    MeshAccel(const float* vertices, size_t vertex_count, const uint32_t* faces, size_t face_count,
              const MeshAccelParams& params);
    ~MeshAccel();
    MeshAccel(const MeshAccel&) = delete;
    MeshAccel& operator=(const MeshAccel&) = delete;

    // The mesh moved or changed: new vertices (any count) and faces, validated as by the
    // constructor. With the same faces (faces_changed false and the same face count) the tree
    // is refitted, and rebuilt only if the refit's SAH cost grew past params.rebuild_threshold
    // times its built cost; otherwise it is rebuilt. Throws std::invalid_argument before
    // changing anything.
    MeshAccelUpdate update(const float* vertices, size_t vertex_count, const uint32_t* faces, size_t face_count,
                           bool faces_changed);

    // Closest hit of each active lane (tmin 0, as Mitsuba's rays have none).
    void intersect(const RayPacket& rays, const PacketHits& out) const;
    // Any hit in (0, tmax) of each active lane: shadow rays. hit_prim: a triangle the lane hits
    // (whichever the traversal met first), -1 where it hits none.
    void occluded(const RayPacket& rays, int32_t* hit_prim) const;

    size_t memory_bytes() const;
    uint32_t depth() const;
    size_t node_count() const;
    double sah_cost() const;  // of the layout the traversal reads (refit.h)
    // Counter totals since construction (zeros unless params.counters).
    MeshAccelStats stats() const;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

// Traversal names as the Python API spells them; -1 for an unknown name.
int traversal_from_name(const std::string& name);

}  // namespace bbh
