// The CUDA part of bbh._core: device status, the device copy of a tree, and the launch.
// Arrays arrive through DLPack (Dr.Jit, PyTorch, CuPy) and are used in place; bbh/cuda.py
// chooses the stream and allocates the results. Compiles the same with or without nvcc
// (cuda_backend_stub.cpp then answers "compiled without CUDA").
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include <optional>
#include <string>

#include "cuda_backend.h"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

// Any device and dtype: checked below so that a mistake names the array and the problem.
using DevIn = nb::ndarray<nb::ndim<1>, nb::ro>;
using DevOut = nb::ndarray<nb::ndim<1>, nb::c_contig>;

void check_on_device(const char* name, int device_type, int device_id, int device) {
    const bool cuda = device_type == int(nb::device::cuda::value) || device_type == int(nb::device::cuda_managed::value);
    if (!cuda || device_id != device)
        throw nb::value_error((std::string(name) + " is not an array on CUDA device " + std::to_string(device) +
                               " (DLPack device " + std::to_string(device_type) + ", " + std::to_string(device_id) + ")")
                                  .c_str());
}

// A float32 ray component of n entries, or of 1 entry broadcast over all n (stride 0).
bbh::StridedFloat component(const DevIn& a, const char* name, int64_t n, int device) {
    check_on_device(name, a.device_type(), a.device_id(), device);
    if (a.dtype() != nb::dtype<float>())
        throw nb::value_error((std::string(name) + " must be float32").c_str());
    const int64_t len = int64_t(a.shape(0));
    if (len != n && len != 1)
        throw nb::value_error((std::string(name) + " has " + std::to_string(len) + " entries, expected " +
                               std::to_string(n)).c_str());
    return {static_cast<const float*>(a.data()), len == 1 ? 0 : int64_t(a.stride(0))};
}

template <class T>
T* output(DevOut& a, const char* name, int64_t n, int device, std::initializer_list<nb::dlpack::dtype> dtypes,
          const char* dtype_name) {
    check_on_device(name, a.device_type(), a.device_id(), device);
    bool ok = false;
    for (auto d : dtypes) ok = ok || a.dtype() == d;
    if (!ok) throw nb::value_error((std::string(name) + " must be " + dtype_name).c_str());
    if (int64_t(a.shape(0)) != n) throw nb::value_error((std::string(name) + " has the wrong length").c_str());
    return static_cast<T*>(a.data());
}

// The wide traversals read their layouts, uploaded only when the host tree has them.
bool complete_for(const bbh::cuda::DeviceTree& tree, int traversal) {
    if (traversal == int(bbh::Traversal::Wide)) return tree.view().wide_nodes != nullptr;
    if (traversal == int(bbh::Traversal::Wide8)) return tree.view().wide8_nodes != nullptr;
    return true;
}

void check(const std::string& error) {
    if (!error.empty()) throw std::runtime_error("CUDA: " + error);
}

}  // namespace

