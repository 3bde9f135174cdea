#include "wide_builder.h"

#include <algorithm>
#include <array>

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
    static constexpr int kChildren = Width;  // children per node (triangle blocks: kBlockWidth)
    static constexpr int kBlockWidth = bbh::kWideWidth;
    // Triangles one leaf test step takes: two blocks per AVX step on the 8-wide layout, one
    // block per SSE step on the 4-wide one.
    static constexpr uint32_t kStepTris = Width == 8 ? 2 * kBlockWidth : kBlockWidth;

public:
    Collapser(const BuiltTree& tree, Tree& out) : bin_(tree), out_(out) { plan(); }

    // Emits the wide node for the binary node `index` (and its subtree); returns its index.
    // Its children are the cut of the binary subtree below `index` that plan() found cheapest.
    int32_t emit(int32_t index) {
        int32_t kids[kChildren];
        int count = 0;
        const Node& n = bin_.nodes[index];
        if (n.is_leaf()) {
            kids[count++] = index;  // only for a tree that is one leaf
        } else {
            const int left = root_split(index);
            cut(index + 1, left, kids, count);
            cut(n.right, kChildren - left, kids, count);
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
    // Which binary nodes become the wide nodes' children: for every binary subtree, the cut
    // into at most i slots (i = 1 .. Width) of least SAH cost, by dynamic programming bottom up
    // (in the manner of Ylitie, Karras and Laine 2017, without their merging of leaves: merged
    // leaves test more triangles per ray, which was slower here). A slot costs its box's area
    // times what entering it costs: one wide node visit plus its own children's cut, or the
    // leaf's test steps. cost_[n][i - 1] is that least cost; left_[n][i - 1] the slots the left
    // child gets in it, 0 where n itself is the one slot. Against the greedy collapse (open the
    // largest child until the node is full): the same hits, fewer and fuller wide nodes (the
    // bunny's 8-wide layout 10 % smaller) and a faster bunny (README, throughput).
    void plan() {
        const size_t n = bin_.nodes.size();
        cost_.assign(n, {});
        left_.assign(n, {});
        for (size_t i = n; i-- > 0;) {  // pre-order: children come after their parent
            const Node& b = bin_.nodes[i];
            const float area = b.box.half_area();
            auto& cost = cost_[i];
            auto& left = left_[i];
            if (b.is_leaf()) {
                cost.fill(area * float((b.count + kStepTris - 1) / kStepTris));
                left.fill(0);
                continue;
            }
            cost[0] = area + children_cut(i).cost;  // its own wide node
            left[0] = 0;
            for (int slots = 2; slots <= kChildren; ++slots) {
                cost[slots - 1] = cost[slots - 2];
                left[slots - 1] = left[slots - 2];
                for (int l = 1; l < slots; ++l) {
                    const float c = cost_[i + 1][l - 1] + cost_[b.right][slots - l - 1];
                    if (c < cost[slots - 1]) { cost[slots - 1] = c; left[slots - 1] = int8_t(l); }
                }
            }
        }
    }

    struct Split {
        float cost;
        int left;  // slots of the left child
    };
    // The cheapest cut of inner node i's two children into Width slots (i opened).
    Split children_cut(size_t i) const {
        const Node& b = bin_.nodes[i];
        Split best{kInf, 1};
        for (int l = 1; l < kChildren; ++l) {
            const float c = cost_[i + 1][l - 1] + cost_[b.right][kChildren - l - 1];
            if (c < best.cost) best = Split{c, l};
        }
        return best;
    }
    int root_split(int32_t index) const { return children_cut(size_t(index)).left; }

    // Appends subtree `index`'s planned cut into at most `slots` children.
    void cut(int32_t index, int slots, int32_t* kids, int& count) const {
        const int left = left_[index][slots - 1];
        if (left == 0) {
            kids[count++] = index;
            return;
        }
        cut(index + 1, left, kids, count);
        cut(bin_.nodes[index].right, slots - left, kids, count);
    }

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
                if (const Box* region = used ? bin_.clip.find(t) : nullptr)
                    out_.lane_clip.add(uint32_t(out_.blocks.size() * kBlockWidth + size_t(k)), *region);
            }
            out_.blocks.push_back(b);
        }
        return first;
    }

    const BuiltTree& bin_;
    Tree& out_;
    std::vector<std::array<float, kChildren>> cost_;
    std::vector<std::array<int8_t, kChildren>> left_;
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
