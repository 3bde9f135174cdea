// Small trees' leaves with their vertices and edges listed once (the robust packet test of
// wide8_packet.h shears each vertex, and evaluates each edge function with its error bound, once
// per packet instead of once per triangle that uses it: a closed mesh has about half a vertex and
// one and a half edges per triangle). Host only; a tree without the table (large trees, the
// GPU's) tests triangle by triangle.
#pragma once
#include <cstdint>

namespace bbh {

constexpr int kSharedLeafMaxTris = 8;  // leaves of more triangles are not listed
// A group: the vertices and edges of a whole tiny tree, or else of one leaf (at most 24 and 24).
constexpr int kSharedGroupMaxVerts = 32;
constexpr int kSharedGroupMaxEdges = 64;

struct SharedGroup {
    uint32_t first_vertex, first_edge;
    uint32_t vertex_count, edge_count;
};

// A leaf: its group and its first triangle (in SharedLeafTable::tris).
struct SharedLeaf {
    uint32_t group, first_tri;
};

// An edge from -> to (group-local vertex ids); its edge function is to.x from.y - to.y from.x.
struct SharedEdge {
    uint8_t from, to;
};

// The per-packet values of a group (wide8_packet.h: SharedGroupLanes), one 32-byte slot each:
// per vertex x, y, z, err, mag; per edge its value both ways round, its signs (positive,
// negative, positive again) and whether it is decided.
namespace shared_slot {
constexpr int kX = 0, kY = kX + kSharedGroupMaxVerts, kZ = kY + kSharedGroupMaxVerts,
              kErr = kZ + kSharedGroupMaxVerts, kMag = kErr + kSharedGroupMaxVerts,
              kValue = kMag + kSharedGroupMaxVerts, kSigns = kValue + 2 * kSharedGroupMaxEdges,
              kSure = kSigns + 3 * kSharedGroupMaxEdges, kCount = kSure + kSharedGroupMaxEdges;
constexpr int kBytes = 32;
}  // namespace shared_slot

// A triangle (in block order: triangle i of a leaf is lane i % 4 of its block i / 4) as byte
// offsets of the slots it reads: for vertex i of (p0, p1, p2) its z, for edge i (the one
// opposite vertex i: (p1, p2), (p2, p0), (p0, p1)) its value and signs the way the triangle
// runs it, and whether it is decided. Offsets, not ids, so that the test does no arithmetic on them.
struct SharedTri {
    uint16_t z[3], value[3], signs[3], sure[3];
};

struct SharedLeafTable {
    const int32_t* leaf_of_block = nullptr;  // a leaf's first block -> its SharedLeaf; -1 otherwise
    const SharedLeaf* leaves = nullptr;
    const SharedGroup* groups = nullptr;
    const float* vertices = nullptr;  // x, y, z per vertex
    const SharedEdge* edges = nullptr;
    const SharedTri* tris = nullptr;
};

}  // namespace bbh
