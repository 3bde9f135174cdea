# The `bbh` Mitsuba shape plugin, compiled against the installed mitsuba and drjit wheels (no
# Mitsuba source build). Included from the top-level CMakeLists.txt after the bbh_cpu target.
option(BBH_MITSUBA_PLUGIN "Build the bbh Mitsuba shape plugin (needs the mitsuba/drjit wheels and tsl/robin_map.h)" ON)
if(NOT BBH_MITSUBA_PLUGIN)
  message(STATUS "mitsuba-bbh: Mitsuba shape plugin disabled (BBH_MITSUBA_PLUGIN=OFF)")
  return()
endif()

# Where the wheels are, found without importing them (importing mitsuba needs a libLLVM).
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import importlib.util as u; print(';'.join(u.find_spec(m).submodule_search_locations[0] for m in ('mitsuba', 'drjit', 'nanobind')))"
  OUTPUT_VARIABLE _bbh_pkgs OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _bbh_rc)
if(NOT _bbh_rc EQUAL 0)
  message(FATAL_ERROR "mitsuba-bbh: the shape plugin needs the mitsuba, drjit and nanobind packages at build time "
                      "(pyproject.toml [build-system] requires them); or configure with -DBBH_MITSUBA_PLUGIN=OFF")
endif()
list(GET _bbh_pkgs 0 BBH_MITSUBA_DIR)
list(GET _bbh_pkgs 1 BBH_DRJIT_DIR)
list(GET _bbh_pkgs 2 BBH_NANOBIND_DIR)

# Mitsuba pins a fork of tsl::robin_map; Debian's robin-map-dev has the same data layout, which
# matters because Shape holds a robin_map member.
find_path(BBH_TSL_INCLUDE tsl/robin_map.h)
if(NOT BBH_TSL_INCLUDE)
  message(FATAL_ERROR "mitsuba-bbh: tsl/robin_map.h not found: install Debian's robin-map-dev "
                      "(scripts/setup.sh does), or configure with -DBBH_MITSUBA_PLUGIN=OFF")
endif()

add_library(bbh_mitsuba_plugin MODULE plugin/mitsuba_cpp/bbh_shape.cpp)
set_target_properties(bbh_mitsuba_plugin PROPERTIES
  PREFIX "" OUTPUT_NAME bbh SUFFIX ".so"
  CXX_VISIBILITY_PRESET default
  # Installed as site-packages/bbh/plugins/bbh.so: the wheels' libraries sit two folders up.
  INSTALL_RPATH "$ORIGIN/../../mitsuba;$ORIGIN/../../drjit")
target_include_directories(bbh_mitsuba_plugin SYSTEM PRIVATE
  "${BBH_MITSUBA_DIR}/include"
  "${BBH_DRJIT_DIR}/include"
  "${BBH_NANOBIND_DIR}/include"
  "${BBH_TSL_INCLUDE}"
  "${CMAKE_CURRENT_SOURCE_DIR}/plugin/mitsuba_cpp/shim")
target_include_directories(bbh_mitsuba_plugin PRIVATE cuda_core/src)
# The wheel's ABI: AVX2 (haswell), the MI_ENABLE_* switches that change object layouts, and
# aliasing rules as Mitsuba builds with. The core keeps its own flags inside bbh_cpu.
target_compile_definitions(bbh_mitsuba_plugin PRIVATE
  MI_ENABLE_LLVM=1 MI_ENABLE_CUDA=1 MI_ENABLE_EMBREE=1 MI_ENABLE_AUTODIFF=1 NDEBUG)
target_compile_options(bbh_mitsuba_plugin PRIVATE -O3 -march=haswell -fno-strict-aliasing)
target_link_libraries(bbh_mitsuba_plugin PRIVATE
  bbh_cpu
  "${BBH_MITSUBA_DIR}/libmitsuba.so"
  "${BBH_DRJIT_DIR}/libdrjit-core.so"
  "${BBH_DRJIT_DIR}/libdrjit-extra.so"
  "${BBH_DRJIT_DIR}/libnanothread.so")
install(TARGETS bbh_mitsuba_plugin LIBRARY DESTINATION bbh/plugins)
message(STATUS "mitsuba-bbh: Mitsuba shape plugin against ${BBH_MITSUBA_DIR}")
