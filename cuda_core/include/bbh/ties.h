// The tie rules: which of two hits at the same t wins.
#pragma once
#include "ray.h"

namespace bbh {

// The rule a leaf's triangle tests apply at equal t: the hit found first stays (the binary and
// 4-wide walks, which reach the leaves in one fixed order), or the lower triangle index wins
// (the 8-wide walks and their packets, whose visiting order may differ between ISAs and paths).
enum class Ties { FirstFound, LowerPrim };

// Whether a hit at (t, prim) replaces best when ties go to the lower triangle index, as in the
// brute-force reference (input order, strict <): the 8-wide traversals use it so that their
// closest hit does not depend on the order in which they reach the leaves.
BBH_HD bool nearer_by_prim(float t, int32_t prim, const Hit& best) {
    return t < best.t || (t == best.t && prim < best.prim);
}

// The watertight test compares t with its range in scaled form (t * det against tmax * det), so
// a pair whose rounded t equals tmax may fail it. The 8-wide robust walks pass it this limit,
// a few units in the last place above the best t, and then decide by nearer_by_prim on the
// rounded t: ties at equal t go to the lower triangle index whatever the visiting order.
constexpr float kTieSlack = 9.5367432e-7f;  // 2^-20: eight units in the last place
BBH_HD float tie_limit(float best_t) { return best_t + (best_t < 0.0f ? -best_t : best_t) * kTieSlack; }

}  // namespace bbh