void register_cuda(nb::module_& m, bbh::BBHView (*tree_view)(nb::handle tree, int traversal)) {
    m.def("cuda_status",
          []() {
              const bbh::cuda::DeviceStatus s = bbh::cuda::device_status();
              return nb::make_tuple(s.usable, s.reason, s.device_count);
          },
          "(usable, reason, device_count); never raises, also without a driver or GPU");

    nb::class_<bbh::cuda::DeviceTree>(m, "CudaTree", "a copy of a Tree in device memory, freed with this object")
        .def_prop_ro("device", &bbh::cuda::DeviceTree::device)
        .def_prop_ro("memory_bytes", &bbh::cuda::DeviceTree::bytes)
        .def("complete_for", &complete_for, "traversal"_a,
             "whether the uploaded arrays include what this traversal reads (the wide layout is optional)");

    m.def("cuda_upload",
          [tree_view](nb::handle tree, int device, int traversal) {
              const bbh::BBHView host = tree_view(tree, traversal);
              auto* dev = new bbh::cuda::DeviceTree();
              std::string err;
              {
                  nb::gil_scoped_release release;
                  err = dev->upload(host, device);
              }
              if (!err.empty()) {
                  delete dev;
                  check(err);
              }
              return dev;
          },
          "tree"_a, "device"_a, "traversal"_a, nb::rv_policy::take_ownership,
          "Copies the tree (and what `traversal` needs) to a device.");

    m.def("cuda_trace",
          [](const bbh::cuda::DeviceTree& tree, int64_t n, DevIn ox, DevIn oy, DevIn oz, DevIn dx, DevIn dy, DevIn dz,
             std::optional<DevIn> tmin, std::optional<DevIn> tmax, float tmin_default, float tmax_default, DevOut t,
             DevOut u, DevOut v, DevOut prim, std::optional<DevOut> box_tests, std::optional<DevOut> tri_tests,
             DevOut totals, int traversal, bool any_hit, bool robust, bool counters, uintptr_t stream) {
              if (n < 0) throw nb::value_error("ray count must not be negative");
              if (traversal < 0 || traversal >= bbh::kTraversalCount) throw nb::value_error("unknown traversal id");
              if (!complete_for(tree, traversal))
                  throw nb::value_error("the device tree lacks this traversal's arrays: upload it for this traversal");
              const int dev = tree.device();
              bbh::RayBatch rays;
              rays.count = n;
              rays.ox = component(ox, "origins.x", n, dev);
              rays.oy = component(oy, "origins.y", n, dev);
              rays.oz = component(oz, "origins.z", n, dev);
              rays.dx = component(dx, "directions.x", n, dev);
              rays.dy = component(dy, "directions.y", n, dev);
              rays.dz = component(dz, "directions.z", n, dev);
              if (tmin) rays.tmin = component(*tmin, "tmin", n, dev);
              if (tmax) rays.tmax = component(*tmax, "tmax", n, dev);
              rays.tmin_default = tmin_default;
              rays.tmax_default = tmax_default;
              const auto f32 = {nb::dtype<float>()};
              const auto i32 = {nb::dtype<int32_t>()};
              const auto c32 = {nb::dtype<uint32_t>(), nb::dtype<int32_t>()};
              bbh::HitBatch out;
              out.t = output<float>(t, "t", n, dev, f32, "float32");
              out.u = output<float>(u, "u", n, dev, f32, "float32");
              out.v = output<float>(v, "v", n, dev, f32, "float32");
              out.prim = output<int32_t>(prim, "prim", n, dev, i32, "int32");
              if (box_tests) out.box_tests = output<uint32_t>(*box_tests, "box_tests", n, dev, c32, "uint32 or int32");
              if (tri_tests) out.tri_tests = output<uint32_t>(*tri_tests, "tri_tests", n, dev, c32, "uint32 or int32");
              uint64_t* tot = output<uint64_t>(totals, "totals", 4, dev, {nb::dtype<uint64_t>(), nb::dtype<int64_t>()},
                                               "uint64 or int64");
              const bbh::TraceOptions opt{bbh::Traversal(traversal), any_hit, robust, counters};
              std::string err;
              {
                  nb::gil_scoped_release release;
                  err = bbh::cuda::trace(tree, rays, out, opt, tot, stream);
              }
              check(err);
          },
          "tree"_a, "n"_a, "ox"_a, "oy"_a, "oz"_a, "dx"_a, "dy"_a, "dz"_a, "tmin"_a.none(), "tmax"_a.none(),
          "tmin_default"_a, "tmax_default"_a, "t"_a, "u"_a, "v"_a, "prim"_a, "box_tests"_a.none(),
          "tri_tests"_a.none(), "totals"_a, "traversal"_a, "any_hit"_a, "robust"_a, "counters"_a, "stream"_a,
          "Queues the trace on `stream` (an integer cudaStream_t) and returns without waiting.");

    m.def("cuda_synchronize",
          [](int device, uintptr_t stream) {
              std::string err;
              {
                  nb::gil_scoped_release release;
                  err = bbh::cuda::synchronize(device, stream);
              }
              check(err);
          },
          "device"_a, "stream"_a);
}
