// Host-side builders producing the pre-order node array the traversals expect.
#pragma once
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
    float sah_traversal_cost = 4.0f;  // cost of one node visit relative to one triangle test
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
