// Collapses a built binary tree into the 4-wide layout (wide.h).
#pragma once
#include <vector>
#include "bbh/wide.h"
#include "builder.h"

namespace bbh {

struct WideTree {
    std::vector<WideNode> nodes;
    std::vector<TriBlock> blocks;
    size_t memory_bytes() const { return nodes.size() * sizeof(WideNode) + blocks.size() * sizeof(TriBlock); }
};

WideTree collapse_to_wide(const BuiltTree& tree);

}  // namespace bbh
