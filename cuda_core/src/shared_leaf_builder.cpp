#include "shared_leaf_builder.h"

#include <cstring>

namespace bbh {
namespace {

struct LeafRange {
    int32_t first_block;
    uint32_t tris;
};

// Fills one group's vertex and edge lists, leaf by leaf.
class GroupLister {
public:
    GroupLister(SharedLeaves& out) : out_(out) {}

    void begin_group() {
        group_ = SharedGroup{uint32_t(out_.vertices.size() / 3), uint32_t(out_.edges.size()), 0, 0};
        keys_.clear();
    }

    void add_leaf(const TriBlock* blocks, const LeafRange& leaf) {
        out_.leaf_of_block[leaf.first_block] = int32_t(out_.leaves.size());
        out_.leaves.push_back(SharedLeaf{uint32_t(out_.groups.size()), uint32_t(out_.tris.size())});
        for (uint32_t i = 0; i < leaf.tris; ++i) {
            const TriBlock& b = blocks[leaf.first_block + i / kWideWidth];
            const int lane = int(i % kWideWidth);
            using namespace shared_slot;
            auto offset = [](int slot) { return uint16_t(slot * kBytes); };
            uint8_t vertex[3];
            SharedTri tri{};
            for (int v = 0; v < 3; ++v) {
                vertex[v] = vertex_id(b.p[v][0][lane], b.p[v][1][lane], b.p[v][2][lane]);
                tri.z[v] = offset(kZ + vertex[v]);
            }
            for (int e = 0; e < 3; ++e) {  // edge e is the one opposite vertex e
                bool reversed = false;
                const int id = edge_id(vertex[(e + 1) % 3], vertex[(e + 2) % 3], reversed);
                tri.value[e] = offset(kValue + 2 * id + reversed);
                tri.signs[e] = offset(kSigns + 3 * id + reversed);
                tri.sure[e] = offset(kSure + id);
            }
            out_.tris.push_back(tri);
        }
    }

    bool fits() const {
        return keys_.size() / 3 <= size_t(kSharedGroupMaxVerts) &&
               out_.edges.size() - group_.first_edge <= size_t(kSharedGroupMaxEdges);
    }

    void end_group() {
        group_.vertex_count = uint32_t(keys_.size() / 3);
        group_.edge_count = uint32_t(out_.edges.size() - group_.first_edge);
        out_.groups.push_back(group_);
    }

private:
    uint8_t vertex_id(float x, float y, float z) {
        uint32_t key[3];
        const float xyz[3] = {x, y, z};
        std::memcpy(key, xyz, sizeof key);
        for (size_t i = 0; i < keys_.size(); i += 3)
            if (keys_[i] == key[0] && keys_[i + 1] == key[1] && keys_[i + 2] == key[2]) return uint8_t(i / 3);
        keys_.insert(keys_.end(), key, key + 3);
        out_.vertices.insert(out_.vertices.end(), xyz, xyz + 3);
        return uint8_t(keys_.size() / 3 - 1);  // wraps past 255: the group is then too big anyway
    }

    uint8_t edge_id(uint8_t from, uint8_t to, bool& reversed) {
        for (size_t i = group_.first_edge; i < out_.edges.size(); ++i) {
            const SharedEdge& e = out_.edges[i];
            reversed = e.from == to && e.to == from && from != to;
            if ((e.from == from && e.to == to) || reversed) return uint8_t(i - group_.first_edge);
        }
        reversed = false;
        out_.edges.push_back(SharedEdge{from, to});
        return uint8_t(out_.edges.size() - 1 - group_.first_edge);
    }

    SharedLeaves& out_;
    SharedGroup group_{};
    std::vector<uint32_t> keys_;  // the group's vertices' coordinate bits
};

}  // namespace

SharedLeaves share_leaf_vertices(const Wide8Tree& tree) {
    std::vector<LeafRange> leaves;
    std::vector<char> seen(tree.blocks.size(), 0);
    for (const Node8& n : tree.nodes)
        for (int k = 0; k < kWide8Width; ++k)
            if (n.leaf_tris[k] > 0 && n.leaf_tris[k] <= uint32_t(kSharedLeafMaxTris) && !seen[n.child[k]]) {
                seen[n.child[k]] = 1;
                leaves.push_back(LeafRange{n.child[k], n.leaf_tris[k]});
            }
    SharedLeaves out;
    out.leaf_of_block.assign(tree.blocks.size(), -1);
    GroupLister lister(out);
    lister.begin_group();  // the whole tree as one group, if it fits
    for (const LeafRange& leaf : leaves) lister.add_leaf(tree.blocks.data(), leaf);
    if (lister.fits()) {
        lister.end_group();
        return out;
    }
    out = SharedLeaves{};
    out.leaf_of_block.assign(tree.blocks.size(), -1);
    for (const LeafRange& leaf : leaves) {  // else a group per leaf (at most 24 vertices and edges)
        lister.begin_group();
        lister.add_leaf(tree.blocks.data(), leaf);
        lister.end_group();
    }
    return out;
}

SharedLeafTable SharedLeaves::table() const {
    if (leaves.empty()) return SharedLeafTable{};
    return SharedLeafTable{leaf_of_block.data(), leaves.data(), groups.data(), vertices.data(), edges.data(), tris.data()};
}

size_t SharedLeaves::memory_bytes() const {
    return leaf_of_block.size() * sizeof(int32_t) + leaves.size() * sizeof(SharedLeaf) +
           groups.size() * sizeof(SharedGroup) + vertices.size() * sizeof(float) + edges.size() * sizeof(SharedEdge) +
           tris.size() * sizeof(SharedTri);
}

}  // namespace bbh
