cmake_minimum_required(VERSION 3.18...3.30)
project(mitsuba_bbh LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(BBH_CUDA "Compile the CUDA translation unit when nvcc is found" ON)
option(BBH_SANITIZE "Build with AddressSanitizer and UBSan (for test runs)" OFF)
option(BBH_SIMD "SIMD traversals (SSE 4-wide; AVX2/AVX-512 8-wide chosen at run time). OFF: the scalar
  loops the GPU runs, everywhere (a test build)" ON)

find_package(Python 3.9 COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

# The CPU core (builders, batch driver, the plain MeshAccel interface), shared by the Python
# module and the Mitsuba shape plugin.
add_library(bbh_cpu STATIC
  cuda_core/src/builder.cpp
  cuda_core/src/cpu_batch.cpp
  cuda_core/src/cpu_isa.cpp
  cuda_core/src/mesh_accel.cpp
  cuda_core/src/tree_layouts.cpp
  cuda_core/src/refit.cpp
  cuda_core/src/wide_builder.cpp
  cuda_core/src/shared_leaf_builder.cpp
  cuda_core/src/isa/isa_default.cpp
  cuda_core/src/isa/isa_scalar.cpp)
target_include_directories(bbh_cpu PUBLIC cuda_core/include cuda_core/src)
set_target_properties(bbh_cpu PROPERTIES POSITION_INDEPENDENT_CODE ON CXX_VISIBILITY_PRESET hidden)
# No FMA contraction: the SIMD and scalar triangle tests must round alike, and the
# watertight test relies on exactly antisymmetric edge functions.
target_compile_options(bbh_cpu PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-O3 -Wall -Wextra -ffp-contract=off>)
find_package(Threads REQUIRED)
target_link_libraries(bbh_cpu PUBLIC Threads::Threads)

nanobind_add_module(_core NB_STATIC cuda_core/src/bindings.cpp)
target_compile_options(_core PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-O3 -Wall -Wextra -ffp-contract=off>)
target_link_libraries(_core PRIVATE bbh_cpu)
# One translation unit per instruction set, each with its own flags and its own namespace for
# the core (cuda_core/src/cpu_isa.h); cpu_isa.cpp picks one at run time from CPUID.
set_source_files_properties(cuda_core/src/isa/isa_scalar.cpp PROPERTIES
  COMPILE_DEFINITIONS BBH_NO_SIMD COMPILE_OPTIONS "-fno-tree-vectorize")
if(NOT BBH_SIMD)
  target_compile_definitions(bbh_cpu PUBLIC BBH_NO_SIMD)
  message(STATUS "mitsuba-bbh: BBH_SIMD=OFF: scalar traversals only")
elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64" AND CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  include(cmake/simd_compiler.cmake)
  bbh_simd_units(bbh_cpu
    cuda_core/src/isa/isa_avx2.cpp "-mavx2 -mfma -mpopcnt"
    cuda_core/src/isa/isa_avx512.cpp "-mavx2 -mfma -mpopcnt -mavx512f -mavx512vl -mavx512bw -mavx512dq")
  target_compile_definitions(bbh_cpu PUBLIC BBH_WITH_AVX)
endif()
if(BBH_SANITIZE)
  foreach(t bbh_cpu _core)
    target_compile_options(${t} PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer)
  endforeach()
  target_link_options(_core PRIVATE -fsanitize=address,undefined)
endif()

# CUDA: kernels for sm_80 and sm_90 plus PTX (JIT-compiled on newer GPUs), linked into _core
# with the CUDA runtime statically, so that `import bbh` works without a GPU or a driver.
# Without nvcc the stub answers "compiled without CUDA" and the package stays CPU-only.
set(BBH_CUDA_FOUND OFF)
if(BBH_CUDA)
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    enable_language(CUDA)
    find_package(CUDAToolkit REQUIRED)
    set(BBH_CUDA_FOUND ON)
  endif()
endif()
target_sources(_core PRIVATE cuda_core/src/bindings_cuda.cpp)
if(BBH_CUDA_FOUND)
  set(CMAKE_CUDA_STANDARD 17)
  set(CMAKE_CUDA_STANDARD_REQUIRED ON)
  add_library(bbh_cuda OBJECT cuda_core/src/device_kernels.cu cuda_core/src/cuda_backend.cu)
  set_target_properties(bbh_cuda PROPERTIES
    CUDA_ARCHITECTURES "80-real;90-real;90-virtual"
    CUDA_RUNTIME_LIBRARY Static
    POSITION_INDEPENDENT_CODE ON)
  target_include_directories(bbh_cuda PRIVATE cuda_core/include cuda_core/src)
  # --fmad=false: the CPU build does not fuse a*b+c either, so both make the same float
  # decisions (identical hits and counters); -fvisibility=hidden as for the rest of _core.
  target_compile_options(bbh_cuda PRIVATE
    $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr --fmad=false -Xcompiler=-fvisibility=hidden>)
  target_link_libraries(_core PRIVATE bbh_cuda CUDA::cudart_static)
  # _core links CUDA objects, so CMake asks it for architectures too (for the device link step).
  set_target_properties(_core PROPERTIES CUDA_ARCHITECTURES "80-real;90-real;90-virtual")
  target_compile_definitions(_core PRIVATE BBH_WITH_CUDA)
  message(STATUS "mitsuba-bbh: CUDA kernels built with ${CMAKE_CUDA_COMPILER} (sm_80, sm_90, PTX 9.0)")
else()
  target_sources(_core PRIVATE cuda_core/src/cuda_backend_stub.cpp)
  message(STATUS "mitsuba-bbh: nvcc not found or BBH_CUDA=OFF: CPU only")
endif()

install(TARGETS _core LIBRARY DESTINATION bbh)

include(plugin/mitsuba_cpp/plugin.cmake)
