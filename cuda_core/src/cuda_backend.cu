// Host side of the CUDA backend over the CUDA runtime (linked statically, so importing the
// module needs neither a GPU nor a driver: the runtime looks for libcuda only when called).
#include <cuda_runtime.h>

#include <cstring>

#include "bbh/wide.h"
#include "bbh/wide8.h"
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
    // Every array the view points to, in one allocation at 256-byte aligned offsets; the
    // wide layouts only when the host tree has them (each is built on its first trace).
    struct Part {
        const void* src;
        size_t bytes;
        size_t offset;
    };
    Part parts[] = {
        {host.nodes, size_t(host.node_count) * sizeof(Node), 0},
        {host.verts, size_t(host.tri_count) * 3 * sizeof(Vec3), 0},
        {host.prim_ids, size_t(host.tri_count) * sizeof(int32_t), 0},
        {host.wide_nodes, host.wide_nodes ? size_t(host.wide_node_count) * sizeof(WideNode) : 0, 0},
        {host.wide_blocks, host.wide_blocks ? size_t(host.wide_block_count) * sizeof(TriBlock) : 0, 0},
        {host.wide8_nodes, host.wide8_nodes ? size_t(host.wide8_node_count) * sizeof(Node8) : 0, 0},
        {host.wide8_blocks, host.wide8_blocks ? size_t(host.wide8_block_count) * sizeof(TriBlock) : 0, 0},
    };
    size_t total = 0;
    for (Part& p : parts) {
        p.offset = total;
        total += align_up(p.bytes);
    }
    total += 256;  // never a zero-byte allocation
    void* block = nullptr;
    err = cudaMalloc(&block, total);
    if (err != cudaSuccess) return error_text("cudaMalloc of the tree failed", err);
    char* base = static_cast<char*>(block);
    // Synchronous copies: the tree is uploaded once, before any launch that reads it.
    for (const Part& p : parts) {
        if (err == cudaSuccess && p.bytes) err = cudaMemcpy(base + p.offset, p.src, p.bytes, cudaMemcpyHostToDevice);
    }
    if (err != cudaSuccess) {
        cudaFree(block);
        return error_text("copying the tree to the device failed", err);
    }
    block_ = block;
    bytes_ = total;
    device_ = device;
    view_ = host;
    view_.nodes = reinterpret_cast<const Node*>(base + parts[0].offset);
    view_.verts = reinterpret_cast<const Vec3*>(base + parts[1].offset);
    view_.prim_ids = reinterpret_cast<const int32_t*>(base + parts[2].offset);
    view_.wide_nodes = host.wide_nodes ? reinterpret_cast<const WideNode*>(base + parts[3].offset) : nullptr;
    view_.wide_blocks = host.wide_blocks ? reinterpret_cast<const TriBlock*>(base + parts[4].offset) : nullptr;
    view_.wide8_nodes = host.wide8_nodes ? reinterpret_cast<const Node8*>(base + parts[5].offset) : nullptr;
    view_.wide8_blocks = host.wide8_blocks ? reinterpret_cast<const TriBlock*>(base + parts[6].offset) : nullptr;
    view_.wide8_shared = SharedLeafTable{};  // host memory; the device tests triangle by triangle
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
