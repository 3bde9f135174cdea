#include "tree_layouts.h"

#include <chrono>

namespace bbh {

namespace {

template <class F>
double timed(F&& f) {
    const auto start = std::chrono::steady_clock::now();
    f();
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

size_t binary_bytes(const BuiltTree& t) {
    return t.nodes.size() * sizeof(Node) + t.verts.size() * sizeof(Vec3) + t.prim_ids.size() * sizeof(int32_t) +
           t.clip.bytes();
}

}  // namespace

void TreeLayouts::prepare(Traversal traversal) {
    if (traversal == Traversal::Wide && !wide_built) {
        wide_build_seconds = timed([&] { wide = collapse_to_wide(tree); });
        wide_built = true;
    }
    if (traversal == Traversal::Wide8 && !wide8_built) {
        wide_build_seconds = timed([&] {
            wide8 = collapse_to_wide8(tree);
            share_small_leaves();
        });
        wide8_built = true;
    }
}

void TreeLayouts::share_small_leaves() {
    wide8_shared = wide8.nodes.size() <= kPacketTreeNodes ? share_leaf_vertices(wide8) : SharedLeaves{};
}

BBHView TreeLayouts::view() const {
    BBHView v = tree.view();
    v.wide_nodes = wide.nodes.data();
    v.wide_node_count = uint32_t(wide.nodes.size());
    v.wide_blocks = wide.blocks.data();
    v.wide_block_count = uint32_t(wide.blocks.size());
    v.wide8_nodes = wide8.nodes.data();
    v.wide8_node_count = uint32_t(wide8.nodes.size());
    v.wide8_blocks = wide8.blocks.data();
    v.wide8_block_count = uint32_t(wide8.blocks.size());
    v.wide8_shared = wide8_shared.table();
    return v;
}

size_t TreeLayouts::layout_bytes(Traversal traversal) const {
    if (traversal == Traversal::Wide) return wide.memory_bytes();
    if (traversal == Traversal::Wide8) return wide8.memory_bytes() + wide8_shared.memory_bytes();
    return binary_bytes(tree);
}

size_t TreeLayouts::memory_bytes() const {
    return binary_bytes(tree) + wide.memory_bytes() + wide8.memory_bytes() + wide8_shared.memory_bytes();
}

}  // namespace bbh
