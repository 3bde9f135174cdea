// The CUDA backend as the rest of the host code sees it: plain C++, no CUDA types, so the
// nanobind glue compiles with or without nvcc. cuda_backend.cu implements it over the CUDA
// runtime (linked statically); cuda_backend_stub.cpp stands in when nvcc was not found.
// Nothing here throws: failures come back as error strings (empty on success), so no
// exception ever has to cross CUDA runtime or device code.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>

#include "bbh/dispatch.h"
#include "bbh/ray_batch.h"

namespace bbh::cuda {

// True when this build contains the kernels (nvcc was found at build time).
bool compiled();

struct DeviceStatus {
    bool usable = false;
    std::string reason;  // why not usable, or a one-line description of device 0 when usable
    int device_count = 0;
};

// Whether a CUDA device can run the kernels. Safe without a driver or a GPU.
DeviceStatus device_status();

// A copy of a built tree in device memory (plain cudaMalloc), freed with the object.
class DeviceTree {
public:
    DeviceTree() = default;
    ~DeviceTree();
    DeviceTree(const DeviceTree&) = delete;
    DeviceTree& operator=(const DeviceTree&) = delete;

    // Copies the host tree to `device`; on failure nothing stays allocated.
    std::string upload(const BBHView& host, int device);
    BBHView view() const { return view_; }  // device pointers
    int device() const { return device_; }
    size_t bytes() const { return bytes_; }

private:
    void release();
    BBHView view_{};
    void* block_ = nullptr;  // one allocation holding nodes, vertices and prim ids
    size_t bytes_ = 0;
    int device_ = -1;
};

// Traces a batch whose arrays (rays and results) are device pointers on tree.device(),
// asynchronously on `stream` (a cudaStream_t / CUstream as an integer; 0 = legacy default).
// totals points to 4 device uint64 (rays, hits, box_tests, tri_tests), zeroed here.
std::string trace(const DeviceTree& tree, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt,
                  uint64_t* totals, uintptr_t stream);

// Waits for the work queued on `stream`.
std::string synchronize(int device, uintptr_t stream);

// Kernel launcher (device_kernels.cu): the instantiation matching opt, on stream.
std::string launch_trace(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt,
                         uint64_t* totals, uintptr_t stream);

}  // namespace bbh::cuda
