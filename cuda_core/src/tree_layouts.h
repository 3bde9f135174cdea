// A built binary tree and the wide layouts collapsed from it, each built on the first trace
// that needs it (scenes that never ask pay nothing). Shared by the Python module's Tree and the
// Mitsuba shape plugin's MeshAccel.
#pragma once
#include "bbh/traversal.h"
#include "builder.h"
#include "shared_leaf_builder.h"
#include "wide_builder.h"

namespace bbh {

struct TreeLayouts {
    BuiltTree tree;
    WideTree wide;
    bool wide_built = false;
    Wide8Tree wide8;
    bool wide8_built = false;
    SharedLeaves wide8_shared;  // trees that every group of rays traces as a packet
    double wide_build_seconds = 0.0;  // of the last wide layout built

    // Builds the layout `traversal` reads if it is missing. Not thread-safe: callers serialise.
    void prepare(Traversal traversal);
    // The robust packets' shared-vertex leaves, for 8-wide trees small enough to be traced
    // as packets whatever the rays (after the collapse, and again after a refit).
    void share_small_leaves();
    BBHView view() const;
    // What one traversal reads: the binary layout, or the 4- or 8-wide one.
    size_t layout_bytes(Traversal traversal) const;
    size_t memory_bytes() const;  // every layout built so far
};

}  // namespace bbh
