// The CPU's thread count, the one default of every threaded loop (batches and builds).
#pragma once
#include <thread>

namespace bbh {

// Every hardware thread; 1 where the standard library cannot tell.
inline int hardware_threads() {
    const unsigned hw = std::thread::hardware_concurrency();
    return hw ? int(hw) : 1;
}

}  // namespace bbh
