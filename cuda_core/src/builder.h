// Host-side builders producing the pre-order node array the traversals expect.
#pragma once
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>
#include "bbh/node.h"

namespace bbh {

enum class BuilderKind { Median, Sah };  // the article's median split; binned SAH

// "median" or "sah" -> the kind (std::invalid_argument for any other name), and back.
BuilderKind builder_from_name(const std::string& name);
const char* builder_name(BuilderKind kind);

struct BuildParams {
    BuilderKind builder = BuilderKind::Median;
    uint32_t leaf_size = 4;          // median: split while a node has more triangles than this;
                                     // sah: largest leaf the cost model may choose
    uint32_t max_depth = kMaxDepth;  // levels; a leaf is forced at the last one
    uint32_t sah_bins = 16;
    float sah_traversal_cost = 8.0f;  // cost of one node visit relative to one triangle test
                                      // (bbh.core.DEFAULT_SAH_TRAVERSAL_COST: why 8)
    int threads = 0;                  // 0: BBH_BUILD_THREADS or every hardware thread; the tree
                                      // is the same whatever the count
};

struct BuiltTree {
    std::vector<Node> nodes;
    std::vector<Vec3> verts;       // 3 per triangle, leaf order
    std::vector<int32_t> prim_ids; // leaf order -> input triangle index
    uint32_t depth = 0;            // levels (a lone leaf: 1)
    uint32_t leaf_count = 0;
    // Boxes and verts are stored times 2^frame_exp, chosen so that a typical triangle is of
    // size ~1: Moller-Trumbore's products of two and three coordinates then neither overflow
    // for huge meshes nor underflow for tiny ones. Rays are mapped the same way when loaded.
    int32_t frame_exp = 0;
    BBHView view() const {
        BBHView v{nodes.data(), uint32_t(nodes.size()), verts.data(), prim_ids.data(), uint32_t(prim_ids.size())};
        v.frame_exp = frame_exp;
        return v;
    }
};

// The exponent k of the frame 2^k a tree is stored in: minus the base-2 logarithm of the
// geometric mean of the triangles' sizes (largest side of each triangle's box, box_of(i) for
// i < n; zero-size and non-finite ones left out), so that a typical triangle is of size ~1
// while meshes with sizes over many decades keep both ends in range. Clamped so that every
// stored coordinate stays below 2^125 and 2^k, 2^-k are normal floats. Only a scale, no
// translation: multiplying by a power of two is exact (barring subnormals), so every float
// decision of the traversal and both triangle tests is the one the unscaled arithmetic makes
// wherever that does not overflow or underflow, and robust mode stays exactly the float64
// reference's classification (a translation would round the ray origins). The float32
// brute-force reference maps its triangles and rays into the same frame.
template <class BoxOf>
int32_t frame_exponent(size_t n, BoxOf box_of) {
    double log_sum = 0.0, big = 0.0;
    size_t used = 0;
    for (size_t i = 0; i < n; ++i) {
        const Box b = box_of(i);
        const double e = std::max({double(b.hi.x) - b.lo.x, double(b.hi.y) - b.lo.y, double(b.hi.z) - b.lo.z});
        if (e > 0.0 && std::isfinite(e)) {
            log_sum += std::log2(e);
            ++used;
        }
        for (double c : {double(b.lo.x), double(b.lo.y), double(b.lo.z), double(b.hi.x), double(b.hi.y), double(b.hi.z)})
            if (std::isfinite(c)) big = std::max(big, std::fabs(c));
    }
    if (used == 0) return 0;
    int k = -int(std::lround(log_sum / double(used)));
    if (big > 0.0) {
        int e = 0;
        std::frexp(big, &e);  // big < 2^e
        k = std::min(k, 125 - e);
    }
    return std::min(std::max(k, -125), 125);
}

// vertices: n x 3 floats; faces: m x 3 indices, already validated by the caller.
BuiltTree build_tree(const float* vertices, size_t vertex_count, const int32_t* faces, size_t face_count,
                     const BuildParams& params);

}  // namespace bbh
