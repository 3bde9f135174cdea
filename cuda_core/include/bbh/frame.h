// The frame a tree is stored in (a power of two, chosen from the mesh's extents) and the two
// per-ray limits of fast mode that follow from it: which origins the fast tests can serve at
// all, and which ones may take the fused 8-wide slab planes. Built once per tree on the host
// (builder.h: tree_frame), read by every traversal on the host and the device.
#pragma once
#include "box.h"

namespace bbh {

// The frame's scale 2^k is as large as Moller-Trumbore's products allow for every ray fast mode
// serves, so that small triangles keep the most of float's range. Its largest product, t's
// numerator e2 . ((o - p0) x e1), multiplies two edges (each below the largest triangle side S
// per component) and o - p0 (below 129 E for the origins fast mode serves: within 2^6 extents E
// of the mesh's box, kFarOriginBits below), so it stays below 3 * 2 * 129 E S^2 < 2^9.6 E S^2;
// the determinant (< 12 S^2) and the barycentrics' numerators (< 1548 E S) far below that.
// Hence E S^2 < 2^kProductBits in the frame: 2^127.6 at most, finite. Triangles whose t
// numerator (for a ray from nearby, a product of three of their own sizes s) would leave the
// normal range, s^3 < 2^-126, are the other end: about 2^-81 of (E S^2)^(1/3). (Sized to the
// typical triangle, the frame overflowed on meshes whose triangles span many decades, and
// origins far away overflowed it whatever the frame: issue 24.)
constexpr int kProductBits = 118;
// Coordinates (and the region of origins fast mode serves, at most 259 times the largest) stay
// below 2^kCoordBits 259 < 2^128 in the frame.
constexpr int kCoordBits = 119;

// Fast mode serves an origin within 2^kFarOriginBits extents of the mesh's box (E = the box's
// largest side); rays from farther go through the robust tests. Why: the fast tests start from
// o - p, rounded to eps |o - p| (eps = 2^-24), and every later product inherits that error, so
// the error of a ray's position relative to the triangles grows linearly with the distance D of
// its origin: from D = 2^k E it is 2^k times that of a ray starting at the box, 2^(k-24) E
// absolute. With these rays sent the fast way, fast mode's false hits and leaks stayed at
// Mitsuba's (Embree's) up to about 2^8 E and rose above them from about 2^10 E (issue 24's
// sweep over Suzanne, the icosahedron and the bunny); 2^6 keeps a margin of four.
// tests/test_core_far_origins.py holds fast mode to Mitsuba's counts from 2^4 to 2^30 E.
constexpr int kFarOriginBits = 6;

// The fused 8-wide slab planes (wide8_slab.h: plane * inv - o * inv, one rounding) add the rounding
// of o * inv, an error of eps |o| |inv| in t that does not shrink with the distance to the box:
// for a mesh far from the world's origin (|o| >> E) it culls boxes that the ray enters, and the
// packet and one-ray walks, which visit in different orders, then disagree. Fused planes are
// used only where every |o_a| <= kFusedOriginExtents E: their extra error is then below the
// unfused form's own rounding for boxes a few extents away.
constexpr float kFusedOriginExtents = 4.0f;

// Fast mode's per-ray limits, in the frame's units.
struct FastModeLimits {
    // Origins inside this box take the fast tests, others the robust ones. The default, every
    // origin, is for views built without a mesh.
    Box fast_origins{{-kInf, -kInf, -kInf}, {kInf, kInf, kInf}};
    // Fast 8-wide slabs are fused for rays with every |o_a| at most this.
    float fused_origin_limit = kInf;

    BBH_HD bool fast_origin(Vec3 o) const {
        return o.x >= fast_origins.lo.x && o.x <= fast_origins.hi.x && o.y >= fast_origins.lo.y &&
               o.y <= fast_origins.hi.y && o.z >= fast_origins.lo.z && o.z <= fast_origins.hi.z;
    }
};

// A tree's frame: world point p is stored as p 2^exp (exact, barring subnormals), and the
// limits that follow from the mesh (builder.h: tree_frame).
struct TreeFrame {
    int32_t exp = 0;
    FastModeLimits limits;
};

}  // namespace bbh
