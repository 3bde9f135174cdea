// nanobind module bbh._core: thin glue between Python arrays and the C++ core. Argument
// checking that needs NumPy lives in the Python package; here only layouts and dtypes.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include <chrono>
#include <cmath>
#include <optional>
#include <type_traits>

#include "builder.h"
#include "cpu_batch.h"
#include "cpu_isa.h"
#include "mesh_accel.h"
#include "refit.h"
#include "tree_layouts.h"

namespace nb = nanobind;
using namespace nb::literals;

// bindings_cuda.cpp: the CUDA functions (tree_view: a Tree's host view with what the traversal needs).
void register_cuda(nb::module_& m, bbh::BBHView (*tree_view)(nb::handle tree, int traversal));

namespace {

using FloatIn = nb::ndarray<const float, nb::ndim<1>, nb::device::cpu>;
template <class T> using Out1 = nb::ndarray<T, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Mat3f = nb::ndarray<const float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Mat3i = nb::ndarray<const int32_t, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;

bbh::StridedFloat strided(const FloatIn& a) { return {a.data(), int64_t(a.stride(0))}; }

// A built tree owning its arrays (and its wide layouts, built on demand); exposed to Python as
// _core.Tree.
struct Tree : bbh::TreeLayouts {
    double build_seconds = 0.0;
    std::string builder;

    // Called with the GIL held, so two Python threads cannot build a layout twice.
    const Tree& for_traversal(int traversal) {
        prepare(bbh::Traversal(traversal));
        return *this;
    }

    Tree(Mat3f vertices, Mat3i faces, const bbh::BuildParams& p) : builder(bbh::builder_name(p.builder)) {
        const auto start = std::chrono::steady_clock::now();
        {
            nb::gil_scoped_release release;
            tree = bbh::build_tree(vertices.data(), vertices.shape(0), faces.data(), faces.shape(0), p);
        }
        build_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    }
    size_t layout_bytes(int traversal) const { return TreeLayouts::layout_bytes(bbh::Traversal(traversal)); }

