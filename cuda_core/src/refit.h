// Refitting a built tree to moved vertices: the same faces and the same tree, its triangles
// rewritten and its boxes recomputed bottom up, with no rebuild. What Mitsuba's users do when
// they optimise vertex positions through mi.traverse: the topology stays, the geometry moves.
#pragma once
#include <cstddef>
#include <cstdint>
#include "tree_layouts.h"

namespace bbh {

// Rewrites every layout `layouts` holds (the binary one where it still has its nodes, the 4-
// and 8-wide ones where built, the small trees' shared-vertex leaves) for new vertex positions
// of the same faces. The frame 2^k is chosen again for the new triangles, as a build would.
// vertices: vertex_count x 3 floats, faces: face_count x 3 indices, both validated by the
// caller; face_count must be the count the tree was built for.
void refit_layouts(TreeLayouts& layouts, const float* vertices, const int32_t* faces, size_t face_count);

// The surface-area cost of the layout `traversal` reads, relative to its root's box: each
// node visit counts 1 and each leaf its triangle-test steps (one triangle for the binary
// layout, a block of four or two blocks per step for the wide ones), weighted by the area of
// the box that leads to it. Only ratios mean something: a refitted tree whose cost grew past
// a threshold of its built cost is worth rebuilding.
double sah_cost(const TreeLayouts& layouts, Traversal traversal);

}  // namespace bbh
