// CUDA kernels over the very same BBH_HD traversal as the CPU driver: one thread per ray.
// Every (traversal, any-hit, robust, counters) combination is instantiated here, so a CUDA
// build compiles the whole traversal for the device.
#include "bbh/dispatch.h"
#include "bbh/ray_batch.h"

namespace bbh {

template <Traversal T, bool AnyHit, bool Robust, bool Counting>
__global__ void trace_kernel(BBHView bvh, RayBatch rays, HitBatch out) {
    const int64_t i = int64_t(blockIdx.x) * blockDim.x + threadIdx.x;
    if (i >= rays.count) return;
    CounterFor<Counting> c;
    trace_batch_item<T, AnyHit, IntersectorFor<Robust>>(bvh, rays, out, i, c);
    if constexpr (Counting) {
        if (out.box_tests) out.box_tests[i] = c.box_tests;
        if (out.tri_tests) out.tri_tests[i] = c.tri_tests;
    }
}

// Launches the instantiation matching the options on the given stream.
void launch_trace(const BBHView& bvh, const RayBatch& rays, const HitBatch& out, const TraceOptions& opt,
                  cudaStream_t stream) {
    if (rays.count == 0) return;
    const int block = 128;
    const unsigned grid = unsigned((rays.count + block - 1) / block);
    dispatch_options(opt, [&](auto T, auto A, auto R, auto C) {
        trace_kernel<decltype(T)::value, decltype(A)::value, decltype(R)::value, decltype(C)::value>
            <<<grid, block, 0, stream>>>(bvh, rays, out);
    });
}

}  // namespace bbh
