# The compiler of the core's SIMD traversal units (cuda_core/src/isa/isa_avx2.cpp and
# isa_avx512.cpp, one per instruction set). Built by GCC they measured slower than by clang
# (README: "The SIMD units' compiler"), so where the project's compiler is GCC and a clang++ is
# installed, clang++ compiles these two units, with the core's include paths, definitions and
# flags (no FMA contraction among them: hits stay bitwise those of every other target); the
# objects link into bbh_cpu as GCC's would. BBH_SIMD_CXX names another compiler, or OFF keeps
# the project's. Sanitizer builds keep the project's compiler (one sanitizer runtime).
set(BBH_SIMD_CXX "" CACHE STRING
  "Compiler of the SIMD traversal units: empty picks clang++ when found (project compiler GCC), OFF the project's")

# bbh_simd_units(target source flags [source flags ...]): each source with its ISA flags (one
# string, space-separated).
function(bbh_simd_units target)
  # The candidate: BBH_SIMD_CXX, or a clang++ on PATH where the project's compiler is GCC.
  set(cxx "${BBH_SIMD_CXX}")
  set(explicit TRUE)
  if(cxx STREQUAL "" AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    find_program(BBH_CLANGXX NAMES clang++ clang++-19 clang++-18 clang++-17 clang++-16 clang++-15 clang++-14)
    set(explicit FALSE)
    if(BBH_CLANGXX)
      set(cxx "${BBH_CLANGXX}")
    endif()
  endif()
  if(cxx STREQUAL "OFF" OR BBH_SANITIZE)
    set(cxx "")
  endif()
  if(NOT cxx STREQUAL "")
    # Only a compiler that builds C++17 AVX2 code: an old clang++ found on PATH falls back to
    # the project's compiler; a BBH_SIMD_CXX that cannot is an error.
    set(probe "${CMAKE_CURRENT_BINARY_DIR}/simd_compiler_probe.cpp")
    file(WRITE "${probe}" "#include <immintrin.h>\n#include <optional>\n"
                          "std::optional<__m256> f(__m256 a) { return _mm256_fmadd_ps(a, a, a); }\n")
    execute_process(COMMAND "${cxx}" -std=gnu++17 -mavx2 -mfma -fsyntax-only "${probe}"
                    RESULT_VARIABLE probe_rc OUTPUT_QUIET ERROR_QUIET)
    if(NOT probe_rc EQUAL 0)
      if(explicit)
        message(FATAL_ERROR "mitsuba-bbh: BBH_SIMD_CXX=${cxx} does not compile C++17 AVX2 code")
      endif()
      message(STATUS "mitsuba-bbh: ${cxx} does not compile C++17 AVX2 code: not used")
      set(cxx "")
    endif()
  endif()
  if(cxx STREQUAL "")
    message(STATUS "mitsuba-bbh: SIMD traversal units built by ${CMAKE_CXX_COMPILER_ID} (the project's compiler)")
  else()
    message(STATUS "mitsuba-bbh: SIMD traversal units built by ${cxx}")
  endif()

  string(TOUPPER "${CMAKE_BUILD_TYPE}" config)
  separate_arguments(base_flags UNIX_COMMAND "${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${config}}")
  set(defs "$<TARGET_PROPERTY:${target},COMPILE_DEFINITIONS>")
  set(incs "$<TARGET_PROPERTY:${target},INCLUDE_DIRECTORIES>")
  set(args ${ARGN})
  while(args)
    list(POP_FRONT args src flag_string)
    separate_arguments(flags UNIX_COMMAND "${flag_string}")
    if(cxx STREQUAL "")
      target_sources(${target} PRIVATE ${src})
      set_source_files_properties(${src} PROPERTIES COMPILE_OPTIONS "${flags}")
      continue()
    endif()
    get_filename_component(name ${src} NAME_WE)
    set(obj "${CMAKE_CURRENT_BINARY_DIR}/simd_units/${name}.o")
    set(depfile_args)
    if(CMAKE_GENERATOR MATCHES "Ninja" OR CMAKE_VERSION VERSION_GREATER_EQUAL 3.20)
      set(depfile_args DEPFILE "${obj}.d")
    endif()
    add_custom_command(
      OUTPUT "${obj}"
      COMMAND "${CMAKE_COMMAND}" -E make_directory "${CMAKE_CURRENT_BINARY_DIR}/simd_units"
      COMMAND "${cxx}" ${base_flags} -std=gnu++17 -fPIC -fvisibility=hidden -O3 -Wall -Wextra -ffp-contract=off
              ${flags} "$<$<BOOL:${defs}>:-D$<JOIN:${defs},;-D>>" "$<$<BOOL:${incs}>:-I$<JOIN:${incs},;-I>>"
              -MD -MF "${obj}.d" -c "${CMAKE_CURRENT_SOURCE_DIR}/${src}" -o "${obj}"
      DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${src}"
      ${depfile_args}
      COMMENT "Building SIMD unit ${name} with ${cxx}"
      COMMAND_EXPAND_LISTS VERBATIM)
    target_sources(${target} PRIVATE "${obj}")
  endwhile()
endfunction()
