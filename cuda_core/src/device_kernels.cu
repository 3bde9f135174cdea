// CUDA kernels over the very same BBH_HD traversal as the CPU driver: one thread per ray.
// Every (traversal, any-hit, robust, counters) combination is instantiated through
// dispatch_options, the function the CPU driver uses, so a traversal added there is compiled
// for the device too. Built with --fmad=false (CMakeLists.txt): the CPU build does not
// contract a*b+c either, so CPU and GPU make the same float decisions and give the same
// hits and counters.
#include <cuda_runtime.h>

#include "cuda_backend.h"

namespace bbh::cuda {
namespace {

constexpr int kBlock = 128;  // a multiple of the warp size: every warp below is full

__device__ uint32_t warp_sum(uint32_t x) {
    for (int offset = 16; offset > 0; offset /= 2) x += __shfl_down_sync(0xffffffffu, x, offset);
    return x;
}

// Adds this warp's rays, hits and counters to the 64-bit totals: one atomic per warp and
// field, so the totals cost next to nothing next to the traversal.
__device__ void add_to_totals(unsigned long long* totals, bool active, bool hit, uint32_t box, uint32_t tri,
                              bool counting) {
    const uint32_t rays = __popc(__ballot_sync(0xffffffffu, active));
    const uint32_t hits = __popc(__ballot_sync(0xffffffffu, hit));
    if (counting) {
        box = warp_sum(box);
        tri = warp_sum(tri);
    }
    if ((threadIdx.x & 31) == 0 && rays) {
        atomicAdd(totals + 0, (unsigned long long)rays);
        atomicAdd(totals + 1, (unsigned long long)hits);
        if (counting) {
            atomicAdd(totals + 2, (unsigned long long)box);
            atomicAdd(totals + 3, (unsigned long long)tri);
        }
    }
}

template <Traversal T, bool AnyHit, bool Robust, bool Counting>
__global__ void __launch_bounds__(kBlock) trace_kernel(BBHView bvh, RayBatch rays, HitBatch out,
                                                       unsigned long long* totals) {
    const int64_t i = int64_t(blockIdx.x) * blockDim.x + threadIdx.x;
    const bool active = i < rays.count;  // no early return: the whole warp takes part in the totals
    CounterFor<Counting> c;
    bool hit = false;
    uint32_t box = 0, tri = 0;
    if (active) {
        trace_batch_item<T, AnyHit, IntersectorFor<Robust>>(bvh, rays, out, i, c);
        hit = out.prim[i] >= 0;
        if constexpr (Counting) {
            box = c.box_tests;
            tri = c.tri_tests;
            if (out.box_tests) out.box_tests[i] = box;
            if (out.tri_tests) out.tri_tests[i] = tri;
        }
    }
    add_to_totals(totals, active, hit, box, tri, Counting);
}

}  // namespace

std::string launch_trace(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt,
                         uint64_t* totals, uintptr_t stream) {
    static_assert(sizeof(unsigned long long) == sizeof(uint64_t), "totals are 64-bit");
    if (rays.count == 0) return {};
    const int64_t grid = (rays.count + kBlock - 1) / kBlock;
    if (grid > 0x7fffffff) return "too many rays for one launch";
    cudaStream_t s = reinterpret_cast<cudaStream_t>(stream);
    auto* tot = reinterpret_cast<unsigned long long*>(totals);
    dispatch_options(opt, [&](auto T, auto A, auto R, auto C) {
        trace_kernel<decltype(T)::value, decltype(A)::value, decltype(R)::value, decltype(C)::value>
            <<<unsigned(grid), kBlock, 0, s>>>(bvh, rays, out, tot);
    });
    const cudaError_t err = cudaGetLastError();
    if (err != cudaSuccess) return std::string("kernel launch failed: ") + cudaGetErrorString(err);
    return {};
}

}  // namespace bbh::cuda
