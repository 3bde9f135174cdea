// A BBH over one triangle mesh behind a plain interface (pointers, sizes, no Mitsuba or
// Dr.Jit types), so that code compiled with other flags (the Mitsuba shape plugin, built
// for the wheel's ABI) can use the core without including its headers.
#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

namespace bbh {

struct MeshAccelParams {
    std::string builder = "sah";    // "median" or "sah"
    std::string traversal = "wide8"; // any name of traversal_from_name()
    // kDefaultLeafSize: the builder's default. 64-bit so that a value read from a Mitsuba
    // <integer> (int64) arrives unwrapped and out-of-range values are refused, not truncated.
    static constexpr int64_t kDefaultLeafSize = -1;
    int64_t leaf_size = kDefaultLeafSize;
    bool robust = false;            // watertight triangle and conservative box tests
    bool counters = false;          // add up box and triangle tests (CountingMode)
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

class MeshAccel {
public:
    // vertices: vertex_count x 3 floats; faces: face_count x 3 indices. Throws
    // std::invalid_argument naming the first bad parameter, index or vertex.
    MeshAccel(const float* vertices, size_t vertex_count, const uint32_t* faces, size_t face_count,
              const MeshAccelParams& params);
    ~MeshAccel();
    MeshAccel(const MeshAccel&) = delete;
    MeshAccel& operator=(const MeshAccel&) = delete;

    // Closest hit of each active lane (tmin 0, as Mitsuba's rays have none).
    void intersect(const RayPacket& rays, const PacketHits& out) const;
    // Any hit in (0, tmax) of each active lane: shadow rays.
    void occluded(const RayPacket& rays, bool* hit) const;

    size_t memory_bytes() const;
    uint32_t depth() const;
    size_t node_count() const;
    // Counter totals since construction (zeros unless params.counters).
    MeshAccelStats stats() const;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

// Traversal names as the Python API spells them; -1 for an unknown name.
int traversal_from_name(const std::string& name);

}  // namespace bbh
