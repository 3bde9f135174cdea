// Collapses a built binary tree into the 4-wide and 8-wide layouts (wide.h, wide8_node.h).
#pragma once
#include <vector>
#include "bbh/wide.h"
#include "bbh/wide8_node.h"
#include "builder.h"

namespace bbh {

struct WideTree {
    std::vector<WideNode> nodes;
    std::vector<TriBlock> blocks;
    ClipRegions lane_clip;  // sbvh: BuiltTree::clip by block lane (block * 4 + lane)
    size_t memory_bytes() const {
        return nodes.size() * sizeof(WideNode) + blocks.size() * sizeof(TriBlock) + lane_clip.bytes();
    }
};

WideTree collapse_to_wide(const BuiltTree& tree);

// The 8-wide layout (wide8_node.h) with its own triangle blocks.
struct Wide8Tree {
    std::vector<Node8> nodes;
    std::vector<TriBlock> blocks;
    ClipRegions lane_clip;  // as WideTree's
    size_t memory_bytes() const {
        return nodes.size() * sizeof(Node8) + blocks.size() * sizeof(TriBlock) + lane_clip.bytes();
    }
};

Wide8Tree collapse_to_wide8(const BuiltTree& tree);

}  // namespace bbh