    // New positions for the faces the tree was built over (checked in Python): every layout
    // built so far is refitted. Returns its seconds.
    double refit(Mat3f vertices, Mat3i faces) {
        if (faces.shape(0) != tree.face_count) throw nb::value_error("refit needs the faces the tree was built for");
        const auto start = std::chrono::steady_clock::now();
        {
            nb::gil_scoped_release release;
            bbh::refit_layouts(*this, vertices.data(), faces.data(), faces.shape(0));
        }
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    }
};

bbh::RayBatch make_batch(FloatIn ox, FloatIn oy, FloatIn oz, FloatIn dx, FloatIn dy, FloatIn dz,
                         std::optional<FloatIn> tmin, std::optional<FloatIn> tmax, float tmin_default,
                         float tmax_default) {
    bbh::RayBatch b;
    b.count = int64_t(ox.shape(0));
    for (const FloatIn* a : {&oy, &oz, &dx, &dy, &dz})
        if (int64_t(a->shape(0)) != b.count) throw nb::value_error("ray component arrays differ in length");
    b.ox = strided(ox); b.oy = strided(oy); b.oz = strided(oz);
    b.dx = strided(dx); b.dy = strided(dy); b.dz = strided(dz);
    if (tmin) {
        if (int64_t(tmin->shape(0)) != b.count) throw nb::value_error("tmin length differs from the ray count");
        b.tmin = strided(*tmin);
    }
    if (tmax) {
        if (int64_t(tmax->shape(0)) != b.count) throw nb::value_error("tmax length differs from the ray count");
        b.tmax = strided(*tmax);
    }
    b.tmin_default = tmin_default;
    b.tmax_default = tmax_default;
    return b;
}

template <class T>
T* checked_out(Out1<T>& a, int64_t n, const char* name) {
    if (int64_t(a.shape(0)) != n) throw nb::value_error((std::string(name) + " has the wrong length").c_str());
    return a.data();
}

bbh::HitBatch hit_outputs(Out1<float>& t, Out1<float>& u, Out1<float>& v, Out1<int32_t>& prim, int64_t n) {
    bbh::HitBatch out;
    out.t = checked_out(t, n, "t");
    out.u = checked_out(u, n, "u");
    out.v = checked_out(v, n, "v");
    out.prim = checked_out(prim, n, "prim");
    return out;
}

nb::dict totals_dict(const bbh::CounterTotals& t) {
    nb::dict d;
    d["rays"] = t.rays; d["hits"] = t.hits; d["box_tests"] = t.box_tests; d["tri_tests"] = t.tri_tests;
    return d;
}

bbh::TraceOptions make_options(int traversal, bool any_hit, bool robust, bool counters) {
    if (traversal < 0 || traversal >= bbh::kTraversalCount) throw nb::value_error("unknown traversal id");
    return bbh::TraceOptions{bbh::Traversal(traversal), any_hit, robust, counters};
}

std::vector<bbh::Vec3> triangle_soup(const Mat3f& vertices, const Mat3i& faces) {
    std::vector<bbh::Vec3> soup(3 * faces.shape(0));
    const float* v = vertices.data();
    const int32_t* f = faces.data();
    for (size_t k = 0; k < soup.size(); ++k) {
        const float* p = v + 3 * size_t(f[k]);
        soup[k] = bbh::Vec3{p[0], p[1], p[2]};
    }
    return soup;
}

// The monitor of the module's long loops (cpu_batch.h): each poll briefly takes the GIL back to
// let Python handle signals (Ctrl-C raises KeyboardInterrupt in the main thread; other threads
// see none) and to call the caller's progress(done, total). A Python error from either stops the
// batch and is raised once the loop has ended.
struct PythonMonitor final : bbh::BatchMonitor {
    nb::object progress;  // None or a callable
    explicit PythonMonitor(nb::object p) : progress(std::move(p)) {}
    // False (stop) with the Python error left set, for monitored() to raise.
    bool poll(int64_t done, int64_t total) override {
        nb::gil_scoped_acquire gil;
        if (PyErr_CheckSignals() != 0) return false;
        if (!progress.is_none()) {
            try {
                progress(done, total);
            } catch (nb::python_error& e) {
                e.restore();
                return false;
            }
        }
        return true;
    }
};

// Runs body() with the GIL released under a PythonMonitor; raises the error that stopped it.
template <class Body>
auto monitored(nb::handle progress, Body&& body) {
    PythonMonitor monitor{nb::borrow(progress)};
    auto finish = [&] {
        if (monitor.stopped) throw nb::python_error();  // the error the stopping poll left set
    };
    if constexpr (std::is_void_v<decltype(body())>) {
        {
            bbh::ScopedBatchMonitor scope(&monitor);
            nb::gil_scoped_release release;
            body();
        }
        finish();
    } else {
        decltype(body()) result;
        {
            bbh::ScopedBatchMonitor scope(&monitor);
            nb::gil_scoped_release release;
            result = body();
        }
        finish();
        return result;
    }
}

}  // namespace

