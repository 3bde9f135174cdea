// The 8-wide BBH's node and the view a traversal reads: each node holds its eight children's
// boxes (structure of arrays: one AVX register per box plane), leaves hold triangles in the
// 4-wide blocks of wide.h. Built by collapsing the binary tree (src/wide_builder.cpp).
//
// One source, three targets: compiled with AVX2 (src/isa/isa_avx2.cpp) or AVX-512
// (src/isa/isa_avx512.cpp) the 8-wide headers use those instructions (BBH_AVX2); anywhere else
// (the default x86-64 build, the scalar test build, the CUDA device) they run plain loops, with
// the very same operations in the same order, so every target returns bitwise the same hits
// and counters.
#pragma once
#include "node.h"
#include "shared_leaf.h"
#include "wide.h"

#if !defined(BBH_NO_SIMD) && !defined(__CUDACC__) && defined(__AVX2__)
#include <immintrin.h>
#define BBH_AVX2 1
#else
#define BBH_AVX2 0
#endif

namespace bbh {

constexpr int kWide8Width = 8;
// Each level pushes at most seven children; wide depth <= binary depth <= kMaxDepth.
constexpr int kWide8Stack = (kWide8Width - 1) * int(kMaxDepth) + 1;

struct alignas(64) Node8 {
    // [axis][child]. An empty slot has lo = +inf and hi = -inf: its near plane is +inf and its
    // far plane -inf whichever the ray's direction, so it misses every ray (even with tmax = inf)
    // and needs no mask.
    float lo[3][kWide8Width];
    float hi[3][kWide8Width];
    int32_t child[kWide8Width];       // inner child: Node8 index; leaf: first TriBlock; empty: -1
    uint32_t leaf_tris[kWide8Width];  // leaf: triangle count; inner or empty: 0
};
static_assert(sizeof(Node8) == 256, "8-wide node is four cache lines");

// Trees of more nodes than this (~128 KB of nodes, several times that in triangles) outgrow
// the L1 and L2 caches under incoherent rays: their traversal prefetches each entered child.
// Smaller ones stay cached, and the prefetches would only cost instructions.
constexpr uint32_t kWide8PrefetchNodes = 512;

// Trees of at most this many nodes are traced as packets whatever the rays (wide8_batch.h).
constexpr uint32_t kPacketTreeNodes = 8;

struct Wide8View {
    const Node8* nodes = nullptr;
    uint32_t node_count = 0;
    const TriBlock* blocks = nullptr;
    bool prefetch = false;
    SharedLeafTable shared{};  // the robust packets' shared-vertex leaves, where the tree has them
    float fused_origin_limit = kInf;  // FastModeLimits': which rays take the fused slab planes
};

BBH_HD Wide8View make_wide8_view(const BBHView& bvh) {
    return Wide8View{bvh.wide8_nodes, bvh.wide8_node_count, bvh.wide8_blocks, bvh.wide8_node_count > kWide8PrefetchNodes,
                     SharedLeafTable{}, bvh.fast_limits.fused_origin_limit};
}

}  // namespace bbh
