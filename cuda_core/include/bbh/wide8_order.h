// The 8-wide walk's memory and ordering helpers: prefetching a hit child, and the order in
// which three or more hit children are pushed (far_first_key; a sorting network in AVX2).
#pragma once
#include "wide8_node.h"

namespace bbh {
namespace detail {

#if BBH_AVX2
// Fetches child k of node n (its node, or its first triangle blocks: four cache lines).
inline void prefetch_child(const Wide8View& w, const Node8& n, int k) {
    const char* p = n.leaf_tris[k] ? reinterpret_cast<const char*>(w.blocks + n.child[k])
                                   : reinterpret_cast<const char*>(w.nodes + n.child[k]);
    _mm_prefetch(p, _MM_HINT_T0);
    _mm_prefetch(p + 64, _MM_HINT_T0);
    _mm_prefetch(p + 128, _MM_HINT_T0);
    _mm_prefetch(p + 192, _MM_HINT_T0);
}
#endif

// Three or more hit children are pushed far-first by one sort of integer keys: the entry
// distance's bits made monotone as a signed integer, the low three bits replaced by the slot.
// Keys are distinct, so their order is one order on every target; near-equal distances (within
// eight units in the last place) fall back to slot order, which only changes the visiting order,
// not the hit (ties go by triangle index, nearer_by_prim). Misses get a key below any hit's.
BBH_HD int32_t far_first_key(float dist, int slot) {
#if defined(__CUDA_ARCH__)
    int32_t bits = __float_as_int(dist);
#else
    int32_t bits;
    __builtin_memcpy(&bits, &dist, sizeof bits);
#endif
    bits ^= int32_t(uint32_t(bits >> 31) >> 1);  // negative floats: flip the magnitude bits
    return (bits & ~7) | slot;
}

#if BBH_AVX2
// One layer of a sorting network: each lane meets its partner lane; the lower lane of each
// pair (a bit of KeepMax) keeps the larger key.
template <int KeepMax>
inline __m256i sort_layer(__m256i key, __m256i partner) {
    return _mm256_blend_epi32(_mm256_min_epi32(key, partner), _mm256_max_epi32(key, partner), KeepMax);
}

// The slots set in an eight-bit mask, in increasing order, packed into the low lanes (three bits
// each): one row per mask, for the any-hit walk's unordered pushes in three vector stores.
constexpr uint32_t packed_slots(uint32_t mask) {
    uint32_t row = 0;
    int n = 0;
    for (int k = 0; k < 8; ++k)
        if (mask >> k & 1) row |= uint32_t(k) << (3 * n++);
    return row;
}
struct PackedSlotTable {
    uint32_t row[256];
    constexpr PackedSlotTable() : row{} {
        for (uint32_t m = 0; m < 256; ++m) row[m] = packed_slots(m);
    }
};
inline constexpr PackedSlotTable kPackedSlots{};

// The permutation that packs the lanes set in mask into the low lanes, in slot order.
BBH_INLINED __m256i packed_lanes(uint32_t mask) {
    const __m256i row = _mm256_set1_epi32(int32_t(kPackedSlots.row[mask]));
    return _mm256_and_si256(_mm256_srlv_epi32(row, _mm256_setr_epi32(0, 3, 6, 9, 12, 15, 18, 21)), _mm256_set1_epi32(7));
}

// far_first_key of each lane (AVX2): the hit lanes' (mask) keys, miss_key in the others.
BBH_INLINED __m256i far_first_keys(__m256 dist, uint32_t mask, __m256i miss_key) {
    const __m256i slot = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    __m256i bits = _mm256_castps_si256(dist);
    bits = _mm256_xor_si256(bits, _mm256_srli_epi32(_mm256_srai_epi32(bits, 31), 1));
    const __m256i hit_key = _mm256_or_si256(_mm256_andnot_si256(_mm256_set1_epi32(7), bits), slot);
    const __m256i hit = _mm256_cmpgt_epi32(
        _mm256_and_si256(_mm256_set1_epi32(int32_t(mask)), _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128)),
        _mm256_setzero_si256());
    return _mm256_blendv_epi8(miss_key, hit_key, hit);
}

// The slots of a node's hit children (mask) sorted by far_first_key, largest first, in lanes
// 0..popcount(mask)-1: the 19-comparator sorting network for eight keys, six layers of a
// shuffle, a min, a max and a blend each, branch-free (the branches of an insertion sort
// mispredict on incoherent rays).
BBH_INLINED __m256i sort_slots_far_first(__m256 dist, uint32_t mask) {
    const __m256i slot = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    __m256i key = far_first_keys(dist, mask, _mm256_or_si256(_mm256_set1_epi32(INT32_MIN), slot));
    key = sort_layer<0x33>(key, _mm256_shuffle_epi32(key, _MM_SHUFFLE(1, 0, 3, 2)));  // (0,2)(1,3)(4,6)(5,7)
    key = sort_layer<0x0F>(key, _mm256_permute2x128_si256(key, key, 1));             // (0,4)(1,5)(2,6)(3,7)
    key = sort_layer<0x55>(key, _mm256_shuffle_epi32(key, _MM_SHUFFLE(2, 3, 0, 1)));  // (0,1)(2,3)(4,5)(6,7)
    key = sort_layer<0x0C>(key, _mm256_permutevar8x32_epi32(key, _mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7)));
    key = sort_layer<0x0A>(key, _mm256_permutevar8x32_epi32(key, _mm256_setr_epi32(0, 4, 2, 6, 1, 5, 3, 7)));
    key = sort_layer<0x2A>(key, _mm256_permutevar8x32_epi32(key, _mm256_setr_epi32(0, 2, 1, 4, 3, 6, 5, 7)));
    return _mm256_and_si256(key, _mm256_set1_epi32(7));
}

// The slot of the hit child with the smallest far_first_key: the last of sort_slots_far_first,
// found by a three-step minimum, so that the walk's next node does not wait for the sort.
BBH_INLINED int nearest_slot(__m256 dist, uint32_t mask) {
    __m256i key = far_first_keys(dist, mask, _mm256_set1_epi32(INT32_MAX));
    key = _mm256_min_epi32(key, _mm256_permute2x128_si256(key, key, 1));
    key = _mm256_min_epi32(key, _mm256_shuffle_epi32(key, _MM_SHUFFLE(1, 0, 3, 2)));
    key = _mm256_min_epi32(key, _mm256_shuffle_epi32(key, _MM_SHUFFLE(2, 3, 0, 1)));
    return _mm_cvtsi128_si32(_mm256_castsi256_si128(key)) & 7;
}
#endif

}  // namespace detail
}  // namespace bbh
