#include "builder.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <stdexcept>
#include <thread>
#include <type_traits>

#include "threads.h"

namespace bbh {

BuilderKind builder_from_name(const std::string& name) {
    if (name == "median") return BuilderKind::Median;
    if (name == "sah") return BuilderKind::Sah;
    if (name == "sbvh") return BuilderKind::Sbvh;
    throw std::invalid_argument("unknown builder '" + name + "' (expected 'median', 'sah' or 'sbvh')");
}

const char* builder_name(BuilderKind kind) {
    return kind == BuilderKind::Median ? "median" : kind == BuilderKind::Sah ? "sah" : "sbvh";
}

namespace {

// Surface-area costs in double: float overflows for boxes beyond ~1e19 on a side.
double half_area(const Box& b) {
    const double ex = double(b.hi.x) - b.lo.x, ey = double(b.hi.y) - b.lo.y, ez = double(b.hi.z) - b.lo.z;
    return ex * ey + ey * ez + ez * ex;
}

// Volumes in double too; an empty box holds none.
double volume(const Box& b) {
    if (is_empty(b)) return 0.0;
    return (double(b.hi.x) - double(b.lo.x)) * (double(b.hi.y) - double(b.lo.y)) * (double(b.hi.z) - double(b.lo.z));
}

// mostly_empty's share: a leaf whose split sides hold less than this of its volume is split
// (0.5 rendered issue 23's scenes faster than 0.7: its closing note).
constexpr double kEmptyLeafVolume = 0.5;

struct PrimRef {
    Box box;  // the triangle's box, or (sbvh) the box of its part inside a node
    Vec3 centroid;
    int32_t index;
};

// sbvh's reference: the half-spaces of the spatial splits that cut it, kept apart from PrimRef
// so that the other builders move their references at their own size (the region made the
// 2.2M-triangle sah build 11 % slower).
struct SpatialRef : PrimRef {
    Box region = kAllSpace;
    bool cut = false;  // whether a split did
};

// The input triangles, for the spatial splits' clipping.
struct TriangleSource {
    const float* vertices;
    const int32_t* faces;
    Vec3 vertex(int32_t f, int c) const {
        const float* p = vertices + 3 * size_t(faces[3 * size_t(f) + size_t(c)]);
        return Vec3{p[0], p[1], p[2]};
    }
};

// Subtrees at least this large get their own thread while threads are left.
constexpr size_t kParallelMin = 4096;
// sbvh: spatial splits are tried only where the best object split's two boxes overlap by more
// than this fraction of the root's area (Stich, Friedrich and Dietrich 2009, who take 1e-5):
// elsewhere they seldom win, and their binning is the build's dearest step. On the bunny with
// 40 long slivers across it, 1e-3 kept 1e-5's box and triangle tests per ray (48.9, 12.8)
// at 72 ms of build instead of 486 (the bunny alone: 72 ms; sah 33).
constexpr double kSpatialOverlap = 1e-3;
// ... and only in nodes of more than this many references (four leaves of eight): below it their
// binning (each reference clipped against more bins, the deeper the node) took Suzanne's build
// from 2.1 to 3.9 ms for 0.1 % of its box tests (bbh.comparisons.builder_benchmark).
constexpr size_t kSpatialMinRefs = 32;

// The best binned object split of a node: cost = sum over both sides of half area x count.
struct ObjectSplit {
    double cost = kInf;
    int axis = -1;
    uint32_t bin = 0;
    Box left, right;
};

// The best spatial split: a plane at `pos` on `axis`; left and right as binned, with their
// reference counts (a straddling triangle counted on both sides).
struct SpatialSplit {
    double cost = kInf;
    int axis = -1;
    float pos = 0.0f;
    Box left, right;
    size_t left_count = 0, right_count = 0;
};

// The SAH sweep over one axis's bins: the planes between bins b and b + 1 priced as half area x
// references on either side, with the left side's references counted by `enters` (the
// references starting in a bin) and the right side's by `exits` (those ending in one); the
// object split counts each reference once in both. Calls plane(b, cost, left box, left count,
// right box, right count) for each plane.
struct BinSweep {
    std::vector<Box> right_box;
    std::vector<size_t> right_count;
    std::vector<double> right_cost;

