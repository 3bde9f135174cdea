// Stand-in for cuda_backend.cu in builds without nvcc: the module keeps the same functions
// and every one of them says that this build has no CUDA.
#include "cuda_backend.h"

namespace bbh::cuda {
namespace {
const char* const kNoCuda = "this build of mitsuba-bbh was compiled without CUDA (nvcc was not found at build time)";
}

bool compiled() { return false; }

DeviceStatus device_status() {
    DeviceStatus s;
    s.reason = kNoCuda;
    return s;
}

DeviceTree::~DeviceTree() = default;
void DeviceTree::release() {}
std::string DeviceTree::upload(const BBHView&, int) { return kNoCuda; }

std::string trace(const DeviceTree&, const RayBatch&, const HitBatch&, const TraceOptions&, uint64_t*, uintptr_t) {
    return kNoCuda;
}
std::string synchronize(int, uintptr_t) { return kNoCuda; }
std::string launch_trace(const BBHView&, const RayBatch&, const HitBatch&, const TraceOptions&, uint64_t*, uintptr_t) {
    return kNoCuda;
}

}  // namespace bbh::cuda
