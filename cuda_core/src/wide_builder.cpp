#include "wide_builder.h"

#include <algorithm>

namespace bbh {
namespace {

// Empty slots: the 4-wide traversal masks them by child = -1 (lo = hi = +inf); the 8-wide
// one needs no mask (lo = +inf, hi = -inf misses every ray).
void clear(WideNode& w) {
    for (int a = 0; a < 3; ++a)
        for (int k = 0; k < kWideWidth; ++k) { w.lo[a][k] = kInf; w.hi[a][k] = kInf; }
    for (int k = 0; k < kWideWidth; ++k) { w.child[k] = -1; w.leaf_tris[k] = 0; }
}
void clear(Node8& w) {
    for (int a = 0; a < 3; ++a)
        for (int k = 0; k < kWide8Width; ++k) { w.lo[a][k] = kInf; w.hi[a][k] = -kInf; }
    for (int k = 0; k < kWide8Width; ++k) { w.child[k] = -1; w.leaf_tris[k] = 0; }
}

template <class Tree, class NodeT, int Width>
class Collapser {
    static constexpr int kWideWidth = Width;  // children per node (triangle blocks stay 4-wide)
    static constexpr int kBlockWidth = bbh::kWideWidth;

public:
    Collapser(const BuiltTree& tree, Tree& out) : bin_(tree), out_(out) {}

    // Emits the wide node for the binary node `index` (and its subtree); returns its index.
    // Children are gathered by repeatedly opening the inner child with the largest surface
    // area, the one most likely to be entered, until there are four.
    int32_t emit(int32_t index) {
        int32_t kids[kWideWidth];
        int count = 0;
        const Node& n = bin_.nodes[index];
        if (n.is_leaf()) {
            kids[count++] = index;  // only for a tree that is one leaf
        } else {
            kids[count++] = index + 1;
            kids[count++] = n.right;
        }
        while (count < kWideWidth) {
            int best = -1;
            float best_area = -1.0f;
            for (int k = 0; k < count; ++k) {
                const Node& c = bin_.nodes[kids[k]];
                if (!c.is_leaf() && c.box.half_area() > best_area) { best = k; best_area = c.box.half_area(); }
            }
            if (best < 0) break;
            const int32_t opened = kids[best];
            kids[best] = opened + 1;
            kids[count++] = bin_.nodes[opened].right;
        }
        const int32_t self = int32_t(out_.nodes.size());
        out_.nodes.push_back(empty_node());
        for (int k = 0; k < count; ++k) {
            const Node& c = bin_.nodes[kids[k]];
            int32_t child;
            uint32_t tris = 0;
            if (c.is_leaf()) {
                child = emit_leaf(c);
                tris = c.count;
            } else {
                child = emit(kids[k]);
            }
            NodeT& w = out_.nodes[self];  // re-fetched: emit() may have grown the vector
            for (int a = 0; a < 3; ++a) { w.lo[a][k] = c.box.lo[a]; w.hi[a][k] = c.box.hi[a]; }
            w.child[k] = child;
            w.leaf_tris[k] = tris;
        }
        return self;
    }

private:
    static NodeT empty_node() {
        NodeT w;
        clear(w);
        return w;
    }

    int32_t emit_leaf(const Node& leaf) {
        const int32_t first = int32_t(out_.blocks.size());
        for (uint32_t base = 0; base < leaf.count; base += kBlockWidth) {
            TriBlock b;
            for (int k = 0; k < kBlockWidth; ++k) {
                const uint32_t t = leaf.first + base + uint32_t(k);
                const bool used = base + uint32_t(k) < leaf.count;
                for (int v = 0; v < 3; ++v) {
                    const Vec3 p = used ? bin_.verts[3 * t + v] : Vec3{0.0f, 0.0f, 0.0f};
                    b.p[v][0][k] = p.x; b.p[v][1][k] = p.y; b.p[v][2][k] = p.z;
                }
                b.prim[k] = used ? bin_.prim_ids[t] : -1;
            }
            out_.blocks.push_back(b);
        }
        return first;
    }

    const BuiltTree& bin_;
    Tree& out_;
};

// binary_per_wide: binary nodes per wide node, for the reservation (an estimate); triangle
// blocks: the full ones plus at most one partly filled block per leaf.
template <class Tree, class NodeT, int Width>
Tree collapse(const BuiltTree& tree, size_t binary_per_wide) {
    Tree out;
    if (tree.nodes.empty()) return out;
    out.nodes.reserve(tree.nodes.size() / binary_per_wide + 1);
    out.blocks.reserve(tree.leaf_count + tree.prim_ids.size() / kWideWidth + 1);
    Collapser<Tree, NodeT, Width>(tree, out).emit(0);
    return out;
}

}  // namespace

WideTree collapse_to_wide(const BuiltTree& tree) { return collapse<WideTree, WideNode, kWideWidth>(tree, 2); }

Wide8Tree collapse_to_wide8(const BuiltTree& tree) { return collapse<Wide8Tree, Node8, kWide8Width>(tree, 6); }

}  // namespace bbh