    explicit BinSweep(uint32_t bins) : right_box(bins), right_count(bins), right_cost(bins) {}

    template <class Plane>
    void run(const std::vector<Box>& bin_box, const std::vector<size_t>& enters, const std::vector<size_t>& exits,
             Plane&& plane) {
        const uint32_t bins = uint32_t(bin_box.size());
        Box acc;
        size_t n = 0;
        for (uint32_t b = bins - 1; b > 0; --b) {  // from the right, then from the left
            acc.grow(bin_box[b]);
            n += exits[b];
            right_cost[b] = n ? half_area(acc) * double(n) : 0.0;
            right_box[b] = acc;
            right_count[b] = n;
        }
        acc = Box{};
        n = 0;
        for (uint32_t b = 0; b + 1 < bins; ++b) {
            acc.grow(bin_box[b]);
            n += enters[b];
            const double cost = (n ? half_area(acc) * double(n) : 0.0) + right_cost[b + 1];
            plane(b, cost, acc, n, right_box[b + 1], right_count[b + 1]);
        }
    }
};

template <class Ref>
class Builder {
    static constexpr bool kSpatial = std::is_same_v<Ref, SpatialRef>;

public:
    // tasks: how many subtree builds may run at once below this builder (1: sequential).
    Builder(std::vector<Ref>& refs, const BuildParams& p, const TriangleSource& tris, double root_area,
            BuiltTree& out, int tasks = 1)
        : refs_(refs), p_(p), tris_(tris), root_area_(root_area), out_(out), tasks_(tasks) {}

    // Builds the subtree over refs_[begin, end) and returns its node index; nodes are
    // appended in pre-order, so the left child is always the next node. budget: references
    // this subtree's spatial splits may add.
    int32_t build(size_t begin, size_t end, uint32_t depth, int32_t parent, size_t budget) {
        const int32_t index = int32_t(out_.nodes.size());
        out_.nodes.push_back(Node{});
        Box box;
        for (size_t k = begin; k < end; ++k) box.grow(refs_[k].box);
        const size_t count = end - begin;
        size_t mid = 0;
        uint32_t axis = 0;
        SpatialSplit spatial;
        const bool depth_left = depth + 1 < p_.max_depth;
        const bool split = depth_left && count > 1 && choose_split(begin, end, depth, box, budget, mid, axis, spatial);
        out_.depth = std::max(out_.depth, depth + 1);
        if (!split) {
            Node& leaf = out_.nodes[index];
            leaf = Node{box, -1, parent, 0, uint32_t(out_.prim_ids.size()), uint32_t(count), 0};
            for (size_t k = begin; k < end; ++k) out_.prim_ids.push_back(refs_[k].index);
            if constexpr (kSpatial)
                for (size_t k = begin; k < end; ++k)
                    if (refs_[k].cut) out_.clip.add(uint32_t(leaf.first + (k - begin)), refs_[k].region);
            leaf.skip = index + 1;
            ++out_.leaf_count;
            return index;
        }
        int32_t right;
        if (spatial.axis >= 0) {
            axis = uint32_t(spatial.axis);
            if constexpr (kSpatial) right = build_spatial_children(begin, end, depth, index, budget, spatial);
        } else {
            const size_t left_budget = share(budget, mid - begin, count);
            right = build_children(refs_, begin, mid, refs_, mid, end, depth, index, left_budget, budget - left_budget);
        }
        Node& node = out_.nodes[index];
        node = Node{box, right, parent, int32_t(out_.nodes.size()), 0, 0, axis};
        return index;
    }

private:
    static size_t share(size_t budget, size_t part, size_t whole) {
        return whole ? size_t(double(budget) * double(part) / double(whole)) : 0;
    }