NB_MODULE(_core, m) {
    m.doc() = "mitsuba-bbh C++ core: BBH builders, traversals, counters and references";
    m.attr("max_depth") = bbh::kMaxDepth;
    m.attr("cuda_compiled") =
#ifdef BBH_WITH_CUDA
        true;
#else
        false;
#endif
    // The core's own tables, read by the Python side instead of copies of them (bbh.names,
    // bbh.core, bbh.mitsuba.scene_load).
    nb::list traversal_names, shape_params;
    for (const char* name : bbh::kTraversalNames) traversal_names.append(name);
    for (const bbh::MeshAccelParam& p : bbh::kMeshAccelParams) shape_params.append(p.name);
    nb::dict leaf_sizes;
    for (const bbh::BuilderLeafSize& d : bbh::kDefaultLeafSizes) leaf_sizes[d.builder] = d.leaf_size;
    m.attr("traversal_names") = nb::tuple(traversal_names);
    m.attr("bbh_shape_params") = nb::tuple(shape_params);
    m.attr("default_leaf_size") = leaf_sizes;

    m.def("isa", []() { return std::string(bbh::isa_name(bbh::current_isa())); },
          "the instruction set traces use now (scalar, default, avx2, avx512)");
    m.def("isa_compiler",
          []() {
              std::string name = bbh::isa_compiler();  // __clang_version__ ends in a space
              while (!name.empty() && name.back() == ' ') name.pop_back();
              return name;
          },
          "the compiler that built the current instruction set's traversals (e.g. 'clang 14.0.6')");
    m.def("packets", []() { return bbh::packets_enabled(); },
          "Whether the 8-wide CPU traversal traces coherent groups of rays as packets.");
    m.def("set_packets", [](bool enabled) { bbh::set_packets(enabled); }, "enabled"_a,
          "Turns packet tracing on or off for later traces (BBH_PACKETS=0 turns it off at start-up).");
    m.def("interval_packets", []() { return bbh::interval_packets_enabled(); },
          "Whether fast mode's coherent groups of rays take the interval test (else the packet traversal).");
    m.def("set_interval_packets", [](bool enabled) { bbh::set_interval_packets(enabled); }, "enabled"_a,
          "Turns the interval test of coherent groups on or off for later traces.");
    m.def("set_isa",
          [](const std::string& name) {
              bbh::Isa isa;
              if (!bbh::isa_from_name(name.c_str(), isa)) throw nb::value_error(("unknown ISA '" + name + "'").c_str());
              if (!bbh::set_isa(isa)) throw nb::value_error(("ISA '" + name + "' is not supported here").c_str());
          },
          "name"_a, "forces the instruction set of later traces (the BBH_ISA environment variable at import)");
    m.def("environment_problem", []() { return std::string(bbh::environment_problem()); },
          "what is wrong with BBH_ISA / BBH_PACKETS ('' when nothing is)");
    m.def("supported_isas", []() {
        nb::list l;
        for (int k = 0; k < bbh::kIsaCount; ++k)
            if (bbh::isa_supported(bbh::Isa(k))) l.append(std::string(bbh::isa_name(bbh::Isa(k))));
        return l;
    });

    nb::class_<Tree>(m, "Tree")
        .def("__init__",
             [](Tree* self, Mat3f vertices, Mat3i faces, std::string builder, uint32_t leaf_size, uint32_t max_depth,
                uint32_t sah_bins, float sah_traversal_cost) {
                 bbh::BuildParams p;
                 p.leaf_size = leaf_size; p.max_depth = max_depth;
                 p.sah_bins = sah_bins; p.sah_traversal_cost = sah_traversal_cost;
                 try {
                     p.builder = bbh::builder_from_name(builder);
                     new (self) Tree(vertices, faces, p);
                 } catch (const std::invalid_argument& e) {
                     throw nb::value_error(e.what());
                 }
             },
             "vertices"_a, "faces"_a, "builder"_a, "leaf_size"_a, "max_depth"_a, "sah_bins"_a,
             "sah_traversal_cost"_a)
        .def_prop_ro("node_count", [](const Tree& t) { return t.tree.nodes.size(); })
        .def_prop_ro("leaf_count", [](const Tree& t) { return t.tree.leaf_count; })
        .def_prop_ro("depth", [](const Tree& t) { return t.tree.depth; })
        .def_prop_ro("tri_count", [](const Tree& t) { return t.tree.face_count; })
        .def_prop_ro("ref_count", [](const Tree& t) { return t.tree.prim_ids.size(); })
        .def_prop_ro("memory_bytes", &Tree::memory_bytes)
        .def("layout_bytes", &Tree::layout_bytes, "traversal"_a)
        .def_prop_ro("build_seconds", [](const Tree& t) { return t.build_seconds; })
        .def("refit", &Tree::refit, "vertices"_a, "faces"_a)
        .def("sah_cost", [](const Tree& t, int traversal) { return bbh::sah_cost(t, bbh::Traversal(traversal)); },
             "traversal"_a)
        .def_prop_ro("wide_build_seconds", [](const Tree& t) { return t.wide_build_seconds; })
        .def_prop_ro("wide_node_count", [](const Tree& t) { return t.wide.nodes.size(); })
        .def("prepare", [](Tree& t, int traversal) { t.for_traversal(traversal); },
             "traversal"_a, "Builds what a traversal needs (the wide layout) ahead of the first trace.")
        .def_prop_ro("builder", [](const Tree& t) { return t.builder; })
        .def_prop_ro("frame_exp", [](const Tree& t) { return t.tree.frame_exp; },
                     "k: stored boxes and vertices are the mesh's times 2^k (rays are mapped likewise).")
        .def_prop_ro("fast_origins",
                     [](const Tree& t) {
                         const bbh::Box& b = t.tree.fast_limits.fast_origins;
                         const float inv = float(std::ldexp(1.0, -t.tree.frame_exp));
                         return nb::make_tuple(nb::make_tuple(b.lo.x * inv, b.lo.y * inv, b.lo.z * inv),
                                               nb::make_tuple(b.hi.x * inv, b.hi.y * inv, b.hi.z * inv));
                     },
                     "(lo, hi) in world units: fast mode traces rays from origins outside this box robustly.")
        .def("node_table",
             [](const Tree& t) {
                 // A copy of the node array as a dict of NumPy-ready lists, for tests and tools.
                 nb::dict d;
                 nb::list lo, hi, right, parent, skip, first, count, axis;
                 const float inv = float(std::ldexp(1.0, -t.tree.frame_exp));  // boxes in world space (exact)
                 for (const auto& n : t.tree.nodes) {
                     lo.append(nb::make_tuple(n.box.lo.x * inv, n.box.lo.y * inv, n.box.lo.z * inv));
                     hi.append(nb::make_tuple(n.box.hi.x * inv, n.box.hi.y * inv, n.box.hi.z * inv));
                     right.append(n.right); parent.append(n.parent); skip.append(n.skip);
                     first.append(n.first); count.append(n.count); axis.append(n.axis);
                 }
                 d["lo"] = lo; d["hi"] = hi; d["right"] = right; d["parent"] = parent; d["skip"] = skip;
                 d["first"] = first; d["count"] = count; d["axis"] = axis;
                 nb::list ids;
                 for (int32_t p : t.tree.prim_ids) ids.append(p);
                 d["prim_ids"] = ids;
                 return d;
             });

    m.def("trace",
          [](Tree& tree, FloatIn ox, FloatIn oy, FloatIn oz, FloatIn dx, FloatIn dy, FloatIn dz,
             std::optional<FloatIn> tmin, std::optional<FloatIn> tmax, float tmin_default, float tmax_default,
             Out1<float> t, Out1<float> u, Out1<float> v, Out1<int32_t> prim, std::optional<Out1<uint32_t>> box_tests,
             std::optional<Out1<uint32_t>> tri_tests, int traversal, bool any_hit, bool robust, bool counters,
             int threads, std::optional<nb::ndarray<const uint8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>> active,
             nb::handle progress) {
              bbh::RayBatch rays = make_batch(ox, oy, oz, dx, dy, dz, tmin, tmax, tmin_default, tmax_default);
              if (active) {
                  if (int64_t(active->shape(0)) != rays.count) throw nb::value_error("active has the wrong length");
                  rays.active = active->data();
              }
              bbh::HitBatch out = hit_outputs(t, u, v, prim, rays.count);
              if (box_tests) out.box_tests = checked_out(*box_tests, rays.count, "box_tests");
              if (tri_tests) out.tri_tests = checked_out(*tri_tests, rays.count, "tri_tests");
              const bbh::TraceOptions opt = make_options(traversal, any_hit, robust, counters);
              tree.for_traversal(traversal);
              const bbh::CounterTotals totals =
                  monitored(progress, [&] { return bbh::trace_cpu(tree.view(), rays, out, opt, threads); });
              return totals_dict(totals);
          },
          // Keyword-only after the tree: 22 arguments are too many to pass by position safely.
          "tree"_a, nb::kw_only(), "ox"_a, "oy"_a, "oz"_a, "dx"_a, "dy"_a, "dz"_a, "tmin"_a.none(),
          "tmax"_a.none(), "tmin_default"_a, "tmax_default"_a, "t"_a, "u"_a, "v"_a, "prim"_a,
          "box_tests"_a.none(), "tri_tests"_a.none(), "traversal"_a, "any_hit"_a, "robust"_a, "counters"_a,
          "threads"_a, "active"_a.none() = nb::none(), "progress"_a.none() = nb::none());

    m.def("bench_article",
          [](Tree& tree, int64_t n, uint64_t seed, float cx, float cy, float cz, float radius, int traversal,
             bool any_hit, bool robust, bool counters, int threads, nb::handle progress) {
              if (n < 0) throw nb::value_error("ray count must not be negative");
              const bbh::TraceOptions opt = make_options(traversal, any_hit, robust, counters);
              tree.for_traversal(traversal);
              const bbh::ArticleBench r = monitored(progress, [&] {
                  return bbh::bench_article_cpu(tree.view(), n, seed, bbh::Vec3{cx, cy, cz}, radius, opt, threads);
              });
              nb::dict d = totals_dict(r.totals);
              d["seconds"] = r.seconds;
              return d;
          },
          "tree"_a, "n"_a, "seed"_a, "cx"_a, "cy"_a, "cz"_a, "radius"_a, "traversal"_a, "any_hit"_a, "robust"_a,
          "counters"_a, "threads"_a, "progress"_a.none() = nb::none());

    m.def("article_rays",
          [](int64_t n, uint64_t seed, float cx, float cy, float cz, float radius,
             nb::ndarray<float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu> origins,
             nb::ndarray<float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu> directions, int threads) {
              if (int64_t(origins.shape(0)) != n || int64_t(directions.shape(0)) != n)
                  throw nb::value_error("output arrays must have n rows");
              monitored(nb::none(), [&] {
                  bbh::article_rays_cpu(n, seed, bbh::Vec3{cx, cy, cz}, radius, origins.data(), directions.data(),
                                        threads);
              });
          },
          "n"_a, "seed"_a, "cx"_a, "cy"_a, "cz"_a, "radius"_a, "origins"_a, "directions"_a, "threads"_a);

    register_cuda(m, [](nb::handle tree, int traversal) {
        make_options(traversal, false, false, false);  // rejects an unknown id
        return nb::cast<Tree&>(tree).for_traversal(traversal).view();
    });

    m.def("brute_force",
          [](Mat3f vertices, Mat3i faces, FloatIn ox, FloatIn oy, FloatIn oz, FloatIn dx, FloatIn dy, FloatIn dz,
             std::optional<FloatIn> tmin, std::optional<FloatIn> tmax, float tmin_default, float tmax_default,
             Out1<float> t, Out1<float> u, Out1<float> v, Out1<int32_t> prim, bool robust, bool any_hit, int threads,
             bool frame) {
              bbh::RayBatch rays = make_batch(ox, oy, oz, dx, dy, dz, tmin, tmax, tmin_default, tmax_default);
              const bbh::HitBatch out = hit_outputs(t, u, v, prim, rays.count);
              auto soup = triangle_soup(vertices, faces);
              monitored(nb::none(), [&] {
                  if (!frame) {  // the caller's coordinates, the plain float32 tests
                      bbh::brute_force_cpu(soup.data(), uint32_t(faces.shape(0)), nullptr, rays, out, robust, any_hit,
                                           threads);
                      return;
                  }
                  // The traversals' frame (the one build_tree picks for these triangles).
                  const bbh::TreeFrame tf = bbh::tree_frame(soup.size() / 3, [&](size_t f) {
                      bbh::Box b;
                      for (int c = 0; c < 3; ++c) b.grow(soup[3 * f + c]);
                      return b;
                  });
                  const float s = float(std::ldexp(1.0, tf.exp));
                  for (auto& p : soup) p = p * s;
                  bbh::brute_force_cpu(soup.data(), uint32_t(faces.shape(0)), &tf, rays, out, robust, any_hit, threads);
              });
          },
          "vertices"_a, "faces"_a, "ox"_a, "oy"_a, "oz"_a, "dx"_a, "dy"_a, "dz"_a, "tmin"_a.none(), "tmax"_a.none(),
          "tmin_default"_a, "tmax_default"_a, "t"_a, "u"_a, "v"_a, "prim"_a, "robust"_a, "any_hit"_a, "threads"_a,
          "frame"_a = true);

    m.def("brute_force_f64",
          [](Mat3f vertices, Mat3i faces, FloatIn ox, FloatIn oy, FloatIn oz, FloatIn dx, FloatIn dy, FloatIn dz,
             std::optional<FloatIn> tmin, std::optional<FloatIn> tmax, float tmin_default, float tmax_default,
             Out1<double> t, Out1<double> u, Out1<double> v, Out1<int32_t> prim, int threads) {
              bbh::RayBatch rays = make_batch(ox, oy, oz, dx, dy, dz, tmin, tmax, tmin_default, tmax_default);
              double* pt = checked_out(t, rays.count, "t");
              double* pu = checked_out(u, rays.count, "u");
              double* pv = checked_out(v, rays.count, "v");
              int32_t* pp = checked_out(prim, rays.count, "prim");
              const auto soup = triangle_soup(vertices, faces);
              monitored(nb::none(), [&] {
                  bbh::brute_force_f64_cpu(soup.data(), uint32_t(faces.shape(0)), rays, pt, pu, pv, pp, threads);
              });
          },
          "vertices"_a, "faces"_a, "ox"_a, "oy"_a, "oz"_a, "dx"_a, "dy"_a, "dz"_a, "tmin"_a.none(), "tmax"_a.none(),
          "tmin_default"_a, "tmax_default"_a, "t"_a, "u"_a, "v"_a, "prim"_a, "threads"_a);
}
