#include "refit.h"

namespace bbh {
namespace {

Vec3 vertex(const float* vertices, int32_t index) {
    const float* p = vertices + 3 * size_t(index);
    return Vec3{p[0], p[1], p[2]};
}

// Stored vertex c of input triangle f, in the tree's frame (a power of two: exact).
Vec3 stored_vertex(const float* vertices, const int32_t* faces, int32_t f, int c, float scale) {
    return vertex(vertices, faces[3 * size_t(f) + size_t(c)]) * scale;
}

// A region in world units (BuiltTree::clip) in the frame: a power of two, exact.
Box region_in_frame(const Box& region, float scale) { return Box{region.lo * scale, region.hi * scale}; }

// The box of reference p[0..2] (in the frame): the whole triangle's, or an sbvh reference's part
// inside its region (clip: null where the tree has no regions).
Box reference_box(const Vec3 p[3], const Box* clip, float scale) {
    if (clip) return clipped_triangle_box(p, region_in_frame(*clip, scale));
    Box b;
    for (int c = 0; c < 3; ++c) b.grow(p[c]);
    return b;
}

void refit_binary(BuiltTree& t, const float* vertices, const int32_t* faces, float scale) {
    if (t.nodes.empty() || t.verts.empty()) return;  // a shape's wide layout dropped these
    for (size_t k = 0; k < t.prim_ids.size(); ++k)
        for (int c = 0; c < 3; ++c) t.verts[3 * k + size_t(c)] = stored_vertex(vertices, faces, t.prim_ids[k], c, scale);
    for (size_t i = t.nodes.size(); i-- > 0;) {  // pre-order: children come after their parent
        Node& n = t.nodes[i];
        Box b;
        if (n.is_leaf()) {
            for (size_t k = n.first; k < size_t(n.first) + n.count; ++k)
                b.grow(reference_box(&t.verts[3 * k], t.clip.find(uint32_t(k)), scale));
            b = stored_box(b);  // as scale_tree stores a built leaf's box
        } else {
            b = t.nodes[i + 1].box;
            b.grow(t.nodes[size_t(n.right)].box);
        }
        n.box = b;
    }
}

void refit_blocks(std::vector<TriBlock>& blocks, const float* vertices, const int32_t* faces, float scale) {
    for (TriBlock& b : blocks)
        for (int k = 0; k < kWideWidth; ++k) {
            if (b.prim[k] < 0) continue;
            for (int v = 0; v < 3; ++v) {
                const Vec3 p = stored_vertex(vertices, faces, b.prim[k], v, scale);
                b.p[v][0][k] = p.x; b.p[v][1][k] = p.y; b.p[v][2][k] = p.z;
            }
        }
}

// A leaf's triangles fill its blocks lane by lane (wide_builder.cpp's emit_leaf).
Box leaf_box(const std::vector<TriBlock>& blocks, const ClipRegions& lane_clip, int32_t first, uint32_t tris,
             float scale) {
    Box b;
    for (uint32_t j = 0; j < tris; ++j) {
        const size_t block = size_t(first) + j / kWideWidth;
        const int lane = int(j % kWideWidth);
        const TriBlock& tb = blocks[block];
        Vec3 p[3];
        for (int v = 0; v < 3; ++v) p[v] = Vec3{tb.p[v][0][lane], tb.p[v][1][lane], tb.p[v][2][lane]};
        b.grow(reference_box(p, lane_clip.find(uint32_t(block * kWideWidth + size_t(lane))), scale));
    }
    return stored_box(b);
}

template <class NodeT, int Width>
Box node_box(const NodeT& n) {
    Box b;
    for (int k = 0; k < Width; ++k) {
        if (n.child[k] < 0) continue;
        b.grow(Vec3{n.lo[0][k], n.lo[1][k], n.lo[2][k]});
        b.grow(Vec3{n.hi[0][k], n.hi[1][k], n.hi[2][k]});
    }
    return b;
}

// Wide nodes are emitted before their children (wide_builder.cpp), so a reverse sweep sees
// every child's new box before its parent needs it. Empty slots keep their never-hit boxes.
template <class NodeT, int Width>
void refit_wide_nodes(std::vector<NodeT>& nodes, const std::vector<TriBlock>& blocks, const ClipRegions& lane_clip,
                      float scale) {
    for (size_t i = nodes.size(); i-- > 0;) {
        NodeT& n = nodes[i];
        for (int k = 0; k < Width; ++k) {
            if (n.child[k] < 0) continue;
            const Box b = n.leaf_tris[k] ? leaf_box(blocks, lane_clip, n.child[k], n.leaf_tris[k], scale)
                                         : node_box<NodeT, Width>(nodes[size_t(n.child[k])]);
            for (int a = 0; a < 3; ++a) { n.lo[a][k] = b.lo[a]; n.hi[a][k] = b.hi[a]; }
        }
    }
}

template <class NodeT, int Width>
double wide_cost(const std::vector<NodeT>& nodes, uint32_t tris_per_step) {
    if (nodes.empty()) return 0.0;
    const double root = node_box<NodeT, Width>(nodes[0]).half_area();
    if (!(root > 0.0)) return 0.0;
    double cost = 0.0;
    for (const NodeT& n : nodes)
        for (int k = 0; k < Width; ++k) {
            if (n.child[k] < 0) continue;
            Box b;
            b.grow(Vec3{n.lo[0][k], n.lo[1][k], n.lo[2][k]});
            b.grow(Vec3{n.hi[0][k], n.hi[1][k], n.hi[2][k]});
            const uint32_t steps = n.leaf_tris[k] ? (n.leaf_tris[k] + tris_per_step - 1) / tris_per_step : 1u;
            cost += double(b.half_area()) * steps;
        }
    return cost / root;
}

double binary_cost(const BuiltTree& t) {
    if (t.nodes.empty()) return 0.0;
    const double root = t.nodes[0].box.half_area();
    if (!(root > 0.0)) return 0.0;
    double cost = 0.0;
    for (const Node& n : t.nodes) cost += double(n.box.half_area()) * (n.is_leaf() ? n.count : 1u);
    return cost / root;
}

}  // namespace

void refit_layouts(TreeLayouts& layouts, const float* vertices, const int32_t* faces, size_t face_count) {
    BuiltTree& t = layouts.tree;
    // The frame, and fast mode's limits, that a build of these triangles would choose
    // (builder.h: tree_frame, over the boxes in input order as build_tree takes them).
    const TreeFrame frame = tree_frame(face_count, [&](size_t f) {
        Box b;
        for (int c = 0; c < 3; ++c) b.grow(vertex(vertices, faces[3 * f + size_t(c)]));
        return b;
    });
    const float scale = float(std::ldexp(1.0, frame.exp));
    t.frame_exp = frame.exp;
    t.fast_limits = frame.limits;
    refit_binary(t, vertices, faces, scale);
    if (layouts.wide_built) {
        refit_blocks(layouts.wide.blocks, vertices, faces, scale);
        refit_wide_nodes<WideNode, kWideWidth>(layouts.wide.nodes, layouts.wide.blocks, layouts.wide.lane_clip, scale);
    }
    if (layouts.wide8_built) {
        refit_blocks(layouts.wide8.blocks, vertices, faces, scale);
        refit_wide_nodes<Node8, kWide8Width>(layouts.wide8.nodes, layouts.wide8.blocks, layouts.wide8.lane_clip,
                                             scale);
        layouts.share_small_leaves();
    }
}

double sah_cost(const TreeLayouts& layouts, Traversal traversal) {
    if (traversal == Traversal::Wide) return wide_cost<WideNode, kWideWidth>(layouts.wide.nodes, kWideWidth);
    if (traversal == Traversal::Wide8) return wide_cost<Node8, kWide8Width>(layouts.wide8.nodes, 2 * kWideWidth);
    return binary_cost(layouts.tree);
}

}  // namespace bbh