    // Builds the left child over left[lb, le) (appended next) and the right one over
    // right[rb, re); returns the right child's index.
    int32_t build_children(std::vector<Ref>& left, size_t lb, size_t le, std::vector<Ref>& right, size_t rb,
                           size_t re, uint32_t depth, int32_t index, size_t left_budget, size_t right_budget) {
        if (tasks_ > 1 && le - lb >= kParallelMin && re - rb >= kParallelMin) {
            // The two subtrees touch disjoint references: the right one is built on another
            // thread into its own arrays and appended after the left one with its indices
            // shifted, which gives exactly the sequential build's pre-order arrays.
            BuiltTree sub;
            const int right_tasks = tasks_ / 2;
            const int left_tasks = tasks_ - right_tasks;
            std::thread worker([&] {
                Builder(right, p_, tris_, root_area_, sub, right_tasks).build(rb, re, depth + 1, -1, right_budget);
            });
            Builder(left, p_, tris_, root_area_, out_, left_tasks).build(lb, le, depth + 1, index, left_budget);
            worker.join();
            return splice(sub, index);
        }
        Builder(left, p_, tris_, root_area_, out_, tasks_).build(lb, le, depth + 1, index, left_budget);
        return Builder(right, p_, tris_, root_area_, out_, tasks_).build(rb, re, depth + 1, index, right_budget);
    }

    // Appends a subtree built on its own (root at 0, parent -1) as a child of `parent`.
    int32_t splice(const BuiltTree& sub, int32_t parent) {
        const int32_t node_base = int32_t(out_.nodes.size());
        const uint32_t prim_base = uint32_t(out_.prim_ids.size());
        for (Node n : sub.nodes) {
            if (n.right >= 0) n.right += node_base;
            n.parent = n.parent < 0 ? parent : n.parent + node_base;
            n.skip += node_base;
            if (n.is_leaf()) n.first += prim_base;
            out_.nodes.push_back(n);
        }
        out_.prim_ids.insert(out_.prim_ids.end(), sub.prim_ids.begin(), sub.prim_ids.end());
        out_.clip.append(sub.clip, prim_base);
        out_.depth = std::max(out_.depth, sub.depth);
        out_.leaf_count += sub.leaf_count;
        return node_base;
    }

    // Decides whether and where to split. An object split reorders refs_[begin, end) so that
    // [begin, mid) goes left; a spatial split is returned in `spatial` (axis >= 0).
    bool choose_split(size_t begin, size_t end, uint32_t depth, const Box& box, size_t budget, size_t& mid,
                      uint32_t& axis, SpatialSplit& spatial) {
        if (p_.builder == BuilderKind::Median) {
            if (end - begin <= p_.leaf_size) return false;
            axis = depth % 3;
            split_at_median(begin, end, axis, mid);
            return true;
        }
        return choose_sah_split(begin, end, box, budget, mid, axis, spatial);
    }

    void split_at_median(size_t begin, size_t end, uint32_t axis, size_t& mid) {
        mid = begin + (end - begin) / 2;
        std::nth_element(refs_.begin() + begin, refs_.begin() + mid, refs_.begin() + end,
                         [axis](const Ref& a, const Ref& b) { return a.centroid[axis] < b.centroid[axis]; });
    }

