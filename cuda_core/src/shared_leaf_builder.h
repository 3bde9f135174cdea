// Lists the vertices and edges of an 8-wide tree's leaves once (bbh/shared_leaf.h).
#pragma once
#include <vector>
#include "bbh/shared_leaf.h"
#include "wide_builder.h"

namespace bbh {

struct SharedLeaves {
    std::vector<int32_t> leaf_of_block;
    std::vector<SharedLeaf> leaves;
    std::vector<SharedGroup> groups;
    std::vector<float> vertices;
    std::vector<SharedEdge> edges;
    std::vector<SharedTri> tris;
    SharedLeafTable table() const;
    size_t memory_bytes() const;
};

// Every leaf of up to kSharedLeafMaxTris triangles: one group for the whole tree where its
// vertices and edges fit one, else one group per leaf. Vertices are the same when their
// coordinates are bitwise the same (then so are their sheared coordinates).
SharedLeaves share_leaf_vertices(const Wide8Tree& tree);

}  // namespace bbh
