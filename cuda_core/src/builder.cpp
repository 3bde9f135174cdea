#include "builder.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <stdexcept>
#include <thread>

#include "threads.h"

namespace bbh {

BuilderKind builder_from_name(const std::string& name) {
    if (name == "median") return BuilderKind::Median;
    if (name == "sah") return BuilderKind::Sah;
    throw std::invalid_argument("unknown builder '" + name + "' (expected 'median' or 'sah')");
}

const char* builder_name(BuilderKind kind) { return kind == BuilderKind::Median ? "median" : "sah"; }

namespace {

// Surface-area costs in double: float overflows for boxes beyond ~1e19 on a side.
double half_area(const Box& b) {
    const double ex = double(b.hi.x) - b.lo.x, ey = double(b.hi.y) - b.lo.y, ez = double(b.hi.z) - b.lo.z;
    return ex * ey + ey * ez + ez * ex;
}

struct PrimRef {
    Box box;
    Vec3 centroid;
    int32_t index;
};

// Subtrees at least this large get their own thread while threads are left.
constexpr size_t kParallelMin = 4096;

class Builder {
public:
    // tasks: how many subtree builds may run at once below this builder (1: sequential).
    Builder(std::vector<PrimRef>& refs, const BuildParams& p, BuiltTree& out, int tasks = 1)
        : refs_(refs), p_(p), out_(out), tasks_(tasks) {}

    // Builds the subtree over refs_[begin, end) and returns its node index; nodes are
    // appended in pre-order, so the left child is always the next node.
    int32_t build(size_t begin, size_t end, uint32_t depth, int32_t parent) {
        const int32_t index = int32_t(out_.nodes.size());
        out_.nodes.push_back(Node{});
        Box box;
        for (size_t k = begin; k < end; ++k) box.grow(refs_[k].box);
        const size_t count = end - begin;
        size_t mid = 0;
        uint32_t axis = 0;
        const bool depth_left = depth + 1 < p_.max_depth;
        const bool split = depth_left && count > 1 && choose_split(begin, end, depth, box, mid, axis);
        out_.depth = std::max(out_.depth, depth + 1);
        if (!split) {
            Node& leaf = out_.nodes[index];
            leaf = Node{box, -1, parent, 0, uint32_t(out_.prim_ids.size()), uint32_t(count), 0};
            for (size_t k = begin; k < end; ++k) out_.prim_ids.push_back(refs_[k].index);
            leaf.skip = index + 1;
            ++out_.leaf_count;
            return index;
        }
        int32_t right;
        if (tasks_ > 1 && mid - begin >= kParallelMin && end - mid >= kParallelMin) {
            // The two subtrees touch disjoint ranges of refs_: the right one is built on another
            // thread into its own arrays and appended after the left one with its indices
            // shifted, which gives exactly the sequential build's pre-order arrays.
            BuiltTree sub;
            const int right_tasks = tasks_ / 2;
            tasks_ -= right_tasks;
            std::thread worker([&] { Builder(refs_, p_, sub, right_tasks).build(mid, end, depth + 1, -1); });
            build(begin, mid, depth + 1, index);
            worker.join();
            tasks_ += right_tasks;
            right = splice(sub, index);
        } else {
            build(begin, mid, depth + 1, index);
            right = build(mid, end, depth + 1, index);
        }
        Node& node = out_.nodes[index];
        node = Node{box, right, parent, int32_t(out_.nodes.size()), 0, 0, axis};
        return index;
    }

private:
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
        out_.depth = std::max(out_.depth, sub.depth);
        out_.leaf_count += sub.leaf_count;
        return node_base;
    }

    // Decides whether and where to split; reorders refs_[begin, end) so that [begin, mid)
    // goes left.
    bool choose_split(size_t begin, size_t end, uint32_t depth, const Box& box, size_t& mid, uint32_t& axis) {
        if (p_.builder == BuilderKind::Median) {
            if (end - begin <= p_.leaf_size) return false;
            axis = depth % 3;
            split_at_median(begin, end, axis, mid);
            return true;
        }
        return choose_sah_split(begin, end, box, mid, axis);
    }

    void split_at_median(size_t begin, size_t end, uint32_t axis, size_t& mid) {
        mid = begin + (end - begin) / 2;
        std::nth_element(refs_.begin() + begin, refs_.begin() + mid, refs_.begin() + end,
                         [axis](const PrimRef& a, const PrimRef& b) { return a.centroid[axis] < b.centroid[axis]; });
    }

