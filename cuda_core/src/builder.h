// Host-side builders producing the pre-order node array the traversals expect.
#pragma once
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>
#include "bbh/frame.h"
#include "bbh/node.h"

namespace bbh {

// The article's median split; binned SAH; binned SAH with spatial splits (SBVH: a triangle may
// be referenced by several leaves, each holding the part of it inside the leaf's box).
enum class BuilderKind { Median, Sah, Sbvh };

// "median", "sah" or "sbvh" -> the kind (std::invalid_argument for any other name), and back.
BuilderKind builder_from_name(const std::string& name);
const char* builder_name(BuilderKind kind);

struct BuildParams {
    BuilderKind builder = BuilderKind::Median;
    uint32_t leaf_size = 4;          // median: split while a node has more triangles than this;
                                     // sah: largest leaf the cost model may choose
    uint32_t max_depth = kMaxDepth;  // levels; a leaf is forced at the last one
    uint32_t sah_bins = 16;           // sah, sbvh: object-split bins; sbvh: spatial-split bins too
    // sbvh: references beyond one per triangle that spatial splits may add, as a fraction of
    // the triangle count (shared down the tree in proportion to each side's references, so
    // the tree does not depend on the thread count).
    float split_budget = 0.3f;
    float sah_traversal_cost = 8.0f;  // cost of one node visit relative to one triangle test
                                      // (bbh.core.DEFAULT_SAH_TRAVERSAL_COST: why 8)
    int threads = 0;                  // 0: BBH_BUILD_THREADS or every hardware thread; the tree
                                      // is the same whatever the count
};

// Regions of the references a spatial split cut (BuiltTree::clip, the wide layouts' lane_clip),
// by reference index, added in increasing order; the rest span all of space. Sparse: most
// references are never cut (the bunny's sbvh tree: 1 %).
struct ClipRegions {
    std::vector<uint32_t> at;  // sorted
    std::vector<Box> region;
    bool empty() const { return at.empty(); }
    size_t bytes() const { return at.size() * (sizeof(uint32_t) + sizeof(Box)); }
    void add(uint32_t i, const Box& r) {
        at.push_back(i);
        region.push_back(r);
    }
    // Appends other's entries with their indices shifted by `base` (all above this one's).
    void append(const ClipRegions& other, uint32_t base) {
        for (size_t k = 0; k < other.at.size(); ++k) add(other.at[k] + base, other.region[k]);
    }
    // Reference i's region, or null where it spans all of space.
    const Box* find(uint32_t i) const {
        const auto it = std::lower_bound(at.begin(), at.end(), i);
        return it != at.end() && *it == i ? &region[size_t(it - at.begin())] : nullptr;
    }
    void clear() {
        std::vector<uint32_t>().swap(at);
        std::vector<Box>().swap(region);
    }
};

struct BuiltTree {
    std::vector<Node> nodes;
    std::vector<Vec3> verts;       // 3 per triangle, leaf order
    std::vector<int32_t> prim_ids; // leaf order -> input triangle index (sbvh: a triangle may appear
                                   // in several leaves)
    uint32_t face_count = 0;       // input triangles
    // sbvh: the references that spatial splits cut, by position in prim_ids, with the region each
    // was cut to (world units), so that a refit bounds the moved triangle's part inside it
    // (refit.cpp); the others span all of space. Empty for the other builders.
    ClipRegions clip;
    uint32_t depth = 0;            // levels (a lone leaf: 1)
    uint32_t leaf_count = 0;
    // Boxes and verts are stored times 2^frame_exp (tree_frame below: chosen from the mesh's
    // extents so that Moller-Trumbore's products of two and three coordinates cannot overflow
    // for any ray fast mode serves); rays are mapped the same way when loaded. fast_limits: fast mode's
    // per-ray limits (bbh/frame.h), in the frame's units.
    int32_t frame_exp = 0;
    FastModeLimits fast_limits;
    BBHView view() const {
        BBHView v{nodes.data(), uint32_t(nodes.size()), verts.data(), prim_ids.data(), uint32_t(prim_ids.size())};
        v.frame_exp = frame_exp;
        v.fast_limits = fast_limits;
        return v;
    }
};

// Box helpers of the builders and the refit.
constexpr Box kAllSpace{{-kInf, -kInf, -kInf}, {kInf, kInf, kInf}};
inline bool is_empty(const Box& b) { return !(b.lo.x <= b.hi.x && b.lo.y <= b.hi.y && b.lo.z <= b.hi.z); }
inline Box intersection(const Box& a, const Box& b) { return Box{vmax(a.lo, b.lo), vmin(a.hi, b.hi)}; }
inline void set_axis(Vec3& p, int a, float value) { (a == 0 ? p.x : a == 1 ? p.y : p.z) = value; }

// Grows b by a point known in double: each coordinate rounded outwards to float.
inline void grow_outwards(Box& b, const double p[3]) {
    Vec3 lo, hi;
    for (int a = 0; a < 3; ++a) {
        const float x = float(p[a]);
        set_axis(lo, a, double(x) > p[a] ? std::nextafter(x, -kInf) : x);
        set_axis(hi, a, double(x) < p[a] ? std::nextafter(x, kInf) : x);
    }
    b.grow(lo);
    b.grow(hi);
}

// The box of the part of triangle p[0..2] inside `region` (Sutherland-Hodgman against its finite
// planes, in double, the crossings rounded outwards, then cut to the region): empty where the
// triangle lies outside. A refit's box of an sbvh reference (refit.cpp).
Box clipped_triangle_box(const Vec3 p[3], const Box& region);

// A box as the tree stores it: its triangles' box in the frame, each face moved outward to the
// next float. Fast mode's slab test takes a ray whose direction component is exactly 0 as
// leaving a box at t = 0 when its origin lies on that box's face ((face - o) * inv = 0), so a
// ray running inside a face plane (common on meshes far from the world's origin, where float32
// rounds many directions' components to 0) would skip triangles it hits on their edge; with
// the faces one step out, such an origin is strictly inside. Build and refit store boxes
// alike, and a union of stored boxes is the stored box of the union.
inline Box stored_box(const Box& b) {
    auto down = [](float x) { return std::nextafter(x, -kInf); };
    auto up = [](float x) { return std::nextafter(x, kInf); };
    return Box{{down(b.lo.x), down(b.lo.y), down(b.lo.z)}, {up(b.hi.x), up(b.hi.y), up(b.hi.z)}};
}

// The frame of a tree over the triangles whose boxes are box_of(i), i < n (non-finite
// coordinates left out), and its fast-mode limits (bbh/frame.h, where the constants are derived).
// In world units, with e(x) the exponent for which 2^(e-1) <= x < 2^e (frexp):
//   M    the largest |coordinate| of any box
//   E    the largest side of the boxes' union; S the largest side of any one box (triangle)
//   exp  min(floor((kProductBits - e(E) - 2 e(S)) / 3), kCoordBits - e(M)), clamped to
//        [-125, 125] (2^exp and 2^-exp normal floats); 0 when M is 0 or nothing is finite;
//        S = 0 (only zero-size triangles) counts as S = E, E = 0 as leaving only the M bound.
//        So E S^2 < 2^kProductBits and M < 2^kCoordBits in the frame.
//   fast_origins        the union, times 2^exp, grown by 2^kFarOriginBits (E 2^exp) on every
//                       side (computed in double, rounded outwards to float)
//   fused_origin_limit  kFusedOriginExtents (E 2^exp), rounded to float
// Only a scale, no translation: multiplying by a power of two is exact (barring subnormals),
// so every float decision of the traversal and both triangle tests is the one the unscaled
// arithmetic makes wherever that does not overflow or underflow, and robust mode stays
// exactly the float64 reference's classification (a translation would round the ray
// origins). The float32 brute-force reference uses the same frame (bindings.cpp); a refit
// that moves vertices recomputes the frame with this function and rescales (refit.cpp).
template <class BoxOf>
TreeFrame tree_frame(size_t n, BoxOf box_of) {
    double big = 0.0, side = 0.0;
    double lo[3] = {kInf, kInf, kInf}, hi[3] = {-kInf, -kInf, -kInf};
    for (size_t i = 0; i < n; ++i) {
        const Box b = box_of(i);
        const double l[3] = {b.lo.x, b.lo.y, b.lo.z}, h[3] = {b.hi.x, b.hi.y, b.hi.z};
        for (int a = 0; a < 3; ++a) {
            if (std::isfinite(l[a])) { big = std::max(big, std::fabs(l[a])); lo[a] = std::min(lo[a], l[a]); hi[a] = std::max(hi[a], l[a]); }
            if (std::isfinite(h[a])) { big = std::max(big, std::fabs(h[a])); lo[a] = std::min(lo[a], h[a]); hi[a] = std::max(hi[a], h[a]); }
            if (std::isfinite(h[a] - l[a])) side = std::max(side, h[a] - l[a]);
        }
    }
    TreeFrame f;  // exp 0, no limits
    if (!(big > 0.0)) return f;  // no finite coordinate, or all zero: scale 1, no limits
    double extent = 0.0;
    for (int a = 0; a < 3; ++a)
        if (hi[a] >= lo[a]) extent = std::max(extent, hi[a] - lo[a]);
    auto exponent = [](double x) { int e = 0; std::frexp(x, &e); return e; };  // 2^(e-1) <= x < 2^e
    int k = kCoordBits - exponent(big);
    if (extent > 0.0) {
        const int bits = kProductBits - exponent(extent) - 2 * exponent(side > 0.0 ? side : extent);
        k = std::min(k, bits >= 0 ? bits / 3 : -((2 - bits) / 3));  // floor(bits / 3)
    }
    f.exp = std::min(std::max(k, -125), 125);
    const double s = std::ldexp(1.0, f.exp);
    extent *= s;
    const double grow = std::ldexp(extent, kFarOriginBits);
    // Rounded outwards: the region holds at least every origin within the stated distance.
    auto down = [](double x) { const float y = float(x); return double(y) > x ? std::nextafter(y, -kInf) : y; };
    auto up = [](double x) { const float y = float(x); return double(y) < x ? std::nextafter(y, kInf) : y; };
    f.limits.fast_origins = Box{{down(lo[0] * s - grow), down(lo[1] * s - grow), down(lo[2] * s - grow)},
                                {up(hi[0] * s + grow), up(hi[1] * s + grow), up(hi[2] * s + grow)}};
    f.limits.fused_origin_limit = float(double(kFusedOriginExtents) * extent);
    return f;
}

// vertices: n x 3 floats; faces: m x 3 indices, already validated by the caller.
BuiltTree build_tree(const float* vertices, size_t vertex_count, const int32_t* faces, size_t face_count,
                     const BuildParams& params);

}  // namespace bbh