    bool choose_sah_split(size_t begin, size_t end, const Box& box, size_t budget, size_t& mid, uint32_t& axis,
                          SpatialSplit& spatial) {
        const size_t count = end - begin;
        Box cbox;
        for (size_t k = begin; k < end; ++k) cbox.grow(refs_[k].centroid);
        const ObjectSplit object = find_object_split(begin, end, cbox);
        const double area = half_area(box);
        const double leaf_cost = double(count);
        if (object.axis < 0) {
            // All centroids coincide: no plane separates them. Split by index so the
            // build still terminates; keep small sets as one leaf.
            if (count <= p_.leaf_size) return false;
            axis = 0;
            mid = begin + count / 2;
            return true;
        }
        double best_cost = object.cost;
        if constexpr (kSpatial) {
            const Box overlap = intersection(object.left, object.right);
            if (budget > 0 && count > kSpatialMinRefs && !is_empty(overlap) &&
                half_area(overlap) > kSpatialOverlap * root_area_) {
                SpatialSplit s = find_spatial_split(begin, end, box);
                if (s.axis >= 0 && s.cost < best_cost && s.left_count + s.right_count - count <= budget) {
                    best_cost = s.cost;
                    spatial = s;
                }
            }
        }
        const double split_cost = p_.sah_traversal_cost + (area > 0.0 ? best_cost / area : leaf_cost);
        if (split_cost >= leaf_cost && count <= p_.leaf_size && !mostly_empty(box, object)) {
            spatial = SpatialSplit{};
            return false;
        }
        if (spatial.axis >= 0) return true;
        axis = uint32_t(object.axis);
        const uint32_t bins = std::max<uint32_t>(2, p_.sah_bins);
        const double scale = double(bins) / (double(cbox.hi[axis]) - double(cbox.lo[axis]));
        const double lo = cbox.lo[axis];
        auto it = std::partition(refs_.begin() + begin, refs_.begin() + end, [&](const Ref& r) {
            return bin_of(r.centroid[axis], lo, scale, bins) <= object.bin;
        });
        mid = size_t(it - refs_.begin());
        return true;
    }

    // Whether a leaf's box would be mostly empty space that its object split leaves out: the
    // two sides' boxes together hold less than kEmptyLeafVolume of its volume (a floor and a
    // wall, a backdrop's panels). SAH's areas price rays that come from outside; a ray that
    // starts inside such a box (every ray in a room) always enters it and would test all its
    // triangles, where the sides' thin boxes let it pass.
    static bool mostly_empty(const Box& box, const ObjectSplit& split) {
        const double whole = volume(box);
        return whole > 0.0 && volume(split.left) + volume(split.right) < kEmptyLeafVolume * whole;
    }

    ObjectSplit find_object_split(size_t begin, size_t end, const Box& cbox) const {
        const size_t count = end - begin;
        const uint32_t bins = std::max<uint32_t>(2, p_.sah_bins);
        ObjectSplit best;
        std::vector<Box> bin_box(bins);
        std::vector<size_t> bin_count(bins);
        BinSweep sweep(bins);
        for (int a = 0; a < 3; ++a) {
            const double extent = double(cbox.hi[a]) - double(cbox.lo[a]);
            if (!(extent > 0.0)) continue;
            std::fill(bin_box.begin(), bin_box.end(), Box{});
            std::fill(bin_count.begin(), bin_count.end(), size_t(0));
            const double scale = double(bins) / extent;
            for (size_t k = begin; k < end; ++k) {
                const uint32_t b = bin_of(refs_[k].centroid[a], cbox.lo[a], scale, bins);
                bin_box[b].grow(refs_[k].box);
                ++bin_count[b];
            }
            sweep.run(bin_box, bin_count, bin_count,
                      [&](uint32_t b, double cost, const Box& l, size_t n, const Box& r, size_t) {
                          if (n > 0 && n < count && cost < best.cost) best = ObjectSplit{cost, a, b, l, r};
                      });
        }
        return best;
    }

    // The plane between spatial bins b - 1 and b of axis a over [lo, lo + extent].
    static float plane(double lo, double extent, uint32_t b, uint32_t bins) {
        return float(lo + extent * double(b) / double(bins));
    }

