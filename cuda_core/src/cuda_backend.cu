// Host side of the CUDA backend over the CUDA runtime (linked statically, so importing the
// module needs neither a GPU nor a driver: the runtime looks for libcuda only when called).
#include <cuda_runtime.h>

#include <cstring>

#include "cuda_backend.h"

namespace bbh::cuda {
namespace {

// Lowest compute capability this build has machine code or PTX for (CMakeLists.txt: 80, 90, PTX 90).
constexpr int kMinComputeCapability = 80;

std::string error_text(const char* what, cudaError_t err) {
    return std::string(what) + ": " + cudaGetErrorName(err) + " (" + cudaGetErrorString(err) + ")";
}

size_t align_up(size_t x) { return (x + 255) & ~size_t(255); }

}  // namespace

bool compiled() { return true; }

DeviceStatus device_status() {
    DeviceStatus s;
    int count = 0;
    const cudaError_t err = cudaGetDeviceCount(&count);
    if (err == cudaErrorNoDevice) {
        s.reason = "no CUDA device found (the driver reports none)";
        return s;
    }
    if (err == cudaErrorInsufficientDriver) {
        int runtime = 0;
        cudaRuntimeGetVersion(&runtime);
        s.reason = "no usable NVIDIA driver: none is installed or it is older than this build's CUDA runtime " +
                   std::to_string(runtime / 1000) + "." + std::to_string(runtime % 1000 / 10);
        return s;
    }
    if (err != cudaSuccess) {
        s.reason = error_text("cudaGetDeviceCount failed", err);
        return s;
    }
    s.device_count = count;
    if (count == 0) {
        s.reason = "no CUDA device found";
        return s;
    }
    cudaDeviceProp prop;
    const cudaError_t perr = cudaGetDeviceProperties(&prop, 0);
    if (perr != cudaSuccess) {
        s.reason = error_text("cudaGetDeviceProperties failed", perr);
        return s;
    }
    const int cc = prop.major * 10 + prop.minor;
    if (cc < kMinComputeCapability) {
        s.reason = std::string(prop.name) + " has compute capability " + std::to_string(prop.major) + "." +
                   std::to_string(prop.minor) + "; this build targets 8.0 and newer";
        return s;
    }
    s.usable = true;
    s.reason = std::string(prop.name) + " (compute capability " + std::to_string(prop.major) + "." +
               std::to_string(prop.minor) + ", " + std::to_string(count) + " device(s))";
    return s;
}

DeviceTree::~DeviceTree() { release(); }

void DeviceTree::release() {
    if (block_) {
        // Errors are ignored: at interpreter exit the runtime may already be unloading.
        cudaSetDevice(device_);
        cudaFree(block_);
    }
    block_ = nullptr;
    bytes_ = 0;
    view_ = BBHView{};
    device_ = -1;
}

std::string DeviceTree::upload(const BBHView& host, int device) {
    release();
    cudaError_t err = cudaSetDevice(device);
    if (err != cudaSuccess) return error_text("cudaSetDevice failed", err);
    const size_t node_bytes = size_t(host.node_count) * sizeof(Node);
    const size_t vert_bytes = size_t(host.tri_count) * 3 * sizeof(Vec3);
    const size_t prim_bytes = size_t(host.tri_count) * sizeof(int32_t);
    const size_t vert_off = align_up(node_bytes), prim_off = vert_off + align_up(vert_bytes);
    const size_t total = prim_off + align_up(prim_bytes) + 256;  // never a zero-byte allocation
    void* block = nullptr;
    err = cudaMalloc(&block, total);
    if (err != cudaSuccess) return error_text("cudaMalloc of the tree failed", err);
    char* base = static_cast<char*>(block);
    // Synchronous copies: the tree is uploaded once, before any launch that reads it.
    err = cudaMemcpy(base, host.nodes, node_bytes, cudaMemcpyHostToDevice);
    if (err == cudaSuccess) err = cudaMemcpy(base + vert_off, host.verts, vert_bytes, cudaMemcpyHostToDevice);
    if (err == cudaSuccess) err = cudaMemcpy(base + prim_off, host.prim_ids, prim_bytes, cudaMemcpyHostToDevice);
    if (err != cudaSuccess) {
        cudaFree(block);
        return error_text("copying the tree to the device failed", err);
    }
    block_ = block;
    bytes_ = total;
    device_ = device;
    view_ = BBHView{reinterpret_cast<const Node*>(base), host.node_count,
                    reinterpret_cast<const Vec3*>(base + vert_off), reinterpret_cast<const int32_t*>(base + prim_off),
                    host.tri_count};
    return {};
}

std::string trace(const DeviceTree& tree, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt,
                  uint64_t* totals, uintptr_t stream) {
    if (!tree.view().nodes) return "the tree is not on a device";
    cudaError_t err = cudaSetDevice(tree.device());
    if (err != cudaSuccess) return error_text("cudaSetDevice failed", err);
    cudaStream_t s = reinterpret_cast<cudaStream_t>(stream);
    err = cudaMemsetAsync(totals, 0, 4 * sizeof(uint64_t), s);
    if (err != cudaSuccess) return error_text("clearing the totals failed", err);
    return launch_trace(tree.view(), rays, out, opt, totals, stream);
}

std::string synchronize(int device, uintptr_t stream) {
    cudaError_t err = cudaSetDevice(device);
    if (err == cudaSuccess) err = cudaStreamSynchronize(reinterpret_cast<cudaStream_t>(stream));
    return err == cudaSuccess ? std::string() : error_text("the CUDA stream failed", err);
}

}  // namespace bbh::cuda
