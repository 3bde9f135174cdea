// Host-side builders producing the pre-order node array the traversals expect.
#pragma once
#include <string>
#include <vector>
#include "bbh/node.h"

namespace bbh {

struct BuildParams {
    std::string builder = "median";  // "median" (the article's) or "sah"
    uint32_t leaf_size = 4;          // median: split while a node has more triangles than this;
                                     // sah: largest leaf the cost model may choose
    uint32_t max_depth = kMaxDepth;  // levels; a leaf is forced at the last one
    uint32_t sah_bins = 16;
    float sah_traversal_cost = 4.0f;  // cost of one node visit relative to one triangle test
    int threads = 0;                  // 0: BBH_BUILD_THREADS or every hardware thread; the tree
                                      // is the same whatever the count
};

struct BuiltTree {
    std::vector<Node> nodes;
    std::vector<Vec3> verts;       // 3 per triangle, leaf order
    std::vector<int32_t> prim_ids; // leaf order -> input triangle index
    uint32_t depth = 0;            // levels (a lone leaf: 1)
    uint32_t leaf_count = 0;
    BBHView view() const {
        return BBHView{nodes.data(), uint32_t(nodes.size()), verts.data(), prim_ids.data(),
                       uint32_t(prim_ids.size())};
    }
};

// vertices: n x 3 floats; faces: m x 3 indices, already validated by the caller.
BuiltTree build_tree(const float* vertices, size_t vertex_count, const int32_t* faces, size_t face_count,
                     const BuildParams& params);

}  // namespace bbh