    // The binning's estimate of the boxes of the parts of triangle `index` (within `piece`) on
    // either side of the plane x[axis] = pos, in float: its vertices on each side and its edges'
    // crossings of the plane, cut to the plane and to `piece`. Either may come out empty where
    // the triangle's part inside `piece` lies on one side. The pieces the tree keeps are
    // clipped exactly instead (clipped_triangle_box, as the refit does).
    void split_estimate(int32_t index, const Box& piece, int axis, float pos, Box& left, Box& right) const {
        left = Box{};
        right = Box{};
        Vec3 v[3];
        for (int c = 0; c < 3; ++c) v[c] = tris_.vertex(index, c);
        for (int e = 0; e < 3; ++e) {
            const Vec3 p = v[e], q = v[(e + 1) % 3];
            if (p[axis] <= pos) left.grow(p);
            if (p[axis] >= pos) right.grow(p);
            if ((p[axis] < pos && q[axis] > pos) || (p[axis] > pos && q[axis] < pos)) {
                Vec3 x = p + (q - p) * ((pos - p[axis]) / (q[axis] - p[axis]));
                set_axis(x, axis, pos);
                left.grow(x);
                right.grow(x);
            }
        }
        if (!is_empty(left)) set_axis(left.hi, axis, std::min(left.hi[axis], pos));
        if (!is_empty(right)) set_axis(right.lo, axis, std::max(right.lo[axis], pos));
        left = intersection(left, piece);
        right = intersection(right, piece);
    }

    SpatialSplit find_spatial_split(size_t begin, size_t end, const Box& box) const {
        const uint32_t bins = std::max<uint32_t>(2, p_.sah_bins);
        SpatialSplit best;
        std::vector<Box> bin_box(bins);
        std::vector<size_t> entries(bins), exits(bins);
        BinSweep sweep(bins);
        for (int a = 0; a < 3; ++a) {
            const double lo = box.lo[a], extent = double(box.hi[a]) - lo;
            if (!(extent > 0.0)) continue;
            const double scale = double(bins) / extent;
            std::fill(bin_box.begin(), bin_box.end(), Box{});
            std::fill(entries.begin(), entries.end(), size_t(0));
            std::fill(exits.begin(), exits.end(), size_t(0));
            for (size_t k = begin; k < end; ++k) {
                const PrimRef& r = refs_[k];
                const uint32_t first = bin_of(r.box.lo[a], lo, scale, bins);
                const uint32_t last = std::max(first, bin_of(r.box.hi[a], lo, scale, bins));
                ++entries[first];
                ++exits[last];
                Box piece = r.box;
                for (uint32_t b = first; b < last; ++b) {
                    Box l, rest;
                    split_estimate(r.index, piece, a, plane(lo, extent, b + 1, bins), l, rest);
                    if (!is_empty(l)) bin_box[b].grow(l);
                    piece = rest;
                    if (is_empty(piece)) break;
                }
                if (!is_empty(piece)) bin_box[last].grow(piece);
            }
            sweep.run(bin_box, entries, exits,
                      [&](uint32_t b, double cost, const Box& l, size_t nl, const Box& r, size_t nr) {
                          if (nl > 0 && nr > 0 && cost < best.cost)
                              best = SpatialSplit{cost, a, plane(lo, extent, b + 1, bins), l, r, nl, nr};
                      });
        }
        return best;
    }

