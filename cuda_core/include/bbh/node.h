// The BBH as the traversals see it: a depth-first (pre-order) node array and the triangles
// reordered so that every leaf owns a contiguous range.
#pragma once
#include "box.h"
#include "frame.h"
#include "shared_leaf.h"

namespace bbh {

struct Node {
    Box box;          // 24 bytes
    int32_t right;    // inner node: right child (the left child is always this + 1); leaf: -1
    int32_t parent;   // -1 for the root
    int32_t skip;     // next node in pre-order after this subtree; node_count past the end
    uint32_t first;   // leaf: first triangle of its range
    uint32_t count;   // leaf: number of triangles; 0 for an inner node
    uint32_t axis;    // inner node: split axis (the median builder uses depth % 3)
    BBH_HD bool is_leaf() const { return count != 0; }
};
static_assert(sizeof(Node) == 48, "node layout changed");

// Non-owning view handed to traversals; valid on the host or the device.
struct WideNode;
struct Node8;
struct TriBlock;
struct BBHView {
    const Node* nodes = nullptr;
    uint32_t node_count = 0;
    const Vec3* verts = nullptr;     // 3 vertices per triangle, in leaf order
    const int32_t* prim_ids = nullptr;  // leaf order -> caller's triangle index
    uint32_t tri_count = 0;
    // The 4-wide layout, built on demand for the wide traversal (null until then).
    const WideNode* wide_nodes = nullptr;
    uint32_t wide_node_count = 0;
    const TriBlock* wide_blocks = nullptr;
    uint32_t wide_block_count = 0;
    // The frame the tree is stored in: world point p is stored as p * 2^frame_exp (exact, the
    // exponent chosen from the mesh's extents: builder.h, tree_frame); ray_to_frame maps each
    // ray the same way.
    int32_t frame_exp = 0;
    // Fast mode's per-ray limits in that frame (bbh/frame.h): which origins take the robust
    // tests, which ones the fused 8-wide slab planes.
    FastModeLimits fast_limits{};
    // The 8-wide layout (its own triangle blocks), built on demand for the wide8 traversal.
    const Node8* wide8_nodes = nullptr;
    uint32_t wide8_node_count = 0;
    const TriBlock* wide8_blocks = nullptr;
    uint32_t wide8_block_count = 0;
    // Small 8-wide trees: their leaves' shared vertices and edges (host only; empty otherwise).
    SharedLeafTable wide8_shared{};
};

}  // namespace bbh