    bool choose_sah_split(size_t begin, size_t end, const Box& box, size_t& mid, uint32_t& axis) {
        const size_t count = end - begin;
        Box cbox;
        for (size_t k = begin; k < end; ++k) cbox.grow(refs_[k].centroid);
        const uint32_t bins = std::max<uint32_t>(2, p_.sah_bins);
        double best_cost = kInf;
        int best_axis = -1;
        uint32_t best_bin = 0;
        std::vector<Box> bin_box(bins);
        std::vector<uint32_t> bin_count(bins);
        std::vector<double> right_cost(bins);
        for (int a = 0; a < 3; ++a) {
            const double extent = double(cbox.hi[a]) - double(cbox.lo[a]);
            if (!(extent > 0.0)) continue;
            std::fill(bin_box.begin(), bin_box.end(), Box{});
            std::fill(bin_count.begin(), bin_count.end(), 0u);
            const double scale = double(bins) / extent;
            for (size_t k = begin; k < end; ++k) {
                const uint32_t b = bin_of(refs_[k].centroid[a], cbox.lo[a], scale, bins);
                bin_box[b].grow(refs_[k].box);
                ++bin_count[b];
            }
            // Sweep from the right, then from the left, pricing every plane between bins.
            Box acc;
            uint32_t n = 0;
            for (uint32_t b = bins - 1; b > 0; --b) {
                acc.grow(bin_box[b]);
                n += bin_count[b];
                right_cost[b] = n ? half_area(acc) * double(n) : 0.0;
            }
            acc = Box{};
            n = 0;
            for (uint32_t b = 0; b + 1 < bins; ++b) {
                acc.grow(bin_box[b]);
                n += bin_count[b];
                const double cost = (n ? half_area(acc) * double(n) : 0.0) + right_cost[b + 1];
                if (n > 0 && n < count && cost < best_cost) {
                    best_cost = cost; best_axis = a; best_bin = b;
                }
            }
        }
        const double area = half_area(box);
        const double leaf_cost = double(count);
        if (best_axis < 0) {
            // All centroids coincide: no plane separates them. Split by index so the
            // build still terminates; keep small sets as one leaf.
            if (count <= p_.leaf_size) return false;
            axis = 0;
            mid = begin + count / 2;
            return true;
        }
        const double split_cost = p_.sah_traversal_cost + (area > 0.0 ? best_cost / area : leaf_cost);
        if (split_cost >= leaf_cost && count <= p_.leaf_size) return false;
        axis = uint32_t(best_axis);
        const double scale = double(bins) / (double(cbox.hi[axis]) - double(cbox.lo[axis]));
        const double lo = cbox.lo[axis];
        auto it = std::partition(refs_.begin() + begin, refs_.begin() + end, [&](const PrimRef& r) {
            return bin_of(r.centroid[axis], lo, scale, bins) <= best_bin;
        });
        mid = size_t(it - refs_.begin());
        return true;
    }

    static uint32_t bin_of(float c, double lo, double scale, uint32_t bins) {
        const double f = (double(c) - lo) * scale;
        const uint32_t b = f > 0.0 ? uint32_t(std::min(f, double(bins))) : 0u;
        return std::min(b, bins - 1);
    }

    std::vector<PrimRef>& refs_;
    const BuildParams& p_;
    BuiltTree& out_;
    int tasks_;
};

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

}  // namespace

BuiltTree build_tree(const float* vertices, size_t vertex_count, const int32_t* faces, size_t face_count,
                     const BuildParams& params) {
    if (params.leaf_size < 1) throw std::invalid_argument("leaf_size must be at least 1");
    if (params.max_depth < 1 || params.max_depth > kMaxDepth)
        throw std::invalid_argument("max_depth must be between 1 and " + std::to_string(kMaxDepth));
    (void)vertex_count;
    std::vector<PrimRef> refs(face_count);
    for (size_t f = 0; f < face_count; ++f) {
        Box b;
        for (int c = 0; c < 3; ++c) {
            const float* p = vertices + 3 * size_t(faces[3 * f + c]);
            b.grow(Vec3{p[0], p[1], p[2]});
        }
        refs[f] = PrimRef{b, (b.lo + b.hi) * 0.5f, int32_t(f)};
    }
    BuiltTree out;
    if (face_count == 0) return out;  // no nodes: every ray misses
    // From the boxes in input order, as brute_force does for the same triangles.
    const TreeFrame frame = tree_frame(face_count, [&](size_t f) { return refs[f].box; });
    out.nodes.reserve(2 * face_count);
    out.prim_ids.reserve(face_count);
    Builder(refs, params, out, build_threads(params)).build(0, face_count, 0, -1);
    out.verts.resize(3 * face_count);
    for (size_t k = 0; k < face_count; ++k) {
        const int32_t f = out.prim_ids[k];
        for (int c = 0; c < 3; ++c) {
            const float* p = vertices + 3 * size_t(faces[3 * size_t(f) + c]);
            out.verts[3 * k + c] = Vec3{p[0], p[1], p[2]};
        }
    }
    // Built in world space (the structure does not depend on the scale), then stored scaled.
    scale_tree(out, frame);
    return out;
}

}  // namespace bbh