    // Sorts refs_[begin, end) to the two sides of a spatial split: a triangle on one side goes
    // there; one that straddles the plane goes whole to one side where that costs less than
    // its two parts ("reference unsplitting") or where the budget is spent, else it is split.
    // Falls back to halves by index where one side would be empty.
    int32_t build_spatial_children(size_t begin, size_t end, uint32_t depth, int32_t index, size_t budget,
                                   const SpatialSplit& s) {
        const size_t count = end - begin;
        std::vector<Ref> left, right;
        left.reserve(s.left_count);
        right.reserve(s.right_count);
        const double al = half_area(s.left), ar = half_area(s.right);
        const double nl = double(s.left_count), nr = double(s.right_count);
        for (size_t k = begin; k < end; ++k) {
            const Ref& r = refs_[k];
            if (r.box.hi[s.axis] <= s.pos) { left.push_back(r); continue; }
            if (r.box.lo[s.axis] >= s.pos) { right.push_back(r); continue; }
            // The two parts: the triangle clipped to the reference's region narrowed by the
            // plane (exactly, rounded outwards: a box holds all of its part), within its box.
            Box left_region = r.region, right_region = r.region;
            set_axis(left_region.hi, s.axis, std::min(left_region.hi[s.axis], s.pos));
            set_axis(right_region.lo, s.axis, std::max(right_region.lo[s.axis], s.pos));
            Vec3 tri[3];
            for (int c = 0; c < 3; ++c) tri[c] = tris_.vertex(r.index, c);
            const Box l = intersection(clipped_triangle_box(tri, left_region), r.box);
            const Box rr = intersection(clipped_triangle_box(tri, right_region), r.box);
            if (is_empty(rr)) { left.push_back(r); continue; }
            if (is_empty(l)) { right.push_back(r); continue; }
            Box whole_left = s.left, whole_right = s.right;
            whole_left.grow(r.box);
            whole_right.grow(r.box);
            const double split_cost = al * nl + ar * nr;
            const double to_left = half_area(whole_left) * nl + ar * (nr - 1.0);
            const double to_right = al * (nl - 1.0) + half_area(whole_right) * nr;
            const bool budget_left = left.size() + right.size() - (k - begin) < budget;
            if ((to_left < split_cost || !budget_left) && to_left <= to_right) {
                left.push_back(r);
            } else if (to_right < split_cost || !budget_left) {
                right.push_back(r);
            } else {
                left.push_back(SpatialRef{{l, (l.lo + l.hi) * 0.5f, r.index}, left_region, true});
                right.push_back(SpatialRef{{rr, (rr.lo + rr.hi) * 0.5f, r.index}, right_region, true});
            }
        }
        if (left.empty() || right.empty()) {  // a degenerate plane: halve by index
            const size_t mid = begin + count / 2;
            const size_t left_budget = share(budget, mid - begin, count);
            return build_children(refs_, begin, mid, refs_, mid, end, depth, index, left_budget, budget - left_budget);
        }
        const size_t added = left.size() + right.size() - count;
        const size_t rest = budget > added ? budget - added : 0;
        const size_t left_budget = share(rest, left.size(), left.size() + right.size());
        return build_children(left, 0, left.size(), right, 0, right.size(), depth, index, left_budget,
                              rest - left_budget);
    }

    static uint32_t bin_of(float c, double lo, double scale, uint32_t bins) {
        const double f = (double(c) - lo) * scale;
        const uint32_t b = f > 0.0 ? uint32_t(std::min(f, double(bins))) : 0u;
        return std::min(b, bins - 1);
    }

    std::vector<Ref>& refs_;
    const BuildParams& p_;
    const TriangleSource& tris_;
    double root_area_;
    BuiltTree& out_;
    int tasks_;
};

}  // namespace

Box clipped_triangle_box(const Vec3 p[3], const Box& region) {
    constexpr int kMaxVertices = 3 + 6;  // each plane adds at most one vertex
    double poly[kMaxVertices][3], next[kMaxVertices][3];
    int n = 3;
    for (int c = 0; c < 3; ++c) { poly[c][0] = p[c].x; poly[c][1] = p[c].y; poly[c][2] = p[c].z; }
    for (int a = 0; a < 3 && n > 0; ++a)
        for (int side = 0; side < 2 && n > 0; ++side) {
            const float plane = side ? region.hi[a] : region.lo[a];
            if (!std::isfinite(plane)) continue;
            auto inside = [&](const double* v) { return side ? v[a] <= plane : v[a] >= plane; };
            int m = 0;
            for (int i = 0; i < n; ++i) {
                const double* u = poly[i];
                const double* v = poly[(i + 1) % n];
                if (inside(u)) { for (int k = 0; k < 3; ++k) next[m][k] = u[k]; ++m; }
                if (inside(u) != inside(v)) {
                    const double t = (double(plane) - u[a]) / (v[a] - u[a]);
                    for (int k = 0; k < 3; ++k) next[m][k] = u[k] + (v[k] - u[k]) * t;
                    next[m][a] = plane;
                    ++m;
                }
            }
            n = m;
            for (int i = 0; i < n; ++i) for (int k = 0; k < 3; ++k) poly[i][k] = next[i][k];
        }
    Box b;
    for (int i = 0; i < n; ++i) grow_outwards(b, poly[i]);
    return n ? intersection(b, region) : Box{};
}

namespace {

void scale_tree(BuiltTree& t, const TreeFrame& frame) {
    const float s = float(std::ldexp(1.0, frame.exp));
    auto scale = [s](Vec3& p) { p = p * s; };
    for (Node& n : t.nodes) {
        scale(n.box.lo);
        scale(n.box.hi);
        n.box = stored_box(n.box);
    }
    for (Vec3& p : t.verts) scale(p);
    t.frame_exp = frame.exp;
    t.fast_limits = frame.limits;
}

// Threads for one build: BuildParams::threads, else BBH_BUILD_THREADS, else every hardware thread.
int build_threads(const BuildParams& p) {
    if (p.threads > 0) return p.threads;
    if (const char* env = std::getenv("BBH_BUILD_THREADS")) {
        const int n = std::atoi(env);
        if (n > 0) return n;
    }
    return hardware_threads();
}

// The tree over the triangles, with references of type Ref (the sbvh builder's carry regions).
template <class Ref>
void build_over(const TriangleSource& tris, size_t face_count, const BuildParams& params, BuiltTree& out) {
    std::vector<Ref> refs(face_count);
    for (size_t f = 0; f < face_count; ++f) {
        Box b;
        for (int c = 0; c < 3; ++c) b.grow(tris.vertex(int32_t(f), c));
        refs[f].box = b;
        refs[f].centroid = (b.lo + b.hi) * 0.5f;
        refs[f].index = int32_t(f);
    }
    // From the boxes in input order, as brute_force does for the same triangles.
    const TreeFrame frame = tree_frame(face_count, [&](size_t f) { return refs[f].box; });
    Box root;
    for (const Ref& r : refs) root.grow(r.box);
    const size_t budget = params.builder == BuilderKind::Sbvh
                              ? size_t(double(std::max(params.split_budget, 0.0f)) * double(face_count)) : 0;
    out.nodes.reserve(2 * face_count);
    out.prim_ids.reserve(face_count + budget);
    Builder<Ref>(refs, params, tris, half_area(root), out, build_threads(params)).build(0, face_count, 0, -1, budget);
    out.verts.resize(3 * out.prim_ids.size());
    for (size_t k = 0; k < out.prim_ids.size(); ++k) {
        const int32_t f = out.prim_ids[k];
        for (int c = 0; c < 3; ++c) out.verts[3 * k + c] = tris.vertex(f, c);
    }
    // Built in world space (the structure does not depend on the scale), then stored scaled.
    scale_tree(out, frame);
}

}  // namespace

BuiltTree build_tree(const float* vertices, size_t vertex_count, const int32_t* faces, size_t face_count,
                     const BuildParams& params) {
    if (params.leaf_size < 1) throw std::invalid_argument("leaf_size must be at least 1");
    if (params.max_depth < 1 || params.max_depth > kMaxDepth)
        throw std::invalid_argument("max_depth must be between 1 and " + std::to_string(kMaxDepth));
    (void)vertex_count;
    BuiltTree out;
    out.face_count = uint32_t(face_count);
    if (face_count == 0) return out;  // no nodes: every ray misses
    const TriangleSource tris{vertices, faces};
    if (params.builder == BuilderKind::Sbvh)
        build_over<SpatialRef>(tris, face_count, params, out);
    else
        build_over<PrimRef>(tris, face_count, params, out);
    return out;
}

}  // namespace bbh
